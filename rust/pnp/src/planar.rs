//! A start for six-degree-of-freedom PnP on a planar target, from the homography (as OpenCV's
//! SOLVEPNP_ITERATIVE starts on planar points; its Levenberg-Marquardt then refines it).
//!
//! The target's points lie in a plane x = const of its own frame (a gate's face); their
//! undistorted normalised image points (u, v) are an image of (y, z) by a homography H with
//! H ~ [r2 r3 t + x0 r1], where R = [r1 r2 r3] and t are the camera-from-target pose. The
//! homography is fitted by least squares on normalised coordinates (h33 = 1).

use crate::{Mat3, Vec3};

/// Solves the n x n system m x = b by Gaussian elimination with partial pivoting.
fn solve<const N: usize>(mut m: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for col in 0..N {
        let piv = (col..N).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if !(m[piv][col].abs() > 1e-12) {
            return None;
        }
        m.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..N {
            let f = m[row][col] / m[col][col];
            for k in col..N {
                m[row][k] -= f * m[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; N];
    for row in (0..N).rev() {
        let s: f64 = (row + 1..N).map(|k| m[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / m[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: Vec3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The nearest rotation to `m` (columns nearly orthonormal), by Higham's iteration
/// m <- (m + m^-T) / 2.
fn orthonormalize(mut m: Mat3) -> Option<Mat3> {
    for _ in 0..20 {
        let c0 = [m[0][0], m[1][0], m[2][0]];
        let c1 = [m[0][1], m[1][1], m[2][1]];
        let c2 = [m[0][2], m[1][2], m[2][2]];
        // m^-T = cofactor matrix / det
        let (r0, r1, r2) = (cross(c1, c2), cross(c2, c0), cross(c0, c1));
        let det = c0[0] * r0[0] + c0[1] * r0[1] + c0[2] * r0[2];
        if !(det.abs() > 1e-12) {
            return None;
        }
        let mut next = m;
        let mut change = 0.0;
        for i in 0..3 {
            let inv_t = [r0[i] / det, r1[i] / det, r2[i] / det];
            for j in 0..3 {
                let v = 0.5 * (m[i][j] + inv_t[j]);
                change += (v - m[i][j]).abs();
                next[i][j] = v;
            }
        }
        m = next;
        if change < 1e-12 {
            break;
        }
    }
    Some(m)
}

/// The Rodrigues vector (axis times angle) of a rotation, as OpenCV's cv::Rodrigues.
pub fn rotation_vector(r: &Mat3) -> Vec3 {
    let cos = ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let theta = cos.acos();
    let axis = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]];
    let s = norm(axis);
    if s > 1e-9 {
        let k = theta / s;
        return [axis[0] * k, axis[1] * k, axis[2] * k];
    }
    if theta < 1e-6 {
        return [0.0; 3];
    }
    // theta near pi: the axis from the diagonal, R = 2 k k^T - I
    let k = [((r[0][0] + 1.0) / 2.0).max(0.0).sqrt(), ((r[1][1] + 1.0) / 2.0).max(0.0).sqrt(), ((r[2][2] + 1.0) / 2.0).max(0.0).sqrt()];
    let (i, _) = k.iter().enumerate().fold((0, -1.0), |best, (i, &v)| if v > best.1 { (i, v) } else { best });
    let mut axis = k;
    for j in 0..3 {
        if j != i {
            axis[j] = (r[i][j] + r[j][i]) / (4.0 * k[i]);
        }
    }
    let n = norm(axis);
    [axis[0] / n * theta, axis[1] / n * theta, axis[2] / n * theta]
}

/// The camera-from-target pose (Rodrigues vector, translation) of target points `object`
/// (all with the same x) seen at normalised image points `image`; None with fewer than 4
/// points, points not on one plane x = const, or a degenerate view.
pub fn planar_start(object: &[Vec3], image: &[[f64; 2]]) -> Option<(Vec3, Vec3)> {
    let n = object.len();
    if n < 4 || image.len() != n || !object.iter().flatten().chain(image.iter().flatten()).all(|v| v.is_finite()) {
        return None;
    }
    let x0 = object[0][0];
    if object.iter().any(|p| (p[0] - x0).abs() > 1e-6) {
        return None;
    }
    // normalise both sides: centred, mean distance sqrt(2)
    let centre = |pts: &mut dyn Iterator<Item = [f64; 2]>| -> ([f64; 2], f64) {
        let v: Vec<[f64; 2]> = pts.collect();
        let c = [v.iter().map(|p| p[0]).sum::<f64>() / n as f64, v.iter().map(|p| p[1]).sum::<f64>() / n as f64];
        let d = v.iter().map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt()).sum::<f64>() / n as f64;
        (c, if d > 1e-12 { std::f64::consts::SQRT_2 / d } else { 1.0 })
    };
    let (co, so) = centre(&mut object.iter().map(|p| [p[1], p[2]]));
    let (ci, si) = centre(&mut image.iter().copied());
    let mut ata = [[0.0; 8]; 8];
    let mut atb = [0.0; 8];
    for (p, q) in object.iter().zip(image) {
        let (y, z) = ((p[1] - co[0]) * so, (p[2] - co[1]) * so);
        let (u, v) = ((q[0] - ci[0]) * si, (q[1] - ci[1]) * si);
        for (row, rhs) in [([y, z, 1.0, 0.0, 0.0, 0.0, -u * y, -u * z], u), ([0.0, 0.0, 0.0, y, z, 1.0, -v * y, -v * z], v)] {
            for i in 0..8 {
                atb[i] += row[i] * rhs;
                for j in 0..8 {
                    ata[i][j] += row[i] * row[j];
                }
            }
        }
    }
    let h = solve(ata, atb)?;
    let hn = [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1.0]];
    // undo the normalisations: H = Ti^-1 Hn To
    let ti_inv = [[1.0 / si, 0.0, ci[0]], [0.0, 1.0 / si, ci[1]], [0.0, 0.0, 1.0]];
    let to = [[so, 0.0, -so * co[0]], [0.0, so, -so * co[1]], [0.0, 0.0, 1.0]];
    let mul = |a: &Mat3, b: &Mat3| -> Mat3 { std::array::from_fn(|i| std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j])) };
    let hm = mul(&mul(&ti_inv, &hn), &to);
    let col = |j: usize| [hm[0][j], hm[1][j], hm[2][j]];
    let (h1, h2, h3) = (col(0), col(1), col(2));
    let mut lambda = 2.0 / (norm(h1) + norm(h2));
    if !lambda.is_finite() {
        return None;
    }
    if h3[2] * lambda < 0.0 {
        lambda = -lambda; // the target in front of the camera
    }
    let r2 = [h1[0] * lambda, h1[1] * lambda, h1[2] * lambda];
    let r3 = [h2[0] * lambda, h2[1] * lambda, h2[2] * lambda];
    let r1 = cross(r2, r3);
    let rot = orthonormalize([[r1[0], r2[0], r3[0]], [r1[1], r2[1], r3[1]], [r1[2], r2[2], r3[2]]])?;
    let r1 = [rot[0][0], rot[1][0], rot[2][0]];
    let t = [h3[0] * lambda - x0 * r1[0], h3[1] * lambda - x0 * r1[1], h3[2] * lambda - x0 * r1[2]];
    Some((rotation_vector(&rot), t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rodrigues;

    fn gate_face() -> Vec<Vec3> {
        let mut pts = vec![];
        for s in [1.05, 0.75] {
            pts.extend([[-0.1, -s, -s], [-0.1, s, -s], [-0.1, s, s], [-0.1, -s, s]]);
        }
        pts
    }

    fn see(pts: &[Vec3], rvec: Vec3, t: Vec3) -> Vec<[f64; 2]> {
        let r = rodrigues(rvec);
        pts.iter()
            .map(|p| {
                let c: Vec3 = std::array::from_fn(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + t[i]);
                [c[0] / c[2], c[1] / c[2]]
            })
            .collect()
    }

    #[test]
    fn recovers_the_pose_of_a_gate_face() {
        let pts = gate_face();
        // gate x forward = camera z; turned and off to the side
        for (rvec, t) in [([1.2, -1.1, 1.25], [0.3, -0.2, 6.0]), ([1.0, -1.3, 1.1], [-1.5, 0.4, 3.0]), ([1.4, -0.9, 1.2], [0.1, 0.1, 12.0])] {
            let obs = see(&pts, rvec, t);
            let (r, tt) = planar_start(&pts, &obs).unwrap();
            let (a, b) = (rodrigues(r), rodrigues(rvec));
            for i in 0..3 {
                assert!((tt[i] - t[i]).abs() < 1e-6, "{tt:?} vs {t:?}");
                for j in 0..3 {
                    assert!((a[i][j] - b[i][j]).abs() < 1e-7);
                }
            }
        }
    }

    #[test]
    fn degenerate_input_is_none_not_a_panic() {
        let pts = gate_face();
        let obs = see(&pts, [1.2, -1.1, 1.25], [0.3, -0.2, 6.0]);
        assert!(planar_start(&pts[..3], &obs[..3]).is_none());
        let mut off_plane = pts.clone();
        off_plane[2][0] = 0.5;
        assert!(planar_start(&off_plane, &obs).is_none());
        let mut nan = obs.clone();
        nan[1] = [f64::NAN, 0.0];
        assert!(planar_start(&pts, &nan).is_none());
        assert!(planar_start(&pts, &vec![[0.1, 0.1]; 8]).is_none());
        // rotation vectors near pi come back whole
        for rv in [[3.1, 0.0, 0.0], [0.0, 0.0, -3.14], [2.0, 2.0, 0.5]] {
            let back = rotation_vector(&rodrigues(rv));
            let (a, b) = (rodrigues(back), rodrigues(rv));
            assert!((0..3).all(|i| (0..3).all(|j| (a[i][j] - b[i][j]).abs() < 1e-6)), "{rv:?} -> {back:?}");
        }
    }
}
