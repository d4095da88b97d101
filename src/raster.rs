//! Bindings of the raster crate: polygon filling for the renderer.

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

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
    let shape = image.shape().to_vec();
    let (h, w, c) = match shape.as_slice() {
        [h, w] => (*h, *w, 1),
        [h, w, c] => (*h, *w, *c),
        _ => return Err(NativeError::Value("image must be (H, W) or (H, W, C) uint8".into())),
    };
    let pts_shape = points.shape().to_vec();
    if pts_shape.len() != 2 || pts_shape[1] != 2 {
        return Err(NativeError::Value("points must be (N, 2) float64".into()));
    }
    if values.shape()[1] != c {
        return Err(NativeError::Value(format!("values must be (P, {c}) uint8 for this image")));
    }
    let pts_flat = points.as_slice().map_err(|_| NativeError::Value("points must be C-contiguous".into()))?;
    let pts: Vec<[f64; 2]> = pts_flat.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    let starts: Vec<usize> = starts
        .as_array()
        .iter()
        .map(|&s| usize::try_from(s).map_err(|_| NativeError::Value("starts must not be negative".into())))
        .collect::<Result<_, _>>()?;
    let values = values.as_slice().map_err(|_| NativeError::Value("values must be C-contiguous".into()))?.to_vec();
    let data = image.as_slice_mut().map_err(|_| NativeError::Value("image must be C-contiguous".into()))?;
    let mut canvas = raster::Canvas::new(data, w, h, c).map_err(NativeError::Raster)?;
    py.detach(|| raster::fill_polygons(&mut canvas, &pts, &starts, &values)).map_err(NativeError::Raster)
}
