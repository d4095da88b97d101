//! Polygon filling for the renderer.
//!
//! The rule: pixel (column c, row r) has its centre at (c, r) and belongs to a polygon when its
//! centre is inside by the even-odd rule, with edges half-open (a centre exactly on a left or
//! top edge is inside, on a right or bottom edge outside). So two polygons that share an edge
//! cover every pixel along it exactly once (no gaps, no double cover), and a mask drawn from
//! polygons equals the mask from casting a ray through every pixel centre.
//!
//! Nothing here panics on bad input: non-finite points skip their polygon, points far outside
//! the image are clipped row by row, polygons with fewer than three points draw nothing.

mod effects;
mod project;
mod texture;
pub use effects::{blur_pass, vignette_and_noise};
pub use project::{project_quads, ProjectOptions};
pub use texture::{fill_textured, TextureLevel, TexturedPolygon};

/// A mutable row-major image of `channels` bytes per pixel.
pub struct Canvas<'a> {
    pub data: &'a mut [u8],
    pub width: usize,
    pub height: usize,
    pub channels: usize,
}

#[derive(Debug, PartialEq, Eq)]
pub enum RasterError {
    /// The buffer is not width * height * channels bytes.
    BufferSize { expected: usize, got: usize },
    /// `starts` must rise from 0 to the number of points.
    BadStarts,
    /// One value of `channels` bytes per polygon is needed.
    BadValues { polygons: usize, values: usize, channels: usize },
    /// A textured polygon names a texture that is not there, or a texture level is malformed.
    BadTexture(String),
    /// The ray table is not one ray (3 floats) per pixel.
    BadRays { expected: usize, got: usize },
}

impl std::fmt::Display for RasterError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RasterError::BufferSize { expected, got } => {
                write!(f, "image buffer holds {got} bytes, expected {expected}")
            }
            RasterError::BadStarts => {
                write!(f, "polygon starts must rise from 0 to the number of points")
            }
            RasterError::BadValues { polygons, values, channels } => write!(
                f,
                "{polygons} polygons need {polygons} values of {channels} bytes, got {values} bytes"
            ),
            RasterError::BadTexture(msg) => write!(f, "{msg}"),
            RasterError::BadRays { expected, got } => {
                write!(f, "the ray table holds {got} floats, expected {expected} (3 a pixel)")
            }
        }
    }
}

impl<'a> Canvas<'a> {
    pub fn new(
        data: &'a mut [u8],
        width: usize,
        height: usize,
        channels: usize,
    ) -> Result<Self, RasterError> {
        let expected = width * height * channels;
        if data.len() != expected {
            return Err(RasterError::BufferSize { expected, got: data.len() });
        }
        Ok(Canvas { data, width, height, channels })
    }
}

/// Calls `span(row, c0, c1)` for every run of pixels `c0..=c1` of `row` whose centres are
/// inside the polygon (the rule above), clipped to a `width` x `height` image. `scratch` is
/// reused between calls. Nothing for fewer than three points or a non-finite one.
pub fn for_each_span(
    pts: &[[f64; 2]],
    width: usize,
    height: usize,
    scratch: &mut Vec<(i32, f64)>,
    mut span: impl FnMut(usize, usize, usize),
) {
    if pts.len() < 3 || pts.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
        return;
    }
    let h = height as i64;
    let w = width as i64;
    scratch.clear();
    let n = pts.len();
    for k in 0..n {
        let [x0, y0] = pts[k];
        let [x1, y1] = pts[(k + 1) % n];
        if y0 == y1 {
            continue;
        }
        let (ya, yb) = if y0 < y1 { (y0, y1) } else { (y1, y0) };
        // rows r with ya <= r < yb, clipped to the image
        let r0 = (ya.ceil() as i64).max(0);
        let r1 = ((yb.ceil() as i64) - 1).min(h - 1);
        if r0 > r1 {
            continue;
        }
        let slope = (x1 - x0) / (y1 - y0);
        for r in r0..=r1 {
            scratch.push((r as i32, x0 + (r as f64 - y0) * slope));
        }
    }
    scratch.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut i = 0;
    while i + 1 < scratch.len() {
        let (ra, xa) = scratch[i];
        let (rb, xb) = scratch[i + 1];
        if ra != rb {
            i += 1; // an unpaired crossing cannot happen for a closed polygon; skip safely
            continue;
        }
        let c0 = (xa.ceil() as i64).max(0);
        let c1 = ((xb.ceil() as i64) - 1).min(w - 1);
        if c0 <= c1 {
            span(ra as usize, c0 as usize, c1 as usize);
        }
        i += 2;
    }
}

/// Fills one polygon with `value` (`channels` bytes). `scratch` is reused between calls.
pub fn fill_polygon(
    canvas: &mut Canvas<'_>,
    pts: &[[f64; 2]],
    value: &[u8],
    scratch: &mut Vec<(i32, f64)>,
) {
    if value.len() != canvas.channels {
        return;
    }
    let c = canvas.channels;
    let width = canvas.width;
    // One row of the value, so that each span is a single memcpy.
    let template: Vec<u8> = if c == 1 { Vec::new() } else { value.repeat(width) };
    let data = &mut *canvas.data;
    for_each_span(pts, width, canvas.height, scratch, |row, c0, c1| {
        let span = &mut data[(row * width + c0) * c..(row * width + c1 + 1) * c];
        if c == 1 {
            span.fill(value[0]);
        } else {
            let n = span.len();
            span.copy_from_slice(&template[..n]);
        }
    });
}

/// `starts` must rise from 0 to the number of points: polygon k is `pts[starts[k]..starts[k + 1]]`.
pub(crate) fn check_starts(starts: &[usize], points: usize) -> Result<(), RasterError> {
    if starts.is_empty() || starts[0] != 0 || *starts.last().unwrap_or(&0) != points || starts.windows(2).any(|s| s[1] < s[0]) {
        return Err(RasterError::BadStarts);
    }
    Ok(())
}

/// Fills polygons in order (later ones cover earlier ones): polygon k is
/// `pts[starts[k]..starts[k + 1]]`, its value `values[k * channels..(k + 1) * channels]`.
pub fn fill_polygons(
    canvas: &mut Canvas<'_>,
    pts: &[[f64; 2]],
    starts: &[usize],
    values: &[u8],
) -> Result<(), RasterError> {
    check_starts(starts, pts.len())?;
    let polygons = starts.len() - 1;
    if values.len() != polygons * canvas.channels {
        return Err(RasterError::BadValues {
            polygons,
            values: values.len(),
            channels: canvas.channels,
        });
    }
    let mut scratch = Vec::with_capacity(4096);
    let c = canvas.channels;
    for k in 0..polygons {
        let poly = &pts[starts[k]..starts[k + 1]];
        fill_polygon(canvas, poly, &values[k * c..(k + 1) * c], &mut scratch);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn canvas(buf: &mut Vec<u8>, w: usize, h: usize) -> Canvas<'_> {
        Canvas::new(buf.as_mut_slice(), w, h, 1).unwrap()
    }

    #[test]
    fn square_covers_the_pixel_centres_inside() {
        let mut buf = vec![0u8; 12 * 12];
        let mut c = canvas(&mut buf, 12, 12);
        let sq = [[2.3, 2.0], [5.3, 2.0], [5.3, 8.0], [2.3, 8.0]];
        fill_polygon(&mut c, &sq, &[1], &mut Vec::new());
        let row5: Vec<usize> = (0..12).filter(|&x| buf[5 * 12 + x] == 1).collect();
        assert_eq!(row5, vec![3, 4, 5]);
        let col3: Vec<usize> = (0..12).filter(|&y| buf[y * 12 + 3] == 1).collect();
        assert_eq!(col3, vec![2, 3, 4, 5, 6, 7]);
    }

    #[test]
    fn shared_edges_cover_each_pixel_once() {
        let mut a = vec![0u8; 20 * 20];
        let mut b = vec![0u8; 20 * 20];
        let left = [[1.2, 1.7], [9.6, 3.1], [8.4, 18.2], [0.5, 15.0]];
        let right = [[9.6, 3.1], [19.0, 2.0], [18.0, 19.5], [8.4, 18.2]];
        fill_polygon(&mut canvas(&mut a, 20, 20), &left, &[1], &mut Vec::new());
        fill_polygon(&mut canvas(&mut b, 20, 20), &right, &[1], &mut Vec::new());
        for y in 3..18 {
            let mut seen = 0;
            for x in 0..20 {
                let both = a[y * 20 + x] + b[y * 20 + x];
                assert!(both <= 1, "double cover at {x},{y}");
                seen += both as usize;
            }
            assert!(seen > 10);
        }
    }

    #[test]
    fn bad_points_never_panic() {
        let mut buf = vec![0u8; 4 * 3 * 3];
        let mut c = Canvas::new(buf.as_mut_slice(), 4, 3, 3).unwrap();
        let mut s = Vec::new();
        fill_polygon(&mut c, &[[f64::NAN, 0.0], [1.0, 1.0], [2.0, 0.0]], &[1, 2, 3], &mut s);
        fill_polygon(&mut c, &[[-1e300, -1e300], [1e300, -1e300], [1e300, 1e300], [-1e300, 1e300]], &[7, 7, 7], &mut s);
        assert!(buf.iter().all(|&v| v == 7));
        let mut one = vec![0u8; 1];
        let mut c1 = Canvas::new(one.as_mut_slice(), 1, 1, 1).unwrap();
        fill_polygon(&mut c1, &[[0.0, 0.0], [1.0, 0.0]], &[1], &mut s);
        fill_polygon(&mut c1, &[[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]], &[9], &mut s);
        assert_eq!(
            fill_polygons(&mut c1, &[[0.0, 0.0]], &[0, 2], &[1]),
            Err(RasterError::BadStarts)
        );
        assert_eq!(one[0], 9);
        assert!(Canvas::new(one.as_mut_slice(), 2, 1, 1).is_err());
    }
}
