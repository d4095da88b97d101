//! Gate-prior (paper: "Gate-prior").
//!
//! Corners come as 8 points: outer TL, TR, BR, BL, then inner TL, TR, BR, BL. For each
//! contour a detected corner is accepted when both sides next to it and the angle between them
//! are within `tolerance` (relative) of the projected prior's. A side to a corner the detector
//! itself flagged says nothing about this corner and is not judged (nor is the angle then).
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
/// in front of the camera and finite.
pub fn check(det: &[Pt; 8], valid: &[bool; 8], prior: &[Pt; 8], prior_usable: [bool; 2], tolerance: f64) -> [bool; 8] {
    let mut accepted = [false; 8];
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

/// Accepted corners and, where a contour keeps two, the rejected ones corrected.
pub fn judge(det: &[Pt; 8], valid: &[bool; 8], prior: &[Pt; 8], prior_usable: [bool; 2], tolerance: f64) -> Judgement {
    let accepted = check(det, valid, prior, prior_usable, tolerance);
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

    fn quad() -> [Pt; 8] {
        [[100.0, 100.0], [200.0, 100.0], [200.0, 200.0], [100.0, 200.0], [120.0, 120.0], [180.0, 120.0], [180.0, 180.0], [120.0, 180.0]]
    }

    #[test]
    fn agrees_rejects_and_corrects() {
        let truth = quad();
        let ok = [true; 8];
        let j = judge(&truth, &ok, &truth, [true, true], 0.25);
        assert!(j.accepted.iter().all(|&a| a) && j.corrected.iter().all(|&c| !c));
        let mut det = truth;
        det[2] = [240.0, 235.0];
        let mut flagged = ok;
        flagged[2] = false;
        let mut prior = truth;
        for p in prior.iter_mut() {
            *p = [p[0] * 1.02 + 3.0, p[1] * 1.02 + 3.0];
        }
        let j = judge(&det, &flagged, &prior, [true, true], 0.25);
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
    fn never_panics_on_nan() {
        let mut det = quad();
        det[1] = [f64::NAN, 1.0];
        let mut prior = quad();
        prior[5] = [f64::INFINITY, 0.0];
        let _ = judge(&det, &[true; 8], &prior, [true, true], 0.25);
    }
}
