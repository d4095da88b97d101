//! Gate-prior (paper: "Gate-prior").
//!
//! Corners come as 8 points: outer TL, TR, BR, BL, then inner TL, TR, BR, BL. For each
//! contour a detected corner is accepted when both sides next to it and the angle between them
//! are within `tolerance` (relative) of the projected prior's. A side to a corner the detector
//! itself flagged says nothing about this corner and is not judged (nor is the angle then).
//! Ours: the sides are judged against the prior's scaled to the detection's size, by at most
//! 1 + `scale_tolerance` (see `check`).
//! When a contour keeps two or more accepted corners, the rejected ones are replaced by the
//! prior's corners moved by the least-squares similarity transform (scale, rotation,
//! translation) that maps the prior's accepted corners onto the detected ones.

pub type Pt = [f64; 2];

pub mod silhouette;
pub use silhouette::{clip_convex, frame_silhouette, silhouette_offsets};

#[derive(Debug, Clone, PartialEq)]
pub struct Judgement {
    pub corners: [Pt; 8],
    /// Agreed with the prior.
    pub accepted: [bool; 8],
    /// Replaced from the prior's shape.
    pub corrected: [bool; 8],
}

fn sub(a: Pt, b: Pt) -> Pt {
    [a[0] - b[0], a[1] - b[1]]
}
fn norm(a: Pt) -> f64 {
    (a[0] * a[0] + a[1] * a[1]).sqrt()
}

/// Sides to the previous and next corner and the angle at each corner of a quadrilateral.
fn geometry(q: &[Pt]) -> [(f64, f64, f64); 4] {
    let mut out = [(0.0, 0.0, 0.0); 4];
    for k in 0..4 {
        let prev = sub(q[(k + 3) % 4], q[k]);
        let next = sub(q[(k + 1) % 4], q[k]);
        let (a, b) = (norm(prev), norm(next));
        let c = ((prev[0] * next[0] + prev[1] * next[1]) / (a * b).max(1e-9)).clamp(-1.0, 1.0);
        out[k] = (a, b, c.acos());
    }
    out
}

fn finite(p: Pt) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Which corners agree with the prior. `prior_usable[c]`: contour c of the prior is wholly
/// in front of the camera and finite. The prior's sides are first scaled by the detection's
/// size against the prior's (the median ratio of their sides between flagged corners), by at most a factor
/// 1 + `scale_tolerance` either way (0: not scaled, the paper's check): an estimate a few
/// metres off sees the gate nearer or farther, and a bare size check then rejects good corners
/// that the correction replaces with the wrong perspective's; a gate twice as far away still
/// fails.
pub fn check(det: &[Pt; 8], valid: &[bool; 8], prior: &[Pt; 8], prior_usable: [bool; 2], tolerance: f64, scale_tolerance: f64) -> [bool; 8] {
    let mut accepted = [false; 8];
    // the detection's size against the prior's: the median ratio of their sides between
    // flagged corners (a corner run into another gate bends two sides, not the median)
    let (mut ratios, mut n) = ([0.0f64; 8], 0);
    for c in 0..2 {
        if !prior_usable[c] || prior[4 * c..4 * c + 4].iter().any(|p| !finite(*p)) {
            continue;
        }
        for k in 0..4 {
            let (i, j) = (4 * c + k, 4 * c + (k + 1) % 4);
            let (d, p) = (norm(sub(det[j], det[i])), norm(sub(prior[j], prior[i])));
            if valid[i] && valid[j] && (d / p).is_finite() && d / p > 0.0 {
                ratios[n] = d / p;
                n += 1;
            }
        }
    }
    ratios[..n].sort_by(f64::total_cmp);
    let median = if n == 0 { 1.0 } else if n % 2 == 1 { ratios[n / 2] } else { 0.5 * (ratios[n / 2 - 1] + ratios[n / 2]) };
    let scale = if scale_tolerance > 0.0 { median.clamp(1.0 / (1.0 + scale_tolerance), 1.0 + scale_tolerance) } else { 1.0 };
    for c in 0..2 {
        if !prior_usable[c] || prior[4 * c..4 * c + 4].iter().any(|p| !finite(*p)) {
            continue;
        }
        let q: Vec<Pt> = (0..4).map(|k| if finite(det[4 * c + k]) { det[4 * c + k] } else { prior[4 * c + k] }).collect();
        let v: Vec<bool> = (0..4).map(|k| valid[4 * c + k] && finite(det[4 * c + k])).collect();
        let g = geometry(&q);
        let pg = geometry(&prior[4 * c..4 * c + 4]);
        for k in 0..4 {
            let (prev_ok, next_ok) = (v[(k + 3) % 4], v[(k + 1) % 4]);
            let (a, b, ang) = g[k];
            let (pa, pb, pang) = pg[k];
            let (pa, pb) = (pa * scale, pb * scale);
            let side_a = (a - pa).abs() <= tolerance * pa;
            let side_b = (b - pb).abs() <= tolerance * pb;
            let angle = (ang - pang).abs() <= tolerance * pang;
            let ok = (side_a || !prev_ok) && (side_b || !next_ok) && (angle || !(prev_ok && next_ok)) && (prev_ok || next_ok);
            accepted[4 * c + k] = ok && v[k];
        }
    }
    accepted
}

/// Least-squares similarity mapping `src` onto `dst` (2 or more points): returns
/// (a, b, tx, ty) with x' = a x - b y + tx, y' = b x + a y + ty.
pub fn similarity(src: &[Pt], dst: &[Pt]) -> Option<[f64; 4]> {
    let n = src.len().min(dst.len());
    if n < 2 {
        return None;
    }
    let (mut ms, mut md) = ([0.0; 2], [0.0; 2]);
    for k in 0..n {
        ms = [ms[0] + src[k][0] / n as f64, ms[1] + src[k][1] / n as f64];
        md = [md[0] + dst[k][0] / n as f64, md[1] + dst[k][1] / n as f64];
    }
    let (mut sxx, mut re, mut im) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let s = sub(src[k], ms);
        let d = sub(dst[k], md);
        sxx += s[0] * s[0] + s[1] * s[1];
        re += s[0] * d[0] + s[1] * d[1];
        im += s[0] * d[1] - s[1] * d[0];
    }
    if sxx < 1e-12 {
        return None;
    }
    let (a, b) = (re / sxx, im / sxx);
    Some([a, b, md[0] - (a * ms[0] - b * ms[1]), md[1] - (b * ms[0] + a * ms[1])])
}

/// The expected gate in the image: the pixels of its 8 corners (world frame, m) seen by
/// `cam` at `camera_world` turned by `world_from_camera` (columns: the camera's axes in the
/// world), and whether each is in front of the camera (z > min_z); NaN where not.
pub fn project_corners(cam: &fisheye::Fisheye, corners_world: &[[f64; 3]; 8], world_from_camera: &[[f64; 3]; 3], camera_world: [f64; 3], min_z: f64) -> ([Pt; 8], [bool; 8]) {
    let mut px = [[f64::NAN; 2]; 8];
    let mut front = [false; 8];
    for (i, p) in corners_world.iter().enumerate() {
        let d = [p[0] - camera_world[0], p[1] - camera_world[1], p[2] - camera_world[2]];
        // camera frame = world_from_camera^T d
        let c: [f64; 3] = std::array::from_fn(|j| world_from_camera[0][j] * d[0] + world_from_camera[1][j] * d[1] + world_from_camera[2][j] * d[2]);
        if let Some(q) = cam.project(c, min_z) {
            px[i] = q;
            front[i] = true;
        }
    }
    (px, front)
}

/// The gate-prior's whole judgement of one frame: the expected gate projected (see
/// `project_corners`), then `judge`; a contour is judged only when all its prior corners
/// are in front. Returns the judgement and the prior's pixels.
pub fn judge_in_image(det: &[Pt; 8], valid: &[bool; 8], cam: &fisheye::Fisheye, corners_world: &[[f64; 3]; 8], world_from_camera: &[[f64; 3]; 3], camera_world: [f64; 3], tolerance: f64,
                      scale_tolerance: f64) -> (Judgement, [Pt; 8]) {
    let (prior, front) = project_corners(cam, corners_world, world_from_camera, camera_world, MIN_Z_M);
    let usable = [front[..4].iter().all(|&f| f), front[4..].iter().all(|&f| f)];
    (judge(det, valid, &prior, usable, tolerance, scale_tolerance), prior)
}

/// Nearest depth (m) at which a prior corner counts as in front of the camera.
pub const MIN_Z_M: f64 = 0.05;

/// Accepted corners and, where a contour keeps two, the rejected ones corrected.
pub fn judge(det: &[Pt; 8], valid: &[bool; 8], prior: &[Pt; 8], prior_usable: [bool; 2], tolerance: f64, scale_tolerance: f64) -> Judgement {
    let accepted = check(det, valid, prior, prior_usable, tolerance, scale_tolerance);
    let mut corners = *det;
    let mut corrected = [false; 8];
    for c in 0..2 {
        let idx: Vec<usize> = (4 * c..4 * c + 4).collect();
        let acc: Vec<usize> = idx.iter().copied().filter(|&k| accepted[k]).collect();
        if acc.len() < 2 || acc.len() == 4 || !prior_usable[c] {
            continue;
        }
        let src: Vec<Pt> = acc.iter().map(|&k| prior[k]).collect();
        let dst: Vec<Pt> = acc.iter().map(|&k| det[k]).collect();
        if let Some([a, b, tx, ty]) = similarity(&src, &dst) {
            for &k in idx.iter().filter(|&&k| !accepted[k]) {
                let p = prior[k];
                corners[k] = [a * p[0] - b * p[1] + tx, b * p[0] + a * p[1] + ty];
                corrected[k] = true;
            }
        }
    }
    Judgement { corners, accepted, corrected }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_corners_give_finite_accepted_and_corrected_corners() {
        let mut state = 0x1234_5678_9ABC_DEF1u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 0.0, 100.0, 150.0];
        for case in 0..3000 {
            let mut pick = |i: u64| if (next() % 6) == 0 { odd[(next() % odd.len() as u64) as usize] } else { (next() % 4000) as f64 / 10.0 - i as f64 };
            let det: [Pt; 8] = std::array::from_fn(|i| [pick(i as u64), pick(0)]);
            let prior: [Pt; 8] = if case % 2 == 0 { quad() } else { std::array::from_fn(|i| [pick(i as u64), pick(1)]) };
            let valid: [bool; 8] = std::array::from_fn(|_| next() % 4 != 0);
            let tolerance = [0.25, 0.0, -1.0, f64::NAN, 1e9][case % 5];
            let j = judge(&det, &valid, &prior, [case % 3 != 0, case % 5 != 0], tolerance, tolerance);
            for k in 0..8 {
                if j.accepted[k] || j.corrected[k] {
                    assert!(j.corners[k].iter().all(|v| v.is_finite()), "case {case}: corner {k} {:?}", j.corners[k]);
                }
            }
        }
    }

    fn quad() -> [Pt; 8] {
        [[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.0, 200.0], [120.0, 120.0], [180.0, 120.0], [180.0, 180.0], [120.0, 180.0]]
    }

    #[test]
    fn projects_the_expected_gate_and_judges_a_contour_only_when_in_front() {
        let cam = fisheye::Fisheye { fx: 400.0, fy: 400.0, cx: 600.0, cy: 360.0, k: [0.0; 4] };
        // camera at the origin looking along world x (OpenCV axes: x right = world y, y down = world z)
        let wfc = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let mut gate = [[0.0; 3]; 8];
        for (k, s) in [1.0, 0.75].iter().enumerate() {
            for (j, (dy, dz)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().enumerate() {
                gate[4 * k + j] = [5.0, dy * s, dz * s];
            }
        }
        let (px, front) = project_corners(&cam, &gate, &wfc, [0.0; 3], MIN_Z_M);
        assert!(front.iter().all(|&f| f));
        // a 2 m outline at 5 m, centred; TL up-left: theta = atan(sqrt(2) / 5) off the axis
        let d = 400.0 * (2f64.sqrt() / 5.0).atan() / 2f64.sqrt();
        assert!((px[0][0] - (600.0 - d)).abs() < 1e-9 && (px[0][1] - (360.0 - d)).abs() < 1e-9 && (px[2][0] - (600.0 + d)).abs() < 1e-9);
        let (j, prior) = judge_in_image(&px, &[true; 8], &cam, &gate, &wfc, [0.0; 3], 0.25, 0.0);
        assert!(j.accepted.iter().all(|&a| a) && prior == px);
        // from behind the gate's plane nothing is in front: nothing can agree
        let (j, prior) = judge_in_image(&px, &[true; 8], &cam, &gate, &wfc, [6.0, 0.0, 0.0], 0.25, 0.0);
        assert!(j.accepted.iter().all(|&a| !a) && prior.iter().all(|p| p[0].is_nan()));
    }

    #[test]
    fn agrees_rejects_and_corrects() {
        let truth = quad();
        let ok = [true; 8];
        let j = judge(&truth, &ok, &truth, [true, true], 0.25, 0.0);
        assert!(j.accepted.iter().all(|&a| a) && j.corrected.iter().all(|&c| !c));
        let mut det = truth;
        det[2] = [240.0, 235.0];
        let mut flagged = ok;
        flagged[2] = false;
        let mut prior = truth;
        for p in prior.iter_mut() {
            *p = [p[0] * 1.02 + 3.0, p[1] * 1.02 + 3.0];
        }
        let j = judge(&det, &flagged, &prior, [true, true], 0.25, 0.0);
        assert!(j.accepted[0] && j.accepted[1] && j.accepted[3] && !j.accepted[2] && j.corrected[2]);
        assert!(norm(sub(j.corners[2], truth[2])) < 1e-6);
    }

    #[test]
    fn similarity_recovers_a_transform_and_refuses_degenerate_input() {
        let src = [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]];
        let (a, b) = (2.0 * 0.3f64.cos(), 2.0 * 0.3f64.sin());
        let dst: Vec<Pt> = src.iter().map(|p| [a * p[0] - b * p[1] + 5.0, b * p[0] + a * p[1] - 1.0]).collect();
        let m = similarity(&src, &dst).unwrap();
        assert!((m[0] - a).abs() < 1e-12 && (m[1] - b).abs() < 1e-12 && (m[2] - 5.0).abs() < 1e-12);
        assert!(similarity(&src[..1], &dst[..1]).is_none());
        assert!(similarity(&[[1.0, 1.0], [1.0, 1.0]], &[[0.0, 0.0], [2.0, 2.0]]).is_none());
    }

    #[test]
    fn a_gate_seen_nearer_than_expected_is_accepted_within_the_scale_tolerance_and_a_far_one_is_not() {
        let prior = quad();
        let centre = [150.0, 150.0];
        let scaled = |f: f64| -> [Pt; 8] { std::array::from_fn(|i| [centre[0] + f * (prior[i][0] - centre[0]), centre[1] + f * (prior[i][1] - centre[1])]) };
        let near = scaled(1.35); // the estimate 35 % too far away
        assert_eq!(check(&near, &[true; 8], &prior, [true, true], 0.25, 0.0), [false; 8]);
        assert_eq!(check(&near, &[true; 8], &prior, [true, true], 0.25, 0.3), [true; 8]);
        let far = scaled(0.45); // another gate, twice as far
        assert_eq!(check(&far, &[true; 8], &prior, [true, true], 0.25, 0.3), [false; 8]);
        // the scale does not excuse a wrong shape: one side 50 % longer than the rest
        let mut bent = near;
        bent[1][0] += 0.5 * (bent[1][0] - bent[0][0]);
        let j = check(&bent, &[true; 8], &prior, [true, true], 0.25, 0.3);
        assert!(!j[0] && !j[1] && j[4..].iter().all(|&a| a));
    }

    #[test]
    fn never_panics_on_nan() {
        let mut det = quad();
        det[1] = [f64::NAN, 1.0];
        let mut prior = quad();
        prior[5] = [f64::INFINITY, 0.0];
        let _ = judge(&det, &[true; 8], &prior, [true, true], 0.25, 0.3);
    }
}
