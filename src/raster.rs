//! Bindings of the raster crate: quad projection and polygon filling for the renderer.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyReadonlyArrayDyn, PyReadwriteArray3, PyReadwriteArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::arrays::{fisheye, Lens};
use crate::errors::NativeError;

/// fill_polygons(image, points, starts, values)
///
/// Fills polygons into `image` ((H, W) or (H, W, C) uint8, C-contiguous) in order, later ones
/// covering earlier ones: polygon k is `points[starts[k]:starts[k + 1]]` ((N, 2) float64 pixel
/// x, y; pixel centres at integers), filled with `values[k]` ((P, C) uint8). A pixel is inside
/// when its centre is (even-odd rule, half-open edges). Releases the GIL while drawing.
#[pyfunction]
pub fn fill_polygons(
    py: Python<'_>,
    mut image: PyReadwriteArrayDyn<'_, u8>,
    points: PyReadonlyArray2<'_, f64>,
    starts: PyReadonlyArray1<'_, i64>,
    values: PyReadonlyArray2<'_, u8>,
) -> Result<(), NativeError> {
    let (h, w, c) = image_dims(image.shape())?;
    let pts_shape = points.shape().to_vec();
    if pts_shape.len() != 2 || pts_shape[1] != 2 {
        return Err(NativeError::Value("points must be (N, 2) float64".into()));
    }
    if values.shape()[1] != c {
        return Err(NativeError::Value(format!("values must be (P, {c}) uint8 for this image")));
    }
    let pts = polygon_points(&points)?;
    let starts = polygon_starts(&starts)?;
    let values = values.as_slice().map_err(|_| NativeError::Value("values must be C-contiguous".into()))?.to_vec();
    let data = image.as_slice_mut().map_err(|_| NativeError::Value("image must be C-contiguous".into()))?;
    let mut canvas = raster::Canvas::new(data, w, h, c).map_err(NativeError::Raster)?;
    py.detach(|| raster::fill_polygons(&mut canvas, &pts, &starts, &values)).map_err(NativeError::Raster)
}

/// fill_textured(image, points, starts, texture, homography, tint, repeat, cutout, flat, textures, rays)
///
/// fill_polygons for a (H, W, 3) uint8 image whose polygons may be textured (rust/raster's
/// texture module): polygon k (`points[starts[k]:starts[k + 1]]`) is flat `flat[k]` ((P, 3)
/// uint8) when `texture[k]` ((P,) int64) is -1, else textured by `textures[texture[k]]` (a list
/// of pyramid levels, each (h, w, 3) uint8, finest first) through `homography[k]` ((P, 9)
/// float32, row-major, (s w, t w, w) = H ray), times `tint[k]` ((P, 3) float32), repeating
/// when `repeat[k]` ((P,) bool), its black texels holes when `cutout[k]` ((P,) bool). `rays`:
/// (H, W, 3) float32, each pixel centre's camera-frame ray. The pixels covered are exactly those
/// fill_polygons covers (less a cutout's holes). Releases the GIL.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn fill_textured(
    py: Python<'_>,
    mut image: PyReadwriteArray3<'_, u8>,
    points: PyReadonlyArray2<'_, f64>,
    starts: PyReadonlyArray1<'_, i64>,
    texture: PyReadonlyArray1<'_, i64>,
    homography: PyReadonlyArray2<'_, f32>,
    tint: PyReadonlyArray2<'_, f32>,
    repeat: PyReadonlyArray1<'_, bool>,
    cutout: PyReadonlyArray1<'_, bool>,
    flat: PyReadonlyArray2<'_, u8>,
    textures: Vec<Vec<PyReadonlyArray3<'_, u8>>>,
    rays: PyReadonlyArray3<'_, f32>,
) -> Result<(), NativeError> {
    let (h, w, c) = image_dims(image.shape())?;
    if c != 3 {
        return Err(NativeError::Value("fill_textured: image must be (H, W, 3) uint8".into()));
    }
    if points.shape()[1] != 2 {
        return Err(NativeError::Value("points must be (N, 2) float64".into()));
    }
    let p = texture.shape()[0];
    for (name, shape, cols) in [("homography", homography.shape(), 9), ("tint", tint.shape(), 3), ("flat", flat.shape(), 3)] {
        if shape != [p, cols] {
            return Err(NativeError::Value(format!("{name} must be ({p}, {cols}), one row a polygon, got {shape:?}")));
        }
    }
    for (name, shape) in [("repeat", repeat.shape()), ("cutout", cutout.shape())] {
        if shape[0] != p {
            return Err(NativeError::Value(format!("{name} must be ({p},) bool, got {shape:?}")));
        }
    }
    if rays.shape() != [h, w, 3] {
        return Err(NativeError::Value(format!("rays must be ({h}, {w}, 3) float32, got {:?}", rays.shape())));
    }
    let contiguous = |what: &str| NativeError::Value(format!("{what} must be C-contiguous"));
    let pts = polygon_points(&points)?;
    let starts = polygon_starts(&starts)?;
    let (hm, ti, fl) = (homography.as_slice().map_err(|_| contiguous("homography"))?, tint.as_slice().map_err(|_| contiguous("tint"))?, flat.as_slice().map_err(|_| contiguous("flat"))?);
    let (rp, cu) = (repeat.as_array(), cutout.as_array());
    let mut polys = Vec::with_capacity(p);
    for (k, &t) in texture.as_array().iter().enumerate() {
        let mut homography = [0f32; 9];
        homography.copy_from_slice(&hm[k * 9..k * 9 + 9]);
        polys.push(::raster::TexturedPolygon {
            texture: if t < 0 { None } else { Some(t as usize) },
            homography,
            tint: [ti[k * 3], ti[k * 3 + 1], ti[k * 3 + 2]],
            repeat: rp[k],
            cutout: cu[k],
            flat: [fl[k * 3], fl[k * 3 + 1], fl[k * 3 + 2]],
        });
    }
    let mut levels: Vec<Vec<::raster::TextureLevel<'_>>> = Vec::with_capacity(textures.len());
    for (k, tex) in textures.iter().enumerate() {
        let mut out = Vec::with_capacity(tex.len());
        for (l, level) in tex.iter().enumerate() {
            let shape = level.shape();
            if shape[2] != 3 {
                return Err(NativeError::Value(format!("texture {k} level {l} must be (h, w, 3) uint8, got {shape:?}")));
            }
            let data = level.as_slice().map_err(|_| contiguous(&format!("texture {k} level {l}")))?;
            out.push(::raster::TextureLevel { data, width: shape[1], height: shape[0] });
        }
        levels.push(out);
    }
    let rays = rays.as_slice().map_err(|_| contiguous("rays"))?;
    let data = image.as_slice_mut().map_err(|_| contiguous("image"))?;
    let mut canvas = raster::Canvas::new(data, w, h, 3).map_err(NativeError::Raster)?;
    py.detach(|| ::raster::fill_textured(&mut canvas, &pts, &starts, &polys, &levels, rays)).map_err(NativeError::Raster)
}

/// project_quads(quads_camera, lens, near_m, max_segment_px, near_pieces, limit_px)
///
/// Pixel polygons of quads ((N, 4, 3) float64, camera frame): `(points (M, 2) float64,
/// starts (N + 1,) int64)`, polygon k being `points[starts[k]:starts[k + 1]]`, as
/// fill_polygons takes them; a quad behind the near plane, off the image or not finite gives
/// an empty polygon. Edges are cut so that the fisheye's curves show (rust/raster's project
/// module says how). Releases the GIL while projecting.
#[pyfunction]
pub fn project_quads<'py>(
    py: Python<'py>,
    quads_camera: PyReadonlyArray3<'py, f64>,
    lens: Lens,
    near_m: f64,
    max_segment_px: f64,
    near_pieces: usize,
    limit_px: [f64; 2],
) -> Result<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<i64>>), NativeError> {
    if quads_camera.shape()[1..] != [4, 3] {
        return Err(NativeError::Value(format!("quads_camera must be (N, 4, 3) float64, got {:?}", quads_camera.shape())));
    }
    if !(near_m.is_finite() && near_m > 0.0 && max_segment_px.is_finite() && max_segment_px > 0.0 && (1..=1024).contains(&near_pieces)) {
        return Err(NativeError::Value(format!(
            "project_quads: near_m and max_segment_px must be positive and finite and near_pieces in 1..=1024, got {near_m}, {max_segment_px}, {near_pieces}"
        )));
    }
    let flat = quads_camera.as_slice().map_err(|_| NativeError::Value("quads_camera must be C-contiguous".into()))?;
    let quads: Vec<[[f64; 3]; 4]> = flat
        .chunks_exact(12)
        .map(|q| [[q[0], q[1], q[2]], [q[3], q[4], q[5]], [q[6], q[7], q[8]], [q[9], q[10], q[11]]])
        .collect();
    let cam = fisheye(lens);
    let opts = ::raster::ProjectOptions { near_m, max_segment_px, near_pieces, limit_px };
    let (points, ends) = py.detach(|| {
        let (mut points, mut ends) = (Vec::with_capacity(quads.len() * 16), Vec::with_capacity(quads.len()));
        ::raster::project_quads(&quads, &cam, &opts, &mut points, &mut ends);
        (points, ends)
    });
    let n = points.len();
    let flat_points: Vec<f64> = points.into_iter().flatten().collect();
    let points = Array2::from_shape_vec((n, 2), flat_points).unwrap_or_else(|_| Array2::zeros((0, 2))).into_pyarray(py);
    let starts: Vec<i64> = std::iter::once(0).chain(ends.into_iter().map(|e| e as i64)).collect();
    Ok((points, starts.into_pyarray(py)))
}

/// blur_passes(image, shifts)
///
/// The renderer's motion blur ((H, W, C) or (H, W) uint8, C-contiguous, in place): for each
/// (dx, dy) in `shifts`, every pixel becomes the average of itself and the pixel (dx, dy)
/// before it, rounded half to even; the strips a shift uncovers keep their pixels (rust/raster's
/// effects module). Byte for byte what shifting a copy and cv2.addWeighted(.5, .5) give.
/// Releases the GIL.
#[pyfunction]
pub fn blur_passes(py: Python<'_>, mut image: PyReadwriteArrayDyn<'_, u8>, shifts: Vec<(i64, i64)>) -> Result<(), NativeError> {
    let (h, w, c) = image_dims(image.shape())?;
    if shifts.len() > 64 {
        return Err(NativeError::Value(format!("at most 64 blur passes, got {}", shifts.len())));
    }
    let data = image.as_slice_mut().map_err(|_| NativeError::Value("image must be C-contiguous".into()))?;
    py.detach(|| {
        for (dx, dy) in shifts {
            raster::blur_pass(data, w, h, c, dx, dy);
        }
    });
    Ok(())
}

/// vignette_and_noise(image, gain, add, sub)
///
/// In place, byte by byte: image = saturate(saturate(round_half_even(image * gain / 255) + add)
/// - sub), what cv2.multiply(scale=1/255), cv2.add and cv2.subtract give one after the other;
/// all four arrays of one shape, uint8, C-contiguous. Releases the GIL.
#[pyfunction]
pub fn vignette_and_noise(
    py: Python<'_>,
    mut image: PyReadwriteArrayDyn<'_, u8>,
    gain: PyReadonlyArrayDyn<'_, u8>,
    add: PyReadonlyArrayDyn<'_, u8>,
    sub: PyReadonlyArrayDyn<'_, u8>,
) -> Result<(), NativeError> {
    let shape = image.shape().to_vec();
    for (name, s) in [("gain", gain.shape()), ("add", add.shape()), ("sub", sub.shape())] {
        if s != shape.as_slice() {
            return Err(NativeError::Value(format!("{name} must have the image's shape {shape:?}, got {s:?}")));
        }
    }
    let contiguous = |what: &str| NativeError::Value(format!("{what} must be C-contiguous"));
    let (g, a, s) = (gain.as_slice().map_err(|_| contiguous("gain"))?, add.as_slice().map_err(|_| contiguous("add"))?, sub.as_slice().map_err(|_| contiguous("sub"))?);
    let data = image.as_slice_mut().map_err(|_| contiguous("image"))?;
    py.detach(|| raster::vignette_and_noise(data, g, a, s));
    Ok(())
}

/// The polygons' points of fill_polygons and fill_textured ((N, 2) float64, C-contiguous).
fn polygon_points(points: &PyReadonlyArray2<'_, f64>) -> Result<Vec<[f64; 2]>, NativeError> {
    let flat = points.as_slice().map_err(|_| NativeError::Value("points must be C-contiguous".into()))?;
    Ok(flat.chunks_exact(2).map(|p| [p[0], p[1]]).collect())
}

/// Their starts ((P + 1,) int64), none negative.
fn polygon_starts(starts: &PyReadonlyArray1<'_, i64>) -> Result<Vec<usize>, NativeError> {
    starts
        .as_array()
        .iter()
        .map(|&s| usize::try_from(s).map_err(|_| NativeError::Value("starts must not be negative".into())))
        .collect()
}

fn image_dims(shape: &[usize]) -> Result<(usize, usize, usize), NativeError> {
    match shape {
        [h, w] => Ok((*h, *w, 1)),
        [h, w, c] => Ok((*h, *w, *c)),
        _ => Err(NativeError::Value("image must be (H, W) or (H, W, C) uint8".into())),
    }
}
