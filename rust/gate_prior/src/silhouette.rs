//! The corners a gate frame with depth shows in the image: from the projections of its near
//! and far faces' 8 corners (outer TL TR BR BL, inner TL TR BR BL), each outer corner is the one
//! of the two faces that reaches further out from the opening's centre, and the opening is the
//! overlap of the two faces' openings, its corner the overlap's vertex furthest along the
//! corner's direction. Straight edges between projected corners are assumed (the lens bends
//! them little over one gate). The renderer labels its masks with this, and PnP undoes it.

use crate::Pt;

fn area2(p: &[Pt]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1]).sum()
}

/// Intersection of two convex polygons (either winding) by Sutherland-Hodgman; empty when
/// they do not overlap.
pub fn clip_convex(subject: &[Pt], clip: &[Pt]) -> Vec<Pt> {
    let sign = if area2(clip) > 0.0 { 1.0 } else { -1.0 };
    let mut out: Vec<Pt> = subject.to_vec();
    let n = clip.len();
    for k in 0..n {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[k], clip[(k + 1) % n]);
        let e = [b[0] - a[0], b[1] - a[1]];
        let side = |p: Pt| sign * (e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]));
        let mut next = Vec::with_capacity(out.len() + 2);
        for j in 0..out.len() {
            let (p, q) = (out[j], out[(j + 1) % out.len()]);
            let (sp, sq) = (side(p), side(q));
            if sp >= 0.0 {
                next.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                next.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
        out = next;
    }
    out
}

/// The 8 silhouette corners from the near and far faces' projected corners. Non-finite input
/// gives the near face's corners back.
pub fn frame_silhouette(near: &[Pt; 8], far: &[Pt; 8]) -> [Pt; 8] {
    let mut out = *near;
    if !near.iter().chain(far.iter()).all(|p| p[0].is_finite() && p[1].is_finite()) {
        return out;
    }
    let c = [(near[4][0] + near[5][0] + near[6][0] + near[7][0]) / 4.0, (near[4][1] + near[5][1] + near[6][1] + near[7][1]) / 4.0];
    let along = |p: Pt, d: Pt| (p[0] - c[0]) * d[0] + (p[1] - c[1]) * d[1];
    for k in 0..4 {
        let d = [near[k][0] - c[0], near[k][1] - c[1]];
        if along(far[k], d) > along(near[k], d) {
            out[k] = far[k];
        }
    }
    let opening = clip_convex(&near[4..8], &far[4..8]);
    if opening.len() >= 3 {
        for k in 0..4 {
            let d = [near[4 + k][0] - c[0], near[4 + k][1] - c[1]];
            let mut best = opening[0];
            for &p in &opening[1..] {
                if along(p, d) > along(best, d) {
                    best = p;
                }
            }
            out[4 + k] = best;
        }
    }
    out
}

/// Silhouette corners less near-face corners (px): where the mask shows each corner
/// relative to the near face's projection; zero where that is not finite.
pub fn silhouette_offsets(near: &[Pt; 8], far: &[Pt; 8]) -> [Pt; 8] {
    let s = frame_silhouette(near, far);
    std::array::from_fn(|i| {
        let d = [s[i][0] - near[i][0], s[i][1] - near[i][1]];
        if d[0].is_finite() && d[1].is_finite() {
            d
        } else {
            [0.0, 0.0]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(cx: f64, cy: f64, o: f64, i: f64) -> [Pt; 8] {
        [[cx - o, cy - o], [cx + o, cy - o], [cx + o, cy + o], [cx - o, cy + o], [cx - i, cy - i], [cx + i, cy - i], [cx + i, cy + i], [cx - i, cy + i]]
    }

    #[test]
    fn head_on_the_outline_is_the_near_face_and_the_opening_the_far_one() {
        let near = square(100.0, 100.0, 50.0, 40.0);
        let far = square(100.0, 100.0, 48.0, 38.0); // further away: smaller
        let s = frame_silhouette(&near, &far);
        for k in 0..4 {
            assert!((s[k][0] - near[k][0]).abs() < 1e-9 && (s[k][1] - near[k][1]).abs() < 1e-9, "{k}");
            assert!((s[4 + k][0] - far[4 + k][0]).abs() < 1e-9 && (s[4 + k][1] - far[4 + k][1]).abs() < 1e-9, "{k}");
        }
    }

    #[test]
    fn seen_from_the_side_the_opening_narrows_and_the_outline_widens() {
        let near = square(100.0, 100.0, 50.0, 40.0);
        let far = square(106.0, 100.0, 50.0, 40.0); // shifted right: looking from the left
        let s = frame_silhouette(&near, &far);
        assert!((s[1][0] - 156.0).abs() < 1e-9 && (s[0][0] - 50.0).abs() < 1e-9); // outer TR from the far face
        assert!((s[4][0] - 66.0).abs() < 1e-9 && (s[5][0] - 140.0).abs() < 1e-9); // opening 74 px wide, not 80
    }

    #[test]
    fn offsets_are_silhouette_less_near_face() {
        let near = square(100.0, 100.0, 50.0, 40.0);
        let far = square(106.0, 100.0, 50.0, 40.0);
        let off = silhouette_offsets(&near, &far);
        assert_eq!(off[1], [6.0, 0.0]); // outer TR from the far face
        assert!((off[4][0] - 6.0).abs() < 1e-9 && off[5] == [0.0, 0.0]); // the opening narrows on the left
        let mut bad = near;
        bad[0] = [f64::NAN, 0.0];
        assert_eq!(silhouette_offsets(&bad, &far)[0], [0.0, 0.0]);
    }

    #[test]
    fn disjoint_and_degenerate_input_never_panics() {
        assert!(clip_convex(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], &[[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]]).is_empty());
        assert!(clip_convex(&[], &[[0.0, 0.0]]).is_empty());
        let mut far = square(0.0, 0.0, 2.0, 1.0);
        far[3] = [f64::NAN, 0.0];
        let near = square(0.0, 0.0, 2.0, 1.0);
        assert_eq!(frame_silhouette(&near, &far), near);
        let flat = [[0.0, 0.0]; 8];
        let _ = frame_silhouette(&flat, &flat);
    }
}
