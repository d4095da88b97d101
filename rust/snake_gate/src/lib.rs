//! Snake-gate: the eight corners of the nearest gate in a GateNet mask, reading few pixels.
//!
//! The paper's method (after Li et al. 2020):
//! 1. Start where the row and column histograms of the mask peak: the pixel most likely on the
//!    closest gate. The histograms are taken on a sparse grid (every `grid_stride` rows and
//!    columns), which is how the paper read under 2 % of the pixels.
//! 2. From there sample white pixels towards each outer corner in turn (top-left, top-right,
//!    bottom-right, bottom-left): step in the corner's diagonal direction while the mask is
//!    white, sliding along the frame's edge in one of the two axis directions when the diagonal
//!    is blocked; a corner is where no step is possible.
//! 3. From the centroid of the outer corners sample black pixels the same way to the inner
//!    corners (the flyable opening).
//!
//! The roll around the optical axis is undone in the sampler's coordinates: every read turns
//! the sampler's (u, v) by the roll into image pixels, so "up-left" means up-left of the gate
//! whatever the bank, at no cost beyond a multiply-add per read (the paper warped the whole
//! mask, 1.32 ms).
//!
//! Corners come in a fixed order: outer TL, TR, BR, BL, then inner TL, TR, BR, BL, in image
//! pixels (x right, y down; pixel centres at integers). Never panics and never reads outside
//! the mask, whatever the input.

pub mod refine;
pub use refine::{refine, RefineParams, Refined};

/// Read access to a mask; `x`, `y` are always inside `width` x `height` when called.
pub trait Mask {
    fn width(&self) -> usize;
    fn height(&self) -> usize;
    fn white(&self, x: usize, y: usize) -> bool;
}

/// A strided view of u8 or f32 values with a threshold (any strides, e.g. from numpy).
pub struct StridedMask<'a, T> {
    pub data: &'a [T],
    pub width: usize,
    pub height: usize,
    /// Elements (not bytes) between rows and between columns.
    pub row_stride: usize,
    pub col_stride: usize,
    pub threshold: T,
}

impl<'a, T: Copy + PartialOrd> StridedMask<'a, T> {
    /// None if the strides would read outside `data`.
    pub fn new(data: &'a [T], width: usize, height: usize, row_stride: usize, col_stride: usize, threshold: T) -> Option<Self> {
        if width == 0 || height == 0 {
            return Some(StridedMask { data, width: 0, height: 0, row_stride, col_stride, threshold });
        }
        let last = (height - 1).checked_mul(row_stride)?.checked_add((width - 1).checked_mul(col_stride)?)?;
        if last >= data.len() {
            return None;
        }
        Some(StridedMask { data, width, height, row_stride, col_stride, threshold })
    }
}

impl<T: Copy + PartialOrd> Mask for StridedMask<'_, T> {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    fn white(&self, x: usize, y: usize) -> bool {
        self.data[y * self.row_stride + x * self.col_stride] >= self.threshold
    }
}

#[derive(Clone, Debug)]
pub struct Params {
    /// Rows and columns between histogram samples.
    pub grid_stride: usize,
    /// Pixels of a snake's first step (it gallops up to `max_step_px`, ends at 1 px).
    pub step_px: usize,
    /// Longest snake step.
    pub max_step_px: usize,
    /// Steps the snake may cross a hole in the mask of at most this many pixels.
    pub gap_px: usize,
    /// Outer sides shorter than this are no gate.
    pub min_side_px: f64,
    /// Corners this close to the image border are marked invalid (the gate may be cut there).
    pub border_px: f64,
    /// The two walks to an outer corner (from either neighbour) must end this close.
    pub agree_px: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params { grid_stride: 12, step_px: 2, max_step_px: 8, gap_px: 1, min_side_px: 6.0, border_px: 1.5, agree_px: 3.0 }
    }
}

/// The longest grid stride, step and gap `detect` uses (px); larger ones are clamped to it, so
/// that the fixed-point walks cannot overflow.
pub const MAX_STEP_PX: usize = 4096;

impl Params {
    fn clamped(&self) -> Params {
        let c = |v: usize| v.min(MAX_STEP_PX);
        Params { grid_stride: c(self.grid_stride), step_px: c(self.step_px), max_step_px: c(self.max_step_px), gap_px: c(self.gap_px), ..self.clone() }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Outer TL, TR, BR, BL, inner TL, TR, BR, BL in image pixels.
    pub corners: [[f64; 2]; 8],
    pub valid: [bool; 8],
    /// Where the snake started (image pixels).
    pub start: [f64; 2],
    /// Mask values read, histograms included.
    pub pixels_read: usize,
    /// False when no gate was found (empty mask, or nothing gate-like at the start).
    pub found: bool,
}

impl Detection {
    fn none(pixels_read: usize) -> Self {
        Detection { corners: [[f64::NAN; 2]; 8], valid: [false; 8], start: [f64::NAN; 2], pixels_read, found: false }
    }
}

/// The sampler: reads the mask in roll-corrected coordinates and counts reads.
struct Sampler<'m, M: Mask> {
    mask: &'m M,
    cx: f64,
    cy: f64,
    cos: f64,
    sin: f64,
    reads: usize,
}

impl<M: Mask> Sampler<'_, M> {
    /// Sampler (u, v) -> image (x, y): rotate by the roll about the image centre.
    fn to_image(&self, u: f64, v: f64) -> (f64, f64) {
        let (du, dv) = (u - self.cx, v - self.cy);
        (self.cx + self.cos * du - self.sin * dv, self.cy + self.sin * du + self.cos * dv)
    }
    fn to_sampler(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        (self.cx + self.cos * dx + self.sin * dy, self.cy - self.sin * dx + self.cos * dy)
    }
    /// None when outside the image.
    fn white(&mut self, u: f64, v: f64) -> Option<bool> {
        let (x, y) = self.to_image(u, v);
        self.white_image(x, y)
    }
    /// The pixel nearest to image point (x, y); None when outside (NaN included).
    #[inline]
    fn white_image(&mut self, x: f64, y: f64) -> Option<bool> {
        let (xs, ys) = (x + 0.5, y + 0.5);
        // written so that NaN fails the test
        if !(xs >= 0.0 && ys >= 0.0 && xs < self.mask.width() as f64 && ys < self.mask.height() as f64) {
            return None;
        }
        self.reads += 1;
        Some(self.mask.white(xs as usize, ys as usize))
    }
}

/// Fixed point with 24 fractional bits: image coordinates up to 2^38 px, steps exact to 6e-8 px.
pub(crate) const FRACTION_BITS: u32 = 24;

/// The indices c in 0..n for which 0 <= p0 + c d < size, all in fixed point (exact, in
/// integers), as an inclusive range (empty when lo > hi). The image being convex, the points of
/// a line inside it form one range.
fn span_inside(p0: i64, d: i64, size: i64, n: i64) -> (i64, i64) {
    let floor_div = |a: i64, b: i64| a.div_euclid(b); // b > 0
    let ceil_div = |a: i64, b: i64| -(-a).div_euclid(b);
    let (lo, hi) = match d.signum() {
        0 if (0..size).contains(&p0) => (0, n - 1),
        0 => (1, 0),
        // p0 + c d >= 0 and <= size - 1
        1 => (ceil_div(-p0, d), floor_div(size - 1 - p0, d)),
        _ => (ceil_div(p0 - (size - 1), -d), floor_div(p0, -d)),
    };
    (lo.max(0), hi.min(n - 1))
}

/// Peak of the sparse row and column histograms, or None for an empty mask. The grid lies in
/// the sampler's (de-rotated) frame, so that the gate's sides are rows and columns of it and
/// the peaks fall on the nearest gate's bars whatever the bank; returns image pixels.
fn histogram_start<M: Mask>(s: &mut Sampler<'_, M>, stride: usize) -> Option<(usize, usize)> {
    let (w, h) = (s.mask.width() as f64, s.mask.height() as f64);
    let stride = stride.max(1) as f64;
    // the sampler square that covers the whole image at any roll
    let half = 0.5 * (w * w + h * h).sqrt();
    let n = ((2.0 * half) / stride).ceil() as usize + 1;
    let (u0, v0) = (s.cx - half, s.cy - half);
    let mut cols = vec![0u32; n];
    let mut rows = vec![0u32; n];
    let mut any = false;
    // Each grid row is walked in image pixels in fixed point: a read costs two integer
    // additions and two shifts instead of float arithmetic and saturating conversions (it
    // halved the histograms' time at 900 reads a frame). The part of the row whose nearest
    // pixels lie in the image is found exactly first, so the loop has no test; the pixel is
    // counted without a branch on its colour (on a grid the colours follow no pattern a branch
    // predictor could learn).
    let one = (1i64 << FRACTION_BITS) as f64;
    let fixed = |q: f64| (q * one) as i64;
    let (wf, hf) = ((s.mask.width() as i64) << FRACTION_BITS, (s.mask.height() as i64) << FRACTION_BITS);
    let (step_x, step_y) = (fixed(s.cos * stride), fixed(s.sin * stride));
    let mut reads = 0;
    for (ri, row) in rows.iter_mut().enumerate() {
        let (x0, y0) = s.to_image(u0, v0 + ri as f64 * stride);
        // a pixel centre at integer p covers [p - 0.5, p + 0.5): shifted by half a pixel, the
        // nearest pixel is the integer part
        let (x0, y0) = (fixed(x0 + 0.5), fixed(y0 + 0.5));
        let (ax, bx) = span_inside(x0, step_x, wf, n as i64);
        let (ay, by) = span_inside(y0, step_y, hf, n as i64);
        let (c0, c1) = (ax.max(ay), bx.min(by));
        if c0 > c1 {
            continue;
        }
        let (mut x, mut y) = (x0 + c0 * step_x, y0 + c0 * step_y);
        let mut in_row = 0u32;
        for col in &mut cols[c0 as usize..=c1 as usize] {
            let white = s.mask.white((x >> FRACTION_BITS) as usize, (y >> FRACTION_BITS) as usize) as u32;
            *col += white;
            in_row += white;
            x += step_x;
            y += step_y;
        }
        reads += (c1 + 1 - c0) as usize;
        *row += in_row;
        any |= in_row > 0;
    }
    s.reads += reads;
    if !any {
        return None;
    }
    let argmax = |v: &[u32]| v.iter().enumerate().max_by_key(|(i, &c)| (c, std::cmp::Reverse(*i))).map(|(i, _)| i).unwrap_or(0);
    let (u, v) = (u0 + argmax(&cols) as f64 * stride, v0 + argmax(&rows) as f64 * stride);
    let (x, y) = s.to_image(u, v);
    Some((x.round().clamp(0.0, w - 1.0) as usize, y.round().clamp(0.0, h - 1.0) as usize))
}

/// A white pixel near the histogram peak: first along the peak row and column, then on the
/// sparse grid nearest to it.
fn find_white_near<M: Mask>(s: &mut Sampler<'_, M>, x0: usize, y0: usize, stride: usize) -> Option<(usize, usize)> {
    let (w, h) = (s.mask.width(), s.mask.height());
    s.reads += 1;
    if s.mask.white(x0, y0) {
        return Some((x0, y0));
    }
    let reach = w.max(h);
    for d in 1..reach {
        for (x, y) in [(x0.wrapping_add(d), y0), (x0.wrapping_sub(d), y0), (x0, y0.wrapping_add(d)), (x0, y0.wrapping_sub(d))] {
            if x < w && y < h {
                s.reads += 1;
                if s.mask.white(x, y) {
                    return Some((x, y));
                }
            }
        }
        if d > 4 * stride {
            break;
        }
    }
    None
}

/// Slides from (u, v) in `dir` (diagonal, components +-1) over pixels of colour `want_white`:
/// the diagonal when it can, else one of its two axis directions, else along an axis while
/// stepping half as far back on the other (which follows an edge that leans up to 26 deg the
/// wrong way: de-rotation by an estimated roll is never exact, and lenses bend edges). Every
/// move gains at least one step towards the corner, so the walk ends; it ends where no move
/// is possible at 1 px. Returns the end and whether it stopped against the image border.
///
/// Ours: the step gallops. It starts at `step_px`, doubles after two moves in a row up to
/// `max_step_px`, and halves when no move is possible, down to 1 px, where a move may also
/// jump a hole of `gap_px`. A long side costs a few reads per `max_step_px` instead of a few
/// per `step_px`. A move longer than `step_px` must also find its midpoint of the colour, so
/// that no jump crosses more than `max_step_px / 2 - 1` pixels of the other colour (to another
/// gate's frame, say). Only probes at `step_px` or finer count as touching the border: a long
/// probe leaving the image says nothing about a corner well inside it.
fn snake<M: Mask>(s: &mut Sampler<'_, M>, start: (f64, f64), dir: (f64, f64), want_white: bool, p: &Params, max_steps: usize) -> ((f64, f64), bool) {
    // The walk runs in image pixels in the histograms' fixed point, shifted by half a pixel
    // (the nearest pixel is the integer part): the sampler's moves turned once by the roll,
    // so that a read costs integer additions and shifts, not a rotation and float conversions.
    let one = (1i64 << FRACTION_BITS) as f64;
    let fixed = |q: f64| (q * one) as i64;
    let turn = |du: f64, dv: f64| (fixed(s.cos * du - s.sin * dv), fixed(s.sin * du + s.cos * dv));
    let moves = [turn(dir.0, dir.1), turn(dir.0, 0.0), turn(0.0, dir.1), turn(dir.0, -0.5 * dir.1), turn(-0.5 * dir.0, dir.1)];
    let (x0, y0) = s.to_image(start.0, start.1);
    let (mut x, mut y) = (fixed(x0 + 0.5), fixed(y0 + 0.5));
    let (w, h) = (s.mask.width() as i64, s.mask.height() as i64);
    let read = |x: i64, y: i64, reads: &mut usize| -> Option<bool> {
        if x < 0 || y < 0 || x >> FRACTION_BITS >= w || y >> FRACTION_BITS >= h {
            return None;
        }
        *reads += 1;
        Some(s.mask.white((x >> FRACTION_BITS) as usize, (y >> FRACTION_BITS) as usize))
    };
    let mut reads = 0;
    let base = p.step_px.max(1) as i64;
    let top = (p.max_step_px.max(1) as i64).max(base);
    let mut step = base;
    let mut streak = 0;
    let mut at_border = false;
    for _ in 0..max_steps {
        let fine = step <= 1;
        let jumps = if fine { 1 + p.gap_px as i64 } else { 1 };
        let mut moved = false;
        'moves: for &(dx, dy) in &moves {
            // at 1 px a move may jump a hole of up to gap_px along its direction
            for k in 1..=jumps {
                let (nx, ny) = (x + dx * step * k, y + dy * step * k);
                match read(nx, ny, &mut reads) {
                    None => {
                        at_border |= step <= base;
                        break;
                    }
                    Some(c) if c == want_white => {
                        if step > base && read(x + (dx * step) / 2, y + (dy * step) / 2, &mut reads) != Some(want_white) {
                            break;
                        }
                        // only accept a jump when the landing pixel continues the colour
                        x = nx;
                        y = ny;
                        moved = true;
                        break 'moves;
                    }
                    Some(_) => {}
                }
            }
        }
        if moved {
            streak += 1;
            if streak >= 2 && step < top {
                step = (2 * step).min(top);
                streak = 0;
            }
        } else if fine {
            break;
        } else {
            step = (step / 2).max(1);
            streak = 0;
        }
    }
    s.reads += reads;
    (s.to_sampler(x as f64 / one - 0.5, y as f64 / one - 0.5), at_border)
}

/// The eight corners of the gate nearest to the camera (see the module documentation).
/// `roll_rad`: the camera's roll about its optical axis (positive: the image turns clockwise);
/// `hint`: a start point in image pixels to use instead of the histograms (e.g. the prior).
pub fn detect<M: Mask>(mask: &M, roll_rad: f64, hint: Option<[f64; 2]>, p: &Params) -> Detection {
    let (w, h) = (mask.width(), mask.height());
    // (the fixed point covers 2^38 px a side; no mask comes near)
    if w == 0 || h == 0 || w.max(h) >> 38 != 0 {
        return Detection::none(0);
    }
    let p = &p.clamped();
    let roll = if roll_rad.is_finite() { roll_rad } else { 0.0 };
    let mut s = Sampler { mask, cx: (w as f64 - 1.0) / 2.0, cy: (h as f64 - 1.0) / 2.0, cos: roll.cos(), sin: roll.sin(), reads: 0 };
    let start_px = match hint.filter(|q| q[0].is_finite() && q[1].is_finite()) {
        Some(q) => {
            let (x, y) = (q[0].round().clamp(0.0, w as f64 - 1.0) as usize, q[1].round().clamp(0.0, h as f64 - 1.0) as usize);
            find_white_near(&mut s, x, y, p.grid_stride)
        }
        None => histogram_start(&mut s, p.grid_stride).and_then(|(x, y)| find_white_near(&mut s, x, y, p.grid_stride)),
    };
    let Some((sx, sy)) = start_px else {
        return Detection::none(s.reads);
    };
    let start = s.to_sampler(sx as f64, sy as f64);
    let max_steps = 4 * (w + h);
    // Outer corners, each from the previous one, as the paper walks them.
    let dirs = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let mut outer = [(0.0, 0.0); 4];
    let mut outer_border = [false; 4];
    let mut from = start;
    for k in 0..4 {
        let (c, b) = snake(&mut s, from, dirs[k], true, p, max_steps);
        outer[k] = c;
        outer_border[k] = b;
        from = c;
    }
    // Ours: each corner again from its other neighbour. A walk can leave the gate where
    // another gate's frame touches it in the image; of the two candidates keep the one that
    // makes the quadrilateral closest to a parallelogram (what a gate seen in perspective is,
    // nearly).
    // Where the two walks disagree and one of them ran into the image border, the gate is cut
    // there: the corner is reported but flagged.
    let mut agree = [true; 4];
    for k in 0..4 {
        let opposite = |q: (f64, f64), o: &[(f64, f64); 4]| {
            let (a, bb, d) = (o[(k + 3) % 4], o[(k + 1) % 4], o[(k + 2) % 4]);
            let want = (a.0 + bb.0 - d.0, a.1 + bb.1 - d.1);
            (q.0 - want.0).powi(2) + (q.1 - want.1).powi(2)
        };
        let next = outer[(k + 1) % 4];
        let (c, b) = snake(&mut s, next, dirs[k], true, p, max_steps);
        let gap = ((c.0 - outer[k].0).powi(2) + (c.1 - outer[k].1).powi(2)).sqrt();
        agree[k] = gap <= p.agree_px || !(b || outer_border[k]);
        if opposite(c, &outer) < opposite(outer[k], &outer) {
            outer[k] = c;
            outer_border[k] = b;
        }
    }
    let side = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    let sides = [side(outer[0], outer[1]), side(outer[1], outer[2]), side(outer[2], outer[3]), side(outer[3], outer[0])];
    let mut det = Detection::none(0);
    det.start = [sx as f64, sy as f64];
    if sides.iter().all(|&l| l < p.min_side_px) {
        det.pixels_read = s.reads;
        return det;
    }
    // Inner corners. The paper walks black pixels from the outer corners' centroid; a gate
    // seen through the opening stops such a walk early. Ours: from each outer corner cross the
    // frame towards the centre until the mask turns black, then walk black pixels outwards to
    // the inner corner, which stays local to this gate's corner.
    let reach = sides.iter().fold(0.0f64, |m, &l| m.max(l));
    let mut inner = [(f64::NAN, f64::NAN); 4];
    let mut inner_ok = [false; 4];
    for k in 0..4 {
        let (du, dv) = (-dirs[k].0, -dirs[k].1);
        // 2 px steps (2.8 px along the diagonal): the entry only has to be in the opening
        let mut t = 2.0;
        let mut entry = None;
        while t < reach {
            let (u, v) = (outer[k].0 + du * t, outer[k].1 + dv * t);
            match s.white(u, v) {
                Some(false) => {
                    entry = Some((u, v));
                    break;
                }
                Some(true) => t += 2.0,
                None => break,
            }
        }
        if let Some(e) = entry {
            let (c, b) = snake(&mut s, e, dirs[k], false, p, max_steps);
            inner[k] = c;
            inner_ok[k] = !b;
        }
    }
    for k in 0..4 {
        let (x, y) = s.to_image(outer[k].0, outer[k].1);
        det.corners[k] = [x, y];
        let inside = x >= p.border_px && y >= p.border_px && x <= w as f64 - 1.0 - p.border_px && y <= h as f64 - 1.0 - p.border_px;
        det.valid[k] = !outer_border[k] && inside && agree[k];
        if inner_ok[k] {
            let (x, y) = s.to_image(inner[k].0, inner[k].1);
            det.corners[4 + k] = [x, y];
            // an inner corner must lie inside the outer quadrilateral's box
            let (ou0, ou1) = (outer[0].0.min(outer[3].0), outer[1].0.max(outer[2].0));
            let (ov0, ov1) = (outer[0].1.min(outer[1].1), outer[2].1.max(outer[3].1));
            det.valid[4 + k] = inner[k].0 > ou0 && inner[k].0 < ou1 && inner[k].1 > ov0 && inner[k].1 < ov1;
        }
    }
    det.found = true;
    det.pixels_read = s.reads;
    det
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xorshift64*: the property tests' seeded randomness.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n.max(1) as u64) as usize
        }
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn any_mask_any_setting_ends_with_corners_on_the_image_and_reads_bounded_pixels() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300, 0.0, 3.0];
        for case in 0..400 {
            let (w, h) = (1 + rng.below(160), 1 + rng.below(160));
            let m: Vec<u8> = match case % 4 {
                0 => (0..w * h).map(|_| if rng.unit() < 0.3 { 255 } else { 0 }).collect(),
                1 => vec![255; w * h],
                2 => vec![0; w * h],
                _ => frame_mask(w, h, rng.unit() * w as f64, rng.unit() * h as f64, 5.0 + rng.unit() * 60.0, rng.unit() * 40.0, rng.unit() * 6.3),
            };
            let roll = if case % 5 == 0 { odd[rng.below(odd.len())] } else { rng.unit() * 6.3 - 3.15 };
            let hint = (case % 3 == 0).then(|| [odd[rng.below(odd.len())], rng.unit() * w as f64]);
            let p = Params { grid_stride: rng.below(40), step_px: rng.below(10), max_step_px: rng.below(20), gap_px: [0, 1, 3, 1 << 40][rng.below(4)], ..Params::default() };
            let d = detect(&view(&m, w, h), roll, hint, &p);
            assert!(d.pixels_read <= 64 * w * h + 4096, "case {case}: read {} of {}x{}", d.pixels_read, w, h);
            for k in (0..8).filter(|&k| d.found && d.valid[k]) {
                let [x, y] = d.corners[k];
                assert!(x.is_finite() && y.is_finite() && x >= -1.0 && y >= -1.0 && x <= w as f64 + 1.0 && y <= h as f64 + 1.0, "case {case}: corner {k} at {x}, {y}");
            }
        }
    }

    /// A square frame (outer o, inner i half-sizes) centred at (cx, cy), turned by `rot`.
    fn frame_mask(w: usize, h: usize, cx: f64, cy: f64, o: f64, i: f64, rot: f64) -> Vec<u8> {
        let mut m = vec![0u8; w * h];
        let (c, s) = (rot.cos(), rot.sin());
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                let a = u.abs().max(v.abs());
                if a <= o && a > i {
                    m[y * w + x] = 255;
                }
            }
        }
        m
    }

    fn view(m: &[u8], w: usize, h: usize) -> StridedMask<'_, u8> {
        StridedMask::new(m, w, h, w, 1, 128).unwrap()
    }

    #[test]
    fn finds_the_corners_of_a_square_frame() {
        let (w, h) = (360, 360);
        let m = frame_mask(w, h, 180.0, 170.0, 80.0, 58.0, 0.0);
        let d = detect(&view(&m, w, h), 0.0, None, &Params::default());
        assert!(d.found);
        let want = [[100.0, 90.0], [260.0, 90.0], [260.0, 250.0], [100.0, 250.0], [122.0, 112.0], [238.0, 112.0], [238.0, 228.0], [122.0, 228.0]];
        for k in 0..8 {
            assert!(d.valid[k], "corner {k}");
            let e = ((d.corners[k][0] - want[k][0]).powi(2) + (d.corners[k][1] - want[k][1]).powi(2)).sqrt();
            assert!(e <= 1.5, "corner {k}: {:?} vs {:?}", d.corners[k], want[k]);
        }
        assert!((d.pixels_read as f64) < 0.03 * (w * h) as f64, "read {}", d.pixels_read);
    }

    #[test]
    fn the_galloping_step_reads_less_and_finds_the_same_corners() {
        let (w, h) = (360, 360);
        let m = frame_mask(w, h, 175.0, 185.0, 120.0, 100.0, 0.2);
        let fixed = detect(&view(&m, w, h), 0.2, None, &Params { max_step_px: 2, ..Params::default() });
        let gallop = detect(&view(&m, w, h), 0.2, None, &Params::default());
        assert!(fixed.found && gallop.found);
        for k in 0..8 {
            let e = ((fixed.corners[k][0] - gallop.corners[k][0]).powi(2) + (fixed.corners[k][1] - gallop.corners[k][1]).powi(2)).sqrt();
            assert!(e <= 1.5 && fixed.valid[k] == gallop.valid[k], "corner {k}: {:?} vs {:?}", fixed.corners[k], gallop.corners[k]);
        }
        // the histograms read the same; the walks read far less
        let hist = detect(&view(&m, w, h), 0.2, Some(fixed.start), &Params::default()).pixels_read;
        assert!(((gallop.pixels_read as f64) - hist as f64) < 0.6 * ((fixed.pixels_read as f64) - hist as f64), "{} vs {} (histogram {hist})", gallop.pixels_read, fixed.pixels_read);
    }

    #[test]
    fn a_long_step_never_jumps_a_gap_to_another_frame() {
        // two frames side by side, 5 px apart: walks from the left one stay on it
        let (w, h) = (360, 200);
        let mut m = frame_mask(w, h, 90.0, 100.0, 80.0, 60.0, 0.0);
        let right = frame_mask(w, h, 256.0, 100.0, 80.0, 60.0, 0.0);
        for (a, b) in m.iter_mut().zip(&right) {
            *a = (*a).max(*b);
        }
        let d = detect(&view(&m, w, h), 0.0, Some([20.0, 100.0]), &Params::default());
        assert!(d.found);
        assert!((d.corners[1][0] - 170.0).abs() <= 1.5 && (d.corners[2][0] - 170.0).abs() <= 1.5, "{:?}", d.corners);
    }

    #[test]
    fn the_histograms_read_exactly_the_grid_points_inside_the_image() {
        // the fixed-point spans against the points counted one by one in floats: on an empty
        // mask the snake reads nothing but the histograms' grid
        let stride = 12.0;
        for (w, h) in [(360usize, 360usize), (200, 90), (7, 300), (1, 1), (13, 2)] {
            let m = vec![0u8; w * h];
            for k in 0..40 {
                let roll = k as f64 * 0.173 - 3.4;
                let d = detect(&view(&m, w, h), roll, None, &Params::default());
                let (cx, cy, half) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0, 0.5 * ((w * w + h * h) as f64).sqrt());
                let n = ((2.0 * half) / stride).ceil() as usize + 1;
                let mut want = 0;
                for r in 0..n {
                    for c in 0..n {
                        let (du, dv) = (c as f64 * stride - half, r as f64 * stride - half);
                        let (x, y) = (cx + roll.cos() * du - roll.sin() * dv + 0.5, cy + roll.sin() * du + roll.cos() * dv + 0.5);
                        want += (x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64) as usize;
                    }
                }
                assert_eq!(d.pixels_read, want, "{w}x{h} roll {roll}");
            }
        }
    }

    #[test]
    fn roll_beyond_45_deg_keeps_the_corner_order() {
        let (w, h) = (360, 360);
        let rot = 60f64.to_radians();
        let m = frame_mask(w, h, 180.0, 180.0, 70.0, 50.0, rot);
        let d = detect(&view(&m, w, h), rot, None, &Params::default());
        assert!(d.found);
        // outer TL in the gate's own frame is (-70, -70), turned by the roll
        let (c, s) = (rot.cos(), rot.sin());
        let tl = [180.0 + c * -70.0 - s * -70.0, 180.0 + s * -70.0 + c * -70.0];
        let e = ((d.corners[0][0] - tl[0]).powi(2) + (d.corners[0][1] - tl[1]).powi(2)).sqrt();
        assert!(e < 2.5, "{:?} vs {:?}", d.corners[0], tl);
    }

    #[test]
    fn degenerate_masks_never_panic() {
        let p = Params::default();
        let empty = vec![0u8; 100 * 80];
        assert!(!detect(&view(&empty, 100, 80), 0.0, None, &p).found);
        let full = vec![255u8; 100 * 80];
        let d = detect(&view(&full, 100, 80), 0.3, None, &p);
        assert!(d.valid.iter().all(|v| !v) || d.found);
        let one = vec![255u8; 1];
        let _ = detect(&view(&one, 1, 1), 0.0, None, &p);
        let zero: Vec<u8> = vec![];
        assert!(!detect(&StridedMask::new(&zero, 0, 0, 0, 1, 128).unwrap(), 0.0, None, &p).found);
        assert!(StridedMask::new(&one, 2, 2, 2, 1, 128).is_none());
        // a gate cut by the border: the corners there are not valid
        let m = frame_mask(200, 200, 10.0, 100.0, 60.0, 40.0, 0.0);
        let d = detect(&view(&m, 200, 200), 0.0, None, &p);
        assert!(d.found && !d.valid[0] && !d.valid[3]);
        // steps and strides beyond MAX_STEP_PX are clamped (the fixed point cannot overflow)
        let huge = Params { grid_stride: usize::MAX, step_px: usize::MAX, max_step_px: usize::MAX, gap_px: usize::MAX, ..p.clone() };
        let _ = detect(&view(&m, 200, 200), 0.7, None, &huge);
        let _ = detect(&view(&m, 200, 200), 0.7, Some([100.0, 100.0]), &huge);
        // NaN roll and hint are ignored
        let _ = detect(&view(&m, 200, 200), f64::NAN, Some([f64::NAN, 3.0]), &p);
        let _ = detect(&view(&m, 200, 200), 1e300, Some([-1e9, 1e9]), &p);
    }

    #[test]
    fn pseudo_random_masks_never_panic() {
        let mut x: u64 = 0x9E3779B97F4A7C15;
        let p = Params::default();
        for n in 0..300 {
            let w = 1 + (n * 7) % 97;
            let h = 1 + (n * 13) % 89;
            let mut m = vec![0u8; w * h];
            for v in m.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *v = if x % 3 == 0 { 255 } else { 0 };
            }
            let roll = ((x % 1000) as f64 / 1000.0 - 0.5) * 7.0;
            let d = detect(&view(&m, w, h), roll, None, &p);
            assert!(d.pixels_read <= 100 * w * h + 1000);
        }
    }
}
