//! Attitude-aided PnP refinement.
//!
//! The paper keeps roll and pitch from the onboard attitude estimate (better than what four
//! corners say about them) and solves only for the position and the yaw. With the camera
//! rotation written `world_from_camera = Rz(yaw) * A`, where `A` holds everything but the yaw
//! (pitch, roll, the camera mounting), a world point P is seen at
//! `X = A^T Rz(yaw)^T (P - p)`, and its normalised image point is `(X.x / X.z, X.y / X.z)`.
//! Levenberg-Marquardt over (p, yaw) minimises the squared distance to the measured,
//! undistorted normalised points. Four unknowns: three corners (six residuals) suffice.

pub mod fix;
pub mod planar;
pub use fix::{gate_fix, rodrigues, GateFix, GateFixProblem, Mount, OpenCvPose, OutlierDrop};
pub use planar::{planar_start, rotation_vector};

pub type Vec3 = [f64; 3];
pub type Mat3 = [[f64; 3]; 3];

#[derive(Debug, Clone, PartialEq)]
pub enum PnpError {
    TooFewPoints { got: usize },
    LengthMismatch { points: usize, observations: usize },
    NonFinite,
    /// A corner ended behind the camera: the start was too far off.
    BehindCamera,
    /// The corners used span less than MIN_SPAN_PX in the image (coincident, or a point).
    Degenerate { span_px: f64 },
    /// The solution is farther from the gate than MAX_FIX_DISTANCE_M: no camera sees a gate there.
    TooFar { distance_m: f64 },
    /// silhouette_rounds or max_iter beyond their bounds.
    BadSetting(String),
}

/// The corners used must span this many pixels both ways (ours: a gate 100 m away still spans ~10).
pub const MIN_SPAN_PX: f64 = 2.0;
/// A fix this far from its gate is no fix (ours: the estimator buffers none beyond 30 m).
pub const MAX_FIX_DISTANCE_M: f64 = 200.0;
pub const MAX_ITER: usize = 1000;
pub const MAX_SILHOUETTE_ROUNDS: usize = 16;

impl std::fmt::Display for PnpError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PnpError::TooFewPoints { got } => write!(f, "attitude-aided PnP needs at least 3 corners, got {got}"),
            PnpError::LengthMismatch { points, observations } => {
                write!(f, "{points} gate points but {observations} image points")
            }
            PnpError::NonFinite => write!(f, "a point, the rotation or the start is not finite"),
            PnpError::BehindCamera => write!(f, "a gate corner lies behind the camera at the solution"),
            PnpError::Degenerate { span_px } => write!(f, "the corners used span {span_px:.2} px; at least {MIN_SPAN_PX} px both ways are needed"),
            PnpError::TooFar { distance_m } => write!(f, "the solution is {distance_m:.0} m from the gate (at most {MAX_FIX_DISTANCE_M} m)"),
            PnpError::BadSetting(s) => write!(f, "{s}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub position: Vec3,
    pub yaw_rad: f64,
    /// Root-mean-square reprojection error in normalised image units (times the focal length
    /// gives pixels, near the image centre).
    pub rms: f64,
    pub iterations: usize,
}

fn rz(yaw: f64) -> Mat3 {
    let (c, s) = (yaw.cos(), yaw.sin());
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

fn mul_t(m: &Mat3, v: Vec3) -> Vec3 {
    // m^T v
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// Residuals (2 per point, then the yaw prior's if any) at parameters x = (px, py, pz, yaw);
/// None if a point is behind.
fn residuals(points: &[Vec3], obs: &[[f64; 2]], a: &Mat3, x: &[f64; 4], prior: Option<(f64, f64)>, out: &mut Vec<f64>) -> Option<()> {
    out.clear();
    let r = rz(x[3]);
    for (p, o) in points.iter().zip(obs) {
        let d = [p[0] - x[0], p[1] - x[1], p[2] - x[2]];
        let c = mul_t(a, mul_t(&r, d));
        if c[2] <= 1e-6 {
            return None;
        }
        out.push(c[0] / c[2] - o[0]);
        out.push(c[1] / c[2] - o[1]);
    }
    if let Some((yaw_p, w)) = prior {
        let d = (x[3] - yaw_p + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
        out.push(w * d);
    }
    Some(())
}

/// Solves the 4x4 system m x = b by Gaussian elimination with partial pivoting.
fn solve4(mut m: [[f64; 4]; 4], mut b: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let piv = (col..4).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].abs() < 1e-300 {
            return None;
        }
        m.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..4 {
            let f = m[row][col] / m[col][col];
            for k in col..4 {
                m[row][k] -= f * m[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 4];
    for row in (0..4).rev() {
        let mut s = b[row];
        for k in row + 1..4 {
            s -= m[row][k] * x[k];
        }
        x[row] = s / m[row][row];
    }
    Some(x)
}

/// Camera position and yaw from world points and their undistorted normalised image points,
/// with the rest of the camera rotation `a` held fixed, starting at (position0, yaw0).
pub fn refine_position_yaw(points: &[Vec3], obs: &[[f64; 2]], a: &Mat3, position0: Vec3, yaw0: f64, max_iter: usize) -> Result<Solution, PnpError> {
    refine_position_yaw_with_prior(points, obs, a, position0, yaw0, max_iter, None)
}

/// The same with a prior on the yaw: `prior = (yaw, weight)` adds the residual weight * (yaw
/// - prior yaw), in normalised image units per radian (the image's noise over the prior's).
/// A distant gate says little about the yaw, and a free yaw there trades against the lateral
/// position; the prior holds it where the image cannot.
pub fn refine_position_yaw_with_prior(points: &[Vec3], obs: &[[f64; 2]], a: &Mat3, position0: Vec3, yaw0: f64, max_iter: usize, prior: Option<(f64, f64)>) -> Result<Solution, PnpError> {
    let prior = prior.filter(|(y, w)| y.is_finite() && w.is_finite() && *w > 0.0);
    if points.len() != obs.len() {
        return Err(PnpError::LengthMismatch { points: points.len(), observations: obs.len() });
    }
    if points.len() < 3 {
        return Err(PnpError::TooFewPoints { got: points.len() });
    }
    let finite = points.iter().flatten().chain(obs.iter().flatten()).chain(a.iter().flatten()).chain(position0.iter()).all(|v| v.is_finite()) && yaw0.is_finite();
    if !finite {
        return Err(PnpError::NonFinite);
    }
    let mut x = [position0[0], position0[1], position0[2], yaw0];
    let mut r = Vec::with_capacity(2 * points.len());
    let mut r2 = Vec::with_capacity(2 * points.len() + 1);
    let mut rp = Vec::with_capacity(2 * points.len() + 1);
    residuals(points, obs, a, &x, prior, &mut r).ok_or(PnpError::BehindCamera)?;
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut jac = vec![[0.0f64; 4]; r.len()];
    for _ in 0..max_iter {
        iterations += 1;
        // Jacobian by central differences (4 parameters, cheap and exact enough here).
        for k in 0..4 {
            let h = if k < 3 { 1e-6 * (1.0 + x[k].abs()) } else { 1e-7 };
            let mut xp = x;
            let mut xm = x;
            xp[k] += h;
            xm[k] -= h;
            residuals(points, obs, a, &xp, prior, &mut rp).ok_or(PnpError::BehindCamera)?;
            residuals(points, obs, a, &xm, prior, &mut r2).ok_or(PnpError::BehindCamera)?;
            for i in 0..r.len() {
                jac[i][k] = (rp[i] - r2[i]) / (2.0 * h);
            }
        }
        let mut jtj = [[0.0; 4]; 4];
        let mut jtr = [0.0; 4];
        for (row, ri) in jac.iter().zip(&r) {
            for i in 0..4 {
                jtr[i] += row[i] * ri;
                for j in 0..4 {
                    jtj[i][j] += row[i] * row[j];
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut m = jtj;
            for (i, row) in m.iter_mut().enumerate() {
                row[i] += lambda * (1.0 + jtj[i][i]);
            }
            let Some(dx) = solve4(m, [-jtr[0], -jtr[1], -jtr[2], -jtr[3]]) else {
                lambda *= 10.0;
                continue;
            };
            let xn = [x[0] + dx[0], x[1] + dx[1], x[2] + dx[2], x[3] + dx[3]];
            if residuals(points, obs, a, &xn, prior, &mut r2).is_some() {
                let c: f64 = r2.iter().map(|v| v * v).sum();
                if c < cost {
                    let step: f64 = dx.iter().map(|v| v.abs()).sum();
                    x = xn;
                    std::mem::swap(&mut r, &mut r2);
                    cost = c;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    if step < 1e-10 {
                        return Ok(done(x, &r, 2 * points.len(), iterations));
                    }
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Ok(done(x, &r, 2 * points.len(), iterations))
}

/// The solution; the rms counts the image residuals only (the first `n_image`).
fn done(x: [f64; 4], r: &[f64], n_image: usize, iterations: usize) -> Solution {
    let yaw = (x[3] + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    let cost: f64 = r.iter().take(n_image).map(|v| v * v).sum();
    Solution { position: [x[0], x[1], x[2]], yaw_rad: yaw, rms: (cost / (n_image as f64 / 2.0).max(1.0)).sqrt(), iterations }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        m
    }

    /// A: camera looking along world x with the OpenCV axes, pitched up a little.
    fn setup() -> (Vec<Vec3>, Mat3) {
        let look: Mat3 = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let t = 0.2f64;
        let ry: Mat3 = [[t.cos(), 0.0, t.sin()], [0.0, 1.0, 0.0], [-t.sin(), 0.0, t.cos()]];
        let a = matmul(&ry, &look);
        let (o, i) = (1.65, 1.2);
        let mut pts = vec![];
        for s in [o, i] {
            pts.extend([[10.0, -s, -1.75 - s], [10.0, s, -1.75 - s], [10.0, s, -1.75 + s], [10.0, -s, -1.75 + s]]);
        }
        (pts, a)
    }

    fn observe(pts: &[Vec3], a: &Mat3, p: Vec3, yaw: f64) -> Vec<[f64; 2]> {
        let r = rz(yaw);
        pts.iter()
            .map(|q| {
                let c = mul_t(a, mul_t(&r, [q[0] - p[0], q[1] - p[1], q[2] - p[2]]));
                [c[0] / c[2], c[1] / c[2]]
            })
            .collect()
    }

    #[test]
    fn recovers_position_and_yaw_from_a_wrong_start() {
        let (pts, a) = setup();
        let truth = [3.0, 0.7, -1.5];
        let yaw = 0.15;
        let obs = observe(&pts, &a, truth, yaw);
        let s = refine_position_yaw(&pts, &obs, &a, [2.0, 0.0, -1.0], 0.0, 50).unwrap();
        for k in 0..3 {
            assert!((s.position[k] - truth[k]).abs() < 1e-6, "{:?}", s);
        }
        assert!((s.yaw_rad - yaw).abs() < 1e-8 && s.rms < 1e-9);
        // three corners are enough
        let s3 = refine_position_yaw(&pts[..3], &obs[..3], &a, [2.0, 0.0, -1.0], 0.0, 50).unwrap();
        assert!((s3.position[0] - truth[0]).abs() < 1e-5);
    }

    #[test]
    fn a_yaw_prior_holds_the_yaw_of_a_distant_gate() {
        let (pts, a) = setup();
        let (p, yaw) = ([-30.0, 0.3, -1.6], 0.05);
        // 30 m away, with a little noise: the free yaw wanders, the held one does not
        let mut obs = observe(&pts, &a, p, yaw);
        for (k, o) in obs.iter_mut().enumerate() {
            o[0] += if k % 2 == 0 { 0.002 } else { -0.002 };
        }
        let free = refine_position_yaw(&pts, &obs, &a, [-29.0, 0.0, -1.5], 0.0, 50).unwrap();
        let held = refine_position_yaw_with_prior(&pts, &obs, &a, [-29.0, 0.0, -1.5], 0.0, 50, Some((yaw, 0.07))).unwrap();
        assert!((held.yaw_rad - yaw).abs() < (free.yaw_rad - yaw).abs());
        assert!(held.rms.is_finite() && held.rms >= free.rms - 1e-12);
        // a non-finite or zero-weight prior is no prior
        let same = refine_position_yaw_with_prior(&pts, &obs, &a, [-29.0, 0.0, -1.5], 0.0, 50, Some((f64::NAN, 1.0))).unwrap();
        assert_eq!(same, free);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let (pts, a) = setup();
        let obs = observe(&pts, &a, [3.0, 0.0, -1.5], 0.0);
        assert_eq!(refine_position_yaw(&pts[..2], &obs[..2], &a, [0.0; 3], 0.0, 10), Err(PnpError::TooFewPoints { got: 2 }));
        assert!(matches!(refine_position_yaw(&pts, &obs[..3], &a, [0.0; 3], 0.0, 10), Err(PnpError::LengthMismatch { .. })));
        let mut bad = obs.clone();
        bad[1][0] = f64::NAN;
        assert_eq!(refine_position_yaw(&pts, &bad, &a, [0.0; 3], 0.0, 10), Err(PnpError::NonFinite));
        assert_eq!(refine_position_yaw(&pts, &obs, &a, [20.0, 0.0, -1.5], 0.0, 10), Err(PnpError::BehindCamera));
    }
}
