//! Side-line refinement of snake-gate's corners (ours; the paper stops at the snake).
//!
//! A segmentation network rounds the corners of the frame band: measured on rendered frames
//! through the lite GateNet, snake-gate's corners sit 2-3 px (at 360 px) inside the true ones,
//! outer and inner alike, which makes the gate look smaller and further away. The sides are
//! straight, though. For every side of each contour between two corners, a few probes across
//! the side (away from the rounded ends) find the band's edge; a line fitted through those
//! edge points, and the crossing of neighbouring sides' lines, give the corner again. Active
//! vision still: each probe reads pixels outwards from the side until it meets the edge.

use crate::{Mask, FRACTION_BITS};

/// Probe centres beyond this (px) are not searched (the fixed point covers 2^38 px).
const FIXED_LIMIT_PX: f64 = (1u64 << 36) as f64;

#[derive(Clone, Debug)]
pub struct RefineParams {
    /// Probes per half side (at most MAX_PROBES): each corner is fitted from the halves of its two sides next to
    /// it (lens distortion bends long sides, so a line through a whole side misses the
    /// corner), between `from` and `to` of the side's length away from the corner.
    pub probes: usize,
    pub from: f64,
    pub to: f64,
    /// How far (px, at most MAX_SEARCH_PX) a probe looks for the edge on either side of the
    /// snake's side.
    pub search_px: usize,
    /// A refined corner further than this from the snake's is not taken.
    pub max_shift_px: f64,
    /// Sides shorter than this are left alone.
    pub min_side_px: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams { probes: 5, from: 0.1, to: 0.45, search_px: 14, max_shift_px: 25.0, min_side_px: 6.0 }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Refined {
    pub corners: [[f64; 2]; 8],
    /// Which corners the side lines moved.
    pub refined: [bool; 8],
    pub pixels_read: usize,
}

type P = [f64; 2];

/// The longest probe half (px); a larger `search_px` is clamped to it.
pub const MAX_SEARCH_PX: usize = 64;
/// The most probes per half side; more are clamped to it.
pub const MAX_PROBES: usize = 16;

struct Reader<'m, M: Mask> {
    mask: &'m M,
    reads: usize,
}

impl<M: Mask> Reader<'_, M> {
    /// The edge nearest to `p` along `n`: white to black going +n (outer contour) or black to
    /// white (inner contour), searched outwards from p in both directions.
    fn edge(&mut self, p: P, n: P, outer: bool, r: usize) -> Option<P> {
        // The probe's pixels are read in snake-gate's fixed point (shifted by half a pixel, so
        // that the nearest pixel is the integer part): integer additions, no float conversions.
        let one = (1i64 << FRACTION_BITS) as f64;
        // (far outside any mask, and NaN, would overflow the fixed point: no edge there)
        if !(p[0].abs() < FIXED_LIMIT_PX && p[1].abs() < FIXED_LIMIT_PX) {
            return None;
        }
        let (px, py, nx, ny) = (((p[0] + 0.5) * one) as i64, ((p[1] + 0.5) * one) as i64, (n[0] * one) as i64, (n[1] * one) as i64);
        let (w, h) = (self.mask.width() as i64, self.mask.height() as i64);
        // each pixel along the probe is read once; a stack cache keeps the probe allocation-free
        let r = r.min(MAX_SEARCH_PX) as i64;
        let mut cache = [None::<Option<bool>>; 2 * MAX_SEARCH_PX + 1];
        let mut value = |s: i64, me: &mut Self| -> Option<bool> {
            let k = (s + r) as usize;
            if cache[k].is_none() {
                let (x, y) = (px + s * nx, py + s * ny);
                let inside = x >= 0 && y >= 0 && x >> FRACTION_BITS < w && y >> FRACTION_BITS < h;
                me.reads += inside as usize;
                cache[k] = Some(inside.then(|| me.mask.white((x >> FRACTION_BITS) as usize, (y >> FRACTION_BITS) as usize)));
            }
            cache[k].unwrap()
        };
        let is_edge = |a: Option<bool>, b: Option<bool>| matches!((a, b), (Some(a), Some(b)) if (outer && a && !b) || (!outer && !a && b));
        for d in 0..r {
            // between d and d+1, then between -d-1 and -d
            for s in [d, -d - 1] {
                let (a, b) = (value(s, self), value(s + 1, self));
                if is_edge(a, b) {
                    let t = s as f64 + 0.5;
                    return Some([p[0] + t * n[0], p[1] + t * n[1]]);
                }
            }
        }
        None
    }
}

/// Total-least-squares line (centroid, unit direction) through the points; None with fewer
/// than 3. With 4 or more of which some lie off that line by more than `CONSENSUS_PX`, the
/// points within that of the least-median line through two of them (the line whose nearest
/// majority is nearest) are fitted instead: a corner's half side is straight, but the mask
/// beside it may not be (a banner or another gate touching the band pulls two of
/// five probes out by 5-20 px, and a least-squares line through all of them, or after one
/// round of dropping the farthest, tilts and moves the corner by as much). With 3 points, or
/// when fewer than 3 lie near that line, one round of dropping points far from a first fit.
fn fit_line(pts: &[P]) -> Option<(P, P)> {
    fn tls(pts: &[P]) -> (P, P) {
        let n = pts.len() as f64;
        let c = [pts.iter().map(|p| p[0]).sum::<f64>() / n, pts.iter().map(|p| p[1]).sum::<f64>() / n];
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in pts {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        // the direction at half the angle atan2(2 sxy, sxx - syy), by the half-angle formulas
        // rather than atan2, cos and sin (a tenth of the refinement's time): the larger of
        // cos and sin from its square, the other from their product, sin(2 theta) / 2
        let (a, b) = (sxx - syy, 2.0 * sxy);
        let r = a.hypot(b);
        if !(r > 0.0) {
            return (c, [1.0, 0.0]);
        }
        let cos2 = a / r;
        let d = if cos2 >= 0.0 {
            let cos = (0.5 * (1.0 + cos2)).sqrt();
            [cos, b / (2.0 * r * cos)]
        } else {
            let sin = (0.5 * (1.0 - cos2)).sqrt().copysign(b);
            [b / (2.0 * r * sin), sin]
        };
        (c, d)
    }
    fn distance(p: P, c: P, d: P) -> f64 {
        ((p[0] - c[0]) * -d[1] + (p[1] - c[1]) * d[0]).abs()
    }
    if pts.len() < 3 {
        return None;
    }
    // on the stack: this runs for 16 half sides a frame
    let pts = &pts[..pts.len().min(MAX_PROBES)];
    let mut kept = [[0.0f64; 2]; MAX_PROBES];
    let (c, d) = tls(pts);
    if pts.len() >= 4 && pts.iter().any(|p| distance(*p, c, d) > CONSENSUS_PX) {
        // least median of squares over the lines through two points: the one whose k-th
        // nearest point (k a majority) is nearest, then its points within CONSENSUS_PX
        let k = pts.len() / 2 + 1;
        let mut best: Option<(f64, P, P)> = None;
        for i in 0..pts.len() {
            for j in i + 1..pts.len() {
                let (dx, dy) = (pts[j][0] - pts[i][0], pts[j][1] - pts[i][1]);
                let len = dx.hypot(dy);
                if !(len > 1e-9) {
                    continue;
                }
                let dir = [dx / len, dy / len];
                let mut res = [0.0f64; MAX_PROBES];
                for (r, p) in res.iter_mut().zip(pts) {
                    *r = distance(*p, pts[i], dir);
                }
                let res = &mut res[..pts.len()];
                res.sort_by(f64::total_cmp);
                if best.map_or(true, |(score, _, _)| res[k - 1] < score) {
                    best = Some((res[k - 1], pts[i], dir));
                }
            }
        }
        if let Some((_, origin, dir)) = best {
            let mut n = 0;
            for p in pts {
                if distance(*p, origin, dir) <= CONSENSUS_PX {
                    kept[n] = *p;
                    n += 1;
                }
            }
            if n >= 3 {
                return Some(tls(&kept[..n]));
            }
        }
    }
    let mut res = [0.0f64; MAX_PROBES];
    for (r, p) in res.iter_mut().zip(pts) {
        *r = distance(*p, c, d);
    }
    let res = &res[..pts.len()];
    let mut sorted = [0.0f64; MAX_PROBES];
    sorted[..res.len()].copy_from_slice(res);
    let sorted = &mut sorted[..res.len()];
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let bound = (2.5 * sorted[sorted.len() / 2]).max(1.5);
    let mut n = 0;
    for (p, &r) in pts.iter().zip(res) {
        if r <= bound {
            kept[n] = *p;
            n += 1;
        }
    }
    if n == pts.len() || n < 3 {
        return Some((c, d));
    }
    Some(tls(&kept[..n]))
}

/// How near (px) to a line a probe's edge point must be to agree with it. The edges come at
/// half-pixel steps along each probe and a network's band edge wavers by a pixel or so: a
/// fit whose points all lie within this is kept as it is.
const CONSENSUS_PX: f64 = 1.5;

fn intersect(a: (P, P), b: (P, P)) -> Option<P> {
    let ((c1, d1), (c2, d2)) = (a, b);
    let det = d1[0] * -d2[1] + d2[0] * d1[1];
    if det.abs() < 0.2 {
        return None; // nearly parallel sides
    }
    let (rx, ry) = (c2[0] - c1[0], c2[1] - c1[1]);
    let t = (rx * -d2[1] + d2[0] * ry) / det;
    Some([c1[0] + t * d1[0], c1[1] + t * d1[1]])
}

/// Refines `corners` (snake-gate's order) with `valid` flags; corners are replaced only where
/// both neighbouring sides gave a line. Never panics, whatever the input.
pub fn refine<M: Mask>(mask: &M, corners: &[[f64; 2]; 8], valid: &[bool; 8], p: &RefineParams) -> Refined {
    let mut out = Refined { corners: *corners, refined: [false; 8], pixels_read: 0 };
    if mask.width() == 0 || mask.height() == 0 {
        return out;
    }
    let mut rd = Reader { mask, reads: 0 };
    for (base, outer) in [(0usize, true), (4usize, false)] {
        let c: [P; 4] = [corners[base], corners[base + 1], corners[base + 2], corners[base + 3]];
        if !c.iter().all(|q| q[0].is_finite() && q[1].is_finite()) {
            continue;
        }
        let cen = [c.iter().map(|q| q[0]).sum::<f64>() / 4.0, c.iter().map(|q| q[1]).sum::<f64>() / 4.0];
        // half-side lines: near[k] = side k's half next to corner k, far[k] = its half next
        // to corner k + 1
        let mut near: [Option<(P, P)>; 4] = [None; 4];
        let mut far: [Option<(P, P)>; 4] = [None; 4];
        for k in 0..4 {
            let (a, b) = (c[k], c[(k + 1) % 4]);
            if !(valid[base + k] || valid[base + (k + 1) % 4]) {
                continue;
            }
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = (dx * dx + dy * dy).sqrt();
            if !(len >= p.min_side_px) {
                continue;
            }
            let d = [dx / len, dy / len];
            let mut n = [-d[1], d[0]];
            let mid = [0.5 * (a[0] + b[0]) - cen[0], 0.5 * (a[1] + b[1]) - cen[1]];
            if mid[0] * n[0] + mid[1] * n[1] < 0.0 {
                n = [-n[0], -n[1]];
            }
            let probes = p.probes.min(MAX_PROBES);
            for (slot, from_a) in [(&mut near[k], true), (&mut far[k], false)] {
                let mut pts = [[0.0f64; 2]; MAX_PROBES];
                let mut found = 0;
                for j in 0..probes {
                    let g = if probes > 1 { p.from + (p.to - p.from) * j as f64 / (probes - 1) as f64 } else { 0.5 * (p.from + p.to) };
                    let f = if from_a { g } else { 1.0 - g };
                    if let Some(e) = rd.edge([a[0] + f * dx, a[1] + f * dy], n, outer, p.search_px) {
                        pts[found] = e;
                        found += 1;
                    }
                }
                *slot = fit_line(&pts[..found]);
            }
        }
        for k in 0..4 {
            if let (Some(l_prev), Some(l_next)) = (far[(k + 3) % 4], near[k]) {
                if let Some(q) = intersect(l_prev, l_next) {
                    let shift = ((q[0] - c[k][0]).powi(2) + (q[1] - c[k][1]).powi(2)).sqrt();
                    if shift <= p.max_shift_px {
                        out.corners[base + k] = q;
                        out.refined[base + k] = true;
                    }
                }
            }
        }
    }
    out.pixels_read = rd.reads;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StridedMask;

    /// A frame band with rounded corners (radius `round` px), as a network draws it.
    fn rounded_frame(w: usize, h: usize, cx: f64, cy: f64, o: f64, i: f64, round: f64) -> Vec<u8> {
        let mut m = vec![0u8; w * h];
        let inside = |x: f64, y: f64, half: f64, r: f64| {
            let (dx, dy) = ((x - cx).abs() - (half - r), (y - cy).abs() - (half - r));
            if dx <= 0.0 || dy <= 0.0 {
                dx <= r && dy <= r
            } else {
                dx * dx + dy * dy <= r * r
            }
        };
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                if inside(xf, yf, o, round) && !inside(xf, yf, i, 0.01) {
                    m[y * w + x] = 255;
                }
            }
        }
        m
    }

    #[test]
    fn line_fit_direction_is_the_principal_axis_at_every_angle() {
        // the half-angle formulas against atan2, cos and sin, on points along lines at every
        // angle (horizontal, vertical and the ambiguous quadrant boundaries included)
        for k in 0..=720 {
            let a = (k as f64 * 0.25 - 90.0).to_radians();
            let pts: Vec<P> = (0..7).map(|j| {
                let t = j as f64 * 3.0 - 9.0;
                let off = if j % 2 == 0 { 0.05 } else { -0.05 };
                [10.0 + t * a.cos() - off * a.sin(), 20.0 + t * a.sin() + off * a.cos()]
            }).collect();
            let (_, d) = fit_line(&pts).unwrap();
            assert!((d[0].hypot(d[1]) - 1.0).abs() < 1e-12, "angle {k}: {d:?}");
            // the same line, up to its sign
            let cross = d[0] * a.sin() - d[1] * a.cos();
            assert!(cross.abs() < 1e-9, "angle {k}: {d:?}");
        }
        // all points equal: no direction to find, and no NaN
        let (_, d) = fit_line(&[[1.0, 1.0]; 4]).unwrap();
        assert!(d[0].is_finite() && d[1].is_finite());
    }

    #[test]
    fn side_lines_undo_rounded_corners() {
        let (w, h) = (360, 360);
        let m = rounded_frame(w, h, 180.0, 170.0, 80.0, 58.0, 10.0);
        let mask = StridedMask::new(&m, w, h, w, 1, 128u8).unwrap();
        let det = crate::detect(&mask, 0.0, None, &crate::Params::default());
        assert!(det.found);
        let r = refine(&mask, &det.corners, &det.valid, &RefineParams::default());
        let want = [[100.0, 90.0], [260.0, 90.0], [260.0, 250.0], [100.0, 250.0]];
        for k in 0..4 {
            let e_snake = ((det.corners[k][0] - want[k][0]).powi(2) + (det.corners[k][1] - want[k][1]).powi(2)).sqrt();
            let e_ref = ((r.corners[k][0] - want[k][0]).powi(2) + (r.corners[k][1] - want[k][1]).powi(2)).sqrt();
            assert!(r.refined[k] && e_ref < 1.5 && e_ref < e_snake, "corner {k}: snake {e_snake:.2} refined {e_ref:.2}");
        }
        assert!(r.pixels_read < 800, "read {}", r.pixels_read);
    }

    #[test]
    fn a_blob_touching_a_side_does_not_pull_the_corner() {
        // as a banner behind a gate shows in a network's mask: a shoulder 4 to 12 px wide on
        // the right side just below the top-right corner, met by two of the five probes of
        // that half side (a least-squares line, even after dropping its farthest points,
        // moved the corner 6.6-12 px for shoulders of 4-8 px)
        let (w, h) = (360, 360);
        for width in [4, 6, 8, 12] {
            let mut m = rounded_frame(w, h, 180.0, 170.0, 80.0, 58.0, 10.0);
            for y in 101..=125 {
                for x in 260..=260 + width {
                    m[y * w + x] = 255;
                }
            }
            let mask = StridedMask::new(&m, w, h, w, 1, 128u8).unwrap();
            let det = crate::detect(&mask, 0.0, None, &crate::Params::default());
            assert!(det.found);
            let r = refine(&mask, &det.corners, &det.valid, &RefineParams::default());
            let e = ((r.corners[1][0] - 260.0).powi(2) + (r.corners[1][1] - 90.0).powi(2)).sqrt();
            assert!(r.refined[1] && e < 1.5, "shoulder {width} px: top-right corner {:?}, {e:.2} px off", r.corners[1]);
        }
    }

    #[test]
    fn never_panics_on_odd_input() {
        let m = vec![255u8; 16];
        let mask = StridedMask::new(&m, 4, 4, 4, 1, 128u8).unwrap();
        let nan = [[f64::NAN; 2]; 8];
        let _ = refine(&mask, &nan, &[true; 8], &RefineParams::default());
        let far = [[1e12, -1e12]; 8];
        let _ = refine(&mask, &far, &[true; 8], &RefineParams::default());
        let same = [[2.0, 2.0]; 8];
        let r = refine(&mask, &same, &[true; 8], &RefineParams::default());
        assert_eq!(r.corners, same);
        let empty: Vec<u8> = vec![];
        let mask = StridedMask::new(&empty, 0, 0, 0, 1, 128u8).unwrap();
        let _ = refine(&mask, &nan, &[true; 8], &RefineParams { probes: 0, ..RefineParams::default() });
    }
}
