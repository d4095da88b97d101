//! Scene quads to pixel polygons through a fisheye lens, for the renderer.
//!
//! A straight edge in the world is a curve in a fisheye image, so each edge is cut into pieces
//! before projecting: as many as make each piece span about `max_segment_px` pixels, judged
//! from the largest angle an edge spans seen from the camera (the lens maps about fx pixels to
//! a radian), rounded up to a power of two (1 to 64). Quads through the near plane are clipped
//! against it (Sutherland-Hodgman), padded to five corners and cut into `near_pieces` pieces an
//! edge: they are close to the camera, where edges bend most. Quads wholly behind the near
//! plane, quads wholly in front but off the image, and quads with a non-finite corner give an
//! empty polygon.

use fisheye::Fisheye;

/// How quads are cut and culled.
#[derive(Debug, Clone, Copy)]
pub struct ProjectOptions {
    /// Camera-frame z below which a point is behind the camera, m.
    pub near_m: f64,
    /// Pieces of a projected edge span about this many pixels at most.
    pub max_segment_px: f64,
    /// Pieces an edge for quads cut by the near plane.
    pub near_pieces: usize,
    /// A polygon is on the image when its box reaches [-0.5, limit) in x and y.
    pub limit_px: [f64; 2],
}

const MAX_PIECES: usize = 64;

/// Appends the pixel polygon of every quad (camera frame, OpenCV axes) to `points`, polygon k
/// ending at `ends[k]` (polygon k is `points[ends[k - 1]..ends[k]]`, the first from 0).
pub fn project_quads(quads: &[[[f64; 3]; 4]], lens: &Fisheye, o: &ProjectOptions, points: &mut Vec<[f64; 2]>, ends: &mut Vec<usize>) {
    let mut corners: Vec<[f64; 3]> = Vec::with_capacity(6);
    for q in quads {
        let start = points.len();
        let finite = q.iter().all(|v| v.iter().all(|c| c.is_finite()));
        let n_front = q.iter().filter(|v| v[2] >= o.near_m).count();
        if finite && n_front == 4 {
            let pieces = pieces_for(q, lens.fx, o.max_segment_px);
            if !(push_cut(q, pieces, lens, points) && on_image(&points[start..], o.limit_px)) {
                points.truncate(start);
            }
        } else if finite && n_front > 0 {
            clip_near(q, o.near_m, &mut corners);
            if corners.len() >= 3 {
                while corners.len() < 5 {
                    corners.push(*corners.last().unwrap_or(&[0.0; 3]));
                }
                if !push_cut(&corners, o.near_pieces, lens, points) {
                    points.truncate(start);
                }
            }
        }
        ends.push(points.len());
    }
}

/// Pieces an edge of a quad wholly in front: a power of two from 1 to 64.
fn pieces_for(q: &[[f64; 3]; 4], fx: f64, max_segment_px: f64) -> usize {
    let unit = q.map(|v| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / n, v[1] / n, v[2] / n]
    });
    let mut angle: f64 = 0.0;
    for k in 0..4 {
        let (a, b) = (unit[k], unit[(k + 1) % 4]);
        let cos = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0);
        angle = angle.max(cos.acos());
    }
    let need = (angle * fx / max_segment_px).ceil();
    if !need.is_finite() {
        return MAX_PIECES;
    }
    (need.clamp(1.0, MAX_PIECES as f64) as usize).next_power_of_two()
}

/// Points along the closed polygon, `pieces` an edge, projected; false when one cannot be.
fn push_cut(poly: &[[f64; 3]], pieces: usize, lens: &Fisheye, points: &mut Vec<[f64; 2]>) -> bool {
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        for j in 0..pieces {
            let t = j as f64 / pieces as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])];
            // a finite point can still overflow on its way to a pixel (1e300 m away)
            match lens.project(p, f64::NEG_INFINITY) {
                Some(uv) if uv[0].is_finite() && uv[1].is_finite() => points.push(uv),
                _ => return false,
            }
        }
    }
    true
}

fn on_image(poly: &[[f64; 2]], limit: [f64; 2]) -> bool {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in poly {
        for c in 0..2 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    hi[0] >= -0.5 && lo[0] < limit[0] && hi[1] >= -0.5 && lo[1] < limit[1]
}

/// Sutherland-Hodgman clip of a quad against z >= near, into `out`.
fn clip_near(q: &[[f64; 3]; 4], near: f64, out: &mut Vec<[f64; 3]>) {
    out.clear();
    for k in 0..4 {
        let (a, b) = (q[k], q[(k + 1) % 4]);
        let (a_in, b_in) = (a[2] >= near, b[2] >= near);
        if a_in {
            out.push(a);
        }
        if a_in != b_in {
            let t = (near - a[2]) / (b[2] - a[2]);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LENS: Fisheye = Fisheye { fx: 300.0, fy: 300.0, cx: 320.0, cy: 240.0, k: [0.0; 4] };
    const OPT: ProjectOptions = ProjectOptions { near_m: 0.05, max_segment_px: 12.0, near_pieces: 8, limit_px: [639.5, 479.5] };

    fn run(quads: &[[[f64; 3]; 4]]) -> (Vec<[f64; 2]>, Vec<usize>) {
        let (mut p, mut e) = (Vec::new(), Vec::new());
        project_quads(quads, &LENS, &OPT, &mut p, &mut e);
        (p, e)
    }

    #[test]
    fn a_small_quad_ahead_is_cut_once_and_lands_where_the_lens_puts_it() {
        let q = [[-0.01, -0.01, 5.0], [0.01, -0.01, 5.0], [0.01, 0.01, 5.0], [-0.01, 0.01, 5.0]];
        let (p, e) = run(&[q]);
        assert_eq!(e, vec![4]);
        for (uv, v) in p.iter().zip(q.iter()) {
            let want = LENS.project(*v, 0.0).unwrap();
            assert!((uv[0] - want[0]).abs() < 1e-9 && (uv[1] - want[1]).abs() < 1e-9);
        }
    }

    #[test]
    fn a_wide_quad_is_cut_into_a_power_of_two_pieces_an_edge() {
        let q = [[-2.0, -2.0, 2.0], [2.0, -2.0, 2.0], [2.0, 2.0, 2.0], [-2.0, 2.0, 2.0]];
        let (p, e) = run(&[q]);
        assert_eq!(p.len(), e[0]);
        let per_edge = p.len() / 4;
        assert!(per_edge.is_power_of_two() && per_edge > 1, "{per_edge}");
        assert!(per_edge <= MAX_PIECES);
    }

    #[test]
    fn behind_off_image_and_non_finite_quads_are_empty_and_the_near_plane_clips() {
        let behind = [[-1.0, -1.0, -2.0], [1.0, -1.0, -2.0], [1.0, 1.0, -2.0], [-1.0, 1.0, -2.0]];
        let aside = [[50.0, 0.0, 1.0], [51.0, 0.0, 1.0], [51.0, 1.0, 1.0], [50.0, 1.0, 1.0]];
        let nan = [[f64::NAN, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]];
        let huge = [[1e300, -1e300, 1.0], [1e300, 1e300, 1.0], [-1e300, 1e300, 2.0], [0.0, 1.0, 1e300]];
        let (p_huge, e_huge) = run(&[huge]);
        assert!(p_huge.iter().all(|uv| uv[0].is_finite() && uv[1].is_finite()) && e_huge[0] == p_huge.len());
        let through = [[-1.0, 0.5, -1.0], [1.0, 0.5, -1.0], [1.0, 0.5, 3.0], [-1.0, 0.5, 3.0]];
        let (p, e) = run(&[behind, aside, nan, through]);
        assert_eq!(&e[..3], &[0, 0, 0]);
        assert_eq!(e[3], 5 * OPT.near_pieces);
        assert_eq!(p.len(), e[3]);
        assert!(p.iter().all(|uv| uv[0].is_finite() && uv[1].is_finite()));
    }
}
