//! Camera effects on a rendered image, in place and byte for byte what OpenCV gives for the
//! same steps (racer/sim/render.py used cv2.addWeighted, cv2.multiply, cv2.add, cv2.subtract):
//! - a line blur pass averages each pixel with the one `(dx, dy)` pixels before it, rounding
//!   half to even; the pixels the shift uncovers keep their value (they average with themselves);
//! - vignetting multiplies by a gain image (x * v / 255, rounded half to even), then sensor noise
//!   adds one image and subtracts another, both saturating.
//!
//! In place: a pass visits rows in the order that reads only rows it has not written yet (a
//! shift along the row reads a copy of the row).

/// (a + b) / 2 rounded half to even, as cv2.addWeighted(a, 0.5, b, 0.5, 0) gives for bytes.
#[inline]
fn average(a: u8, b: u8) -> u8 {
    let s = a as u16 + b as u16;
    let r = s >> 1;
    (r + (s & r & 1)) as u8 // branch-free, so the loops vectorise
}

/// x * g / 255 rounded to the nearest integer: never a tie (255 is odd), so half-up equals
/// OpenCV's half-to-even. The exact division-free form in 16 bits, so it vectorises widely.
#[inline]
fn scale_255(x: u8, g: u8) -> u8 {
    let p = x as u16 * g as u16 + 128;
    ((p + (p >> 8)) >> 8) as u8
}

/// One blur pass on a row-major image of `channels` bytes per pixel: pixel (x, y) becomes the
/// average of itself and pixel (x - dx, y - dy) where that is inside the image.
pub fn blur_pass(data: &mut [u8], width: usize, height: usize, channels: usize, dx: i64, dy: i64) {
    let (w, h) = (width as i64, height as i64);
    if data.len() != width * height * channels || (dx == 0 && dy == 0) || dx.abs() >= w || dy.abs() >= h {
        return;
    }
    let row = width * channels;
    let (x0, x1) = (dx.max(0) as usize, (w + dx.min(0)) as usize); // destination columns that have a source
    let n = (x1 - x0) * channels;
    let src_x = (x0 as i64 - dx) as usize * channels;
    let dst_x = x0 * channels;
    let mut scratch: Vec<u8> = Vec::with_capacity(if dy == 0 { n } else { 0 });
    let rows: Box<dyn Iterator<Item = i64>> = if dy > 0 { Box::new((dy..h).rev()) } else { Box::new(0..h + dy) };
    for y in rows {
        let (yd, ys) = (y as usize, (y - dy) as usize);
        if dy != 0 {
            // another row: read it whole, as it is not written before this one
            let (src, dst) = if ys < yd {
                let (lo, hi) = data.split_at_mut(yd * row);
                (&lo[ys * row + src_x..ys * row + src_x + n], &mut hi[dst_x..dst_x + n])
            } else {
                let (lo, hi) = data.split_at_mut(ys * row);
                (&hi[src_x..src_x + n], &mut lo[yd * row + dst_x..yd * row + dst_x + n])
            };
            for (d, s) in dst.iter_mut().zip(src) {
                *d = average(*d, *s);
            }
        } else {
            // the same row: its source part copied first (a row fits in L1), then averaged
            let line = &mut data[yd * row..(yd + 1) * row];
            scratch.clear();
            scratch.extend_from_slice(&line[src_x..src_x + n]);
            for (d, s) in line[dst_x..dst_x + n].iter_mut().zip(scratch.iter()) {
                *d = average(*d, *s);
            }
        }
    }
}

/// image = saturate(saturate(round_half_even(image * gain / 255) + add) - sub), byte by byte;
/// all four buffers the same length (the caller checks).
pub fn vignette_and_noise(image: &mut [u8], gain: &[u8], add: &[u8], sub: &[u8]) {
    for (((x, &g), &a), &s) in image.iter_mut().zip(gain).zip(add).zip(sub) {
        *x = scale_255(*x, g).saturating_add(a).saturating_sub(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_rounds_half_to_even() {
        assert_eq!(average(0, 1), 0);
        assert_eq!(average(1, 2), 2);
        assert_eq!(average(2, 3), 2);
        assert_eq!(average(255, 254), 254);
        assert_eq!(average(255, 255), 255);
    }

    #[test]
    fn the_integer_forms_equal_rounding_half_to_even_for_every_pair() {
        for a in 0..=255u8 {
            for b in 0..=255u8 {
                assert_eq!(average(a, b) as f64, ((a as f64 + b as f64) * 0.5).round_ties_even(), "{a} {b}");
                assert_eq!(scale_255(a, b) as f64, (a as f64 * b as f64 * (1.0 / 255.0)).round_ties_even(), "{a} {b}");
            }
        }
    }

    #[test]
    fn a_pass_reads_only_unwritten_pixels() {
        // a single row blurred to the right by 1: each pixel averages with its left neighbour's old value
        let mut row = vec![0u8, 100, 200, 50];
        blur_pass(&mut row, 4, 1, 1, 1, 0);
        assert_eq!(row, vec![0, 50, 150, 125]);
        let mut col = vec![0u8, 100, 200, 50];
        blur_pass(&mut col, 1, 4, 1, 0, -1);
        assert_eq!(col, vec![50, 150, 125, 50]);
    }

    #[test]
    fn shifts_beyond_the_image_change_nothing() {
        let mut img = vec![7u8; 12];
        blur_pass(&mut img, 2, 2, 3, 5, 0);
        blur_pass(&mut img, 2, 2, 3, 0, 0);
        assert_eq!(img, vec![7u8; 12]);
    }
}
