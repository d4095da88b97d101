//! Textured polygons. Which pixels a polygon covers is the pixel-centre rule of `for_each_span`,
//! exactly as for flat ones, so a mask drawn from the same polygons stays exact; only the colour
//! of a covered pixel differs: the texel where the pixel's ray meets the quad's plane.
//!
//! The ray of every pixel centre comes from a table (camera frame, computed once per camera
//! through the lens model), so the mapping is exact under the fisheye's distortion. For a quad
//! `o + s a + t b` (camera frame, s and t in [0, 1] across the texture) a ray `d` meets the plane
//! where `(s, t, 1) / lambda = [a b o]^-1 d`: one 3x3 product and one division a pixel, with the
//! homography `H = [a b o]^-1` computed once a quad by the caller.
//!
//! Along a row, the map is exact every `ROW_STEP` pixels and linear between (the classic
//! subdivided perspective mapping: no division and no ray a pixel); each such chunk reads one
//! level of the texture's pyramid, by its footprint in texels along the row and to the row
//! below. Nearest texel within the level: the renderer's frames are blurred and noised
//! afterwards, and bilinear lookups would double the cost.

use crate::{check_starts, for_each_span, Canvas, RasterError};

/// Pixels along a row between exact texture coordinates; they share one pyramid level.
const ROW_STEP: usize = 16;

/// One level of a texture pyramid: RGB bytes, row-major.
pub struct TextureLevel<'a> {
    pub data: &'a [u8],
    pub width: usize,
    pub height: usize,
}

/// How polygon k is coloured.
#[derive(Clone, Copy, Debug)]
pub struct TexturedPolygon {
    /// Index into the textures; `None`: flat, `flat` bytes.
    pub texture: Option<usize>,
    /// Row-major H with (s w, t w, w) = H d for the pixel's ray d.
    pub homography: [f32; 9],
    /// Texel multiplier per channel (shading and exposure; above 1 saturates).
    pub tint: [f32; 3],
    /// Texture coordinates outside [0, 1) repeat the texture (tiles); otherwise they clamp.
    pub repeat: bool,
    /// Black texels (0, 0, 0) are holes: the pixel keeps what is behind (a lattice, a round
    /// lamp). Only for quads that are in no mask: coverage is then no longer the polygon's.
    pub cutout: bool,
    pub flat: [u8; 3],
}

#[inline]
fn st(h: &[f32; 9], d: &[f32]) -> Option<(f32, f32)> {
    let w = h[6] * d[0] + h[7] * d[1] + h[8] * d[2];
    if w.is_nan() || w <= 1e-12 {
        return None; // the ray runs parallel to the plane or away from it
    }
    let inv = 1.0 / w;
    Some(((h[0] * d[0] + h[1] * d[1] + h[2] * d[2]) * inv, (h[3] * d[0] + h[4] * d[1] + h[5] * d[2]) * inv))
}

/// floor(log2(x)) for x >= 1 from the float's exponent; 0 below 1.
#[inline]
fn level_of(footprint_texels: f32) -> usize {
    if footprint_texels.is_nan() || footprint_texels < 2.0 {
        return 0;
    }
    (((footprint_texels.to_bits() >> 23) & 0xff) as i32 - 127).max(0) as usize
}

/// floor(f) without f32::floor, which without SSE4.1 (the portable wheel's baseline) is a libm
/// call; exact but for negative integers, which it takes one lower (harmless for a texel).
#[inline]
fn floor_i64(f: f32) -> i64 {
    f as i64 - (f < 0.0) as i64
}

/// The pixels of `out` (3 bytes each) from level `lv`, the texel coordinates starting at
/// (u, v) and stepping (du, dv) a pixel, each texel times the 8.8 fixed-point `tint`; with
/// `cutout`, black texels leave their pixel as it was.
#[inline]
#[allow(clippy::too_many_arguments)]
fn sample(out: &mut [u8], lv: &TextureLevel<'_>, tint: [u32; 3], (mut u, mut v, du, dv): (f32, f32, f32, f32), cutout: bool,
          col: impl Fn(f32) -> usize, row: impl Fn(f32) -> usize) {
    for px in out.chunks_exact_mut(3) {
        let i = (row(v) * lv.width + col(u)) * 3;
        let texel = &lv.data[i..i + 3];
        u += du;
        v += dv;
        if cutout && texel == [0, 0, 0] {
            continue;
        }
        for ch in 0..3 {
            px[ch] = ((texel[ch] as u32 * tint[ch] + 128) >> 8).min(255) as u8;
        }
    }
}

fn check(textures: &[Vec<TextureLevel<'_>>], polys: &[TexturedPolygon]) -> Result<(), RasterError> {
    for (k, levels) in textures.iter().enumerate() {
        if levels.is_empty() {
            return Err(RasterError::BadTexture(format!("texture {k} has no level")));
        }
        for (l, t) in levels.iter().enumerate() {
            if t.width == 0 || t.height == 0 || t.data.len() != t.width * t.height * 3 {
                return Err(RasterError::BadTexture(format!("texture {k} level {l}: not a non-empty (H, W, 3) uint8 image")));
            }
        }
    }
    for (k, p) in polys.iter().enumerate() {
        if let Some(t) = p.texture {
            if t >= textures.len() {
                return Err(RasterError::BadTexture(format!("polygon {k} names texture {t}, there are {}", textures.len())));
            }
        }
    }
    Ok(())
}

/// Fills polygons in order (later ones cover earlier ones) into a 3-channel canvas, flat or
/// textured: polygon k is `pts[starts[k]..starts[k + 1]]` coloured as `polys[k]` says; `rays`
/// holds the camera-frame ray of every pixel centre (width * height * 3 floats, row-major).
pub fn fill_textured(
    canvas: &mut Canvas<'_>,
    pts: &[[f64; 2]],
    starts: &[usize],
    polys: &[TexturedPolygon],
    textures: &[Vec<TextureLevel<'_>>],
    rays: &[f32],
) -> Result<(), RasterError> {
    check_starts(starts, pts.len())?;
    if canvas.channels != 3 || polys.len() != starts.len() - 1 {
        return Err(RasterError::BadValues { polygons: starts.len() - 1, values: polys.len() * 3, channels: canvas.channels });
    }
    let (w, h) = (canvas.width, canvas.height);
    if rays.len() != w * h * 3 {
        return Err(RasterError::BadRays { expected: w * h * 3, got: rays.len() });
    }
    check(textures, polys)?;
    let mut scratch = Vec::with_capacity(4096);
    let data = &mut *canvas.data;
    for (k, p) in polys.iter().enumerate() {
        let poly = &pts[starts[k]..starts[k + 1]];
        let Some(tex) = p.texture else {
            // one row of the colour, so that each span is a single memcpy (as fill_polygon)
            let template = p.flat.repeat(w);
            for_each_span(poly, w, h, &mut scratch, |row, c0, c1| {
                let span = &mut data[(row * w + c0) * 3..(row * w + c1 + 1) * 3];
                let n = span.len();
                span.copy_from_slice(&template[..n]);
            });
            continue;
        };
        let levels = &textures[tex];
        let (w0, h0) = (levels[0].width as f32, levels[0].height as f32);
        let hm = &p.homography;
        // the tint in 8.8 fixed point: integer arithmetic per channel, saturating at 255
        let tint = p.tint.map(|t| if t.is_finite() { (t.clamp(0.0, 255.0) * 256.0 + 0.5) as u32 } else { 0 });
        let ray = |row: usize, col: usize| &rays[(row * w + col) * 3..(row * w + col) * 3 + 3];
        for_each_span(poly, w, h, &mut scratch, |row, c0, c1| {
            let other_row = if row + 1 < h { row + 1 } else { row.saturating_sub(1) };
            let mut chunk = c0;
            while chunk <= c1 {
                let end = (chunk + ROW_STEP - 1).min(c1);
                // exact texture coordinates at the chunk's two ends, linear between (16 px of a
                // smooth map; the pixels covered, and so the mask, do not depend on it)
                let a = st(hm, ray(row, chunk));
                let b = if end > chunk { st(hm, ray(row, end)) } else { a };
                let below = st(hm, ray(other_row, chunk));
                let (Some((s0, t0)), Some((s1, t1))) = (a, b) else {
                    chunk = end + 1; // a ray parallel to the plane: nothing sensible to draw
                    continue;
                };
                let n = (end - chunk).max(1) as f32;
                let (ds, dt) = ((s1 - s0) / n, (t1 - t0) / n);
                let mut footprint = (ds * w0).abs().max((dt * h0).abs());
                if let Some((s2, t2)) = below {
                    footprint = footprint.max(((s2 - s0) * w0).abs()).max(((t2 - t0) * h0).abs());
                }
                let lv = &levels[level_of(footprint).min(levels.len() - 1)];
                let (lw, lh) = (lv.width, lv.height);
                let (fw, fh) = (lw as f32, lh as f32);
                let out_row = &mut data[(row * w + chunk) * 3..(row * w + end + 1) * 3];
                let uv = (s0 * fw, t0 * fh, ds * fw, dt * fh);
                // the wrap decided once a chunk, so that the pixel loop has no branch
                if !p.repeat {
                    let (mx, my) = (fw - 1.0, fh - 1.0);
                    sample(out_row, lv, tint, uv, p.cutout, |u| u.clamp(0.0, mx) as usize, |v| v.clamp(0.0, my) as usize);
                } else if lw.is_power_of_two() && lh.is_power_of_two() {
                    let (mx, my) = (lw as i64 - 1, lh as i64 - 1);
                    sample(out_row, lv, tint, uv, p.cutout, |u| (floor_i64(u) & mx) as usize, |v| (floor_i64(v) & my) as usize);
                } else {
                    let (nx, ny) = (lw as i64, lh as i64);
                    sample(out_row, lv, tint, uv, p.cutout, |u| floor_i64(u).rem_euclid(nx) as usize, |v| floor_i64(v).rem_euclid(ny) as usize);
                }
                chunk = end + 1;
            }
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rays of a pinhole camera with focal length f and centre (cx, cy).
    fn pinhole_rays(w: usize, h: usize, f: f32, cx: f32, cy: f32) -> Vec<f32> {
        let mut r = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                r.extend_from_slice(&[(x as f32 - cx) / f, (y as f32 - cy) / f, 1.0]);
            }
        }
        r
    }

    fn inverse(m: [[f64; 3]; 3]) -> [f32; 9] {
        let [a, b, c] = m;
        let det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0]);
        let cof = [
            b[1] * c[2] - b[2] * c[1], a[2] * c[1] - a[1] * c[2], a[1] * b[2] - a[2] * b[1],
            b[2] * c[0] - b[0] * c[2], a[0] * c[2] - a[2] * c[0], a[2] * b[0] - a[0] * b[2],
            b[0] * c[1] - b[1] * c[0], a[1] * c[0] - a[0] * c[1], a[0] * b[1] - a[1] * b[0],
        ];
        let mut out = [0f32; 9];
        for i in 0..9 {
            out[i] = (cof[i] / det) as f32;
        }
        out
    }

    /// H for the quad o + s a + t b: the inverse of the matrix with columns a, b, o.
    fn homography(o: [f64; 3], a: [f64; 3], b: [f64; 3]) -> [f32; 9] {
        inverse([[a[0], b[0], o[0]], [a[1], b[1], o[1]], [a[2], b[2], o[2]]])
    }

    #[test]
    fn a_fronto_parallel_quad_shows_its_texture_pixel_for_pixel() {
        // a 2x2 texture (red, green / blue, white) on a quad that fills 20x20 pixels exactly
        let tex = vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255];
        let levels = vec![vec![TextureLevel { data: &tex, width: 2, height: 2 }]];
        let (w, h) = (40usize, 40usize);
        let rays = pinhole_rays(w, h, 10.0, 0.0, 0.0);
        // at depth 1 m, f = 10 px: pixel x covers x / 10 m; the quad spans pixels 10..30
        let hm = homography([0.95, 0.95, 1.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]);
        let poly = TexturedPolygon { texture: Some(0), homography: hm, tint: [1.0; 3], repeat: false, cutout: false, flat: [0; 3] };
        let mut buf = vec![0u8; w * h * 3];
        let mut canvas = Canvas::new(&mut buf, w, h, 3).unwrap();
        let pts = [[9.5, 9.5], [29.5, 9.5], [29.5, 29.5], [9.5, 29.5]];
        fill_textured(&mut canvas, &pts, &[0, 4], &[poly], &levels, &rays).unwrap();
        let px = |x: usize, y: usize| [buf[(y * w + x) * 3], buf[(y * w + x) * 3 + 1], buf[(y * w + x) * 3 + 2]];
        assert_eq!(px(12, 12), [255, 0, 0]);
        assert_eq!(px(27, 12), [0, 255, 0]);
        assert_eq!(px(12, 27), [0, 0, 255]);
        assert_eq!(px(27, 27), [255, 255, 255]);
        assert_eq!(px(5, 5), [0, 0, 0]); // outside the polygon: untouched
        let covered = (0..w * h).filter(|&i| buf[i * 3..i * 3 + 3] != [0, 0, 0]).count();
        assert_eq!(covered, 400); // the same pixels a flat fill of the polygon covers
    }

    #[test]
    fn far_quads_read_a_coarser_level_and_flat_polygons_mix_in() {
        // level 0 a fine checker, level 1 grey: a quad 64 texels across drawn 8 px wide reads level >= 1
        let fine: Vec<u8> = (0..64 * 64).flat_map(|i| if (i % 64 + i / 64) % 2 == 0 { [255u8; 3] } else { [0u8; 3] }).collect();
        let grey = vec![128u8; 32 * 32 * 3];
        let levels = vec![vec![
            TextureLevel { data: &fine, width: 64, height: 64 },
            TextureLevel { data: &grey, width: 32, height: 32 },
        ]];
        let (w, h) = (20usize, 20usize);
        let rays = pinhole_rays(w, h, 10.0, 0.0, 0.0);
        let hm = homography([0.45, 0.45, 1.0], [0.8, 0.0, 0.0], [0.0, 0.8, 0.0]);
        let tex = TexturedPolygon { texture: Some(0), homography: hm, tint: [1.0; 3], repeat: false, cutout: false, flat: [0; 3] };
        let flat = TexturedPolygon { texture: None, homography: [0.0; 9], tint: [0.0; 3], repeat: false, cutout: false, flat: [9, 8, 7] };
        let mut buf = vec![0u8; w * h * 3];
        let mut canvas = Canvas::new(&mut buf, w, h, 3).unwrap();
        let pts = [[4.5, 4.5], [12.5, 4.5], [12.5, 12.5], [4.5, 12.5], [0.0, 15.0], [3.0, 15.0], [3.0, 18.0], [0.0, 18.0]];
        fill_textured(&mut canvas, &pts, &[0, 4, 8], &[tex, flat], &levels, &rays).unwrap();
        assert_eq!(&buf[(8 * w + 8) * 3..(8 * w + 8) * 3 + 3], &[128, 128, 128]);
        assert_eq!(&buf[(16 * w + 1) * 3..(16 * w + 1) * 3 + 3], &[9, 8, 7]);
    }

    #[test]
    fn cutout_texels_leave_what_is_behind() {
        let tex = vec![0, 0, 0, 200, 200, 200]; // a hole and a bar, side by side
        let levels = vec![vec![TextureLevel { data: &tex, width: 2, height: 1 }]];
        let (w, h) = (20usize, 10usize);
        let rays = pinhole_rays(w, h, 10.0, 0.0, 0.0);
        let hm = homography([-0.05, -0.05, 1.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let p = TexturedPolygon { texture: Some(0), homography: hm, tint: [1.0; 3], repeat: false, cutout: true, flat: [0; 3] };
        let mut buf = vec![7u8; w * h * 3];
        let mut c = Canvas::new(&mut buf, w, h, 3).unwrap();
        fill_textured(&mut c, &[[-0.5, -0.5], [19.5, -0.5], [19.5, 9.5], [-0.5, 9.5]], &[0, 4], &[p], &levels, &rays).unwrap();
        assert_eq!(&buf[(5 * w + 3) * 3..(5 * w + 3) * 3 + 3], &[7, 7, 7]);
        assert_eq!(&buf[(5 * w + 15) * 3..(5 * w + 15) * 3 + 3], &[200, 200, 200]);
    }

    #[test]
    fn bad_tables_are_errors_not_panics() {
        let tex = vec![0u8; 3];
        let levels = vec![vec![TextureLevel { data: &tex, width: 1, height: 1 }]];
        let mut buf = vec![0u8; 4 * 4 * 3];
        let rays = pinhole_rays(4, 4, 1.0, 0.0, 0.0);
        let p = TexturedPolygon { texture: Some(3), homography: [0.0; 9], tint: [1.0; 3], repeat: true, cutout: false, flat: [0; 3] };
        let pts = [[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]];
        let mut c = Canvas::new(&mut buf, 4, 4, 3).unwrap();
        assert!(matches!(fill_textured(&mut c, &pts, &[0, 3], &[p], &levels, &rays), Err(RasterError::BadTexture(_))));
        assert!(matches!(fill_textured(&mut c, &pts, &[0, 3], &[p], &levels, &rays[..3]), Err(RasterError::BadRays { .. })));
        let ok = TexturedPolygon { texture: Some(0), homography: [0.0; 9], ..p }; // w = 0 everywhere: nothing drawn
        fill_textured(&mut c, &pts, &[0, 3], &[ok], &levels, &rays).unwrap();
        let nan = TexturedPolygon { homography: [f32::NAN; 9], ..ok };
        fill_textured(&mut c, &pts, &[0, 3], &[nan], &levels, &rays).unwrap();
        assert!(buf.iter().all(|&v| v == 0));
    }
}
