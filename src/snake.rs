//! Bindings of the snake_gate crate.

use numpy::ndarray::ArrayView2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::NativeError;

/// A numpy view (any strides) read through the crate's Mask trait.
struct NdMask<'a, T> {
    view: ArrayView2<'a, T>,
    threshold: T,
}

impl<T: Copy + PartialOrd> ::snake_gate::Mask for NdMask<'_, T> {
    fn width(&self) -> usize {
        self.view.ncols()
    }
    fn height(&self) -> usize {
        self.view.nrows()
    }
    fn white(&self, x: usize, y: usize) -> bool {
        self.view[[y, x]] >= self.threshold
    }
}

fn run<M: ::snake_gate::Mask>(mask: &M, roll_rad: f64, hint: Option<[f64; 2]>, params: &::snake_gate::Params, refine: bool) -> (::snake_gate::Detection, [bool; 8], usize) {
    let mut det = ::snake_gate::detect(mask, roll_rad, hint, params);
    let (mut refined, mut reads) = ([false; 8], 0);
    if refine && det.found {
        let r = ::snake_gate::refine(mask, &det.corners, &det.valid, &::snake_gate::RefineParams::default());
        det.corners = r.corners;
        refined = r.refined;
        reads = r.pixels_read;
    }
    (det, refined, reads)
}

/// snake_gate(mask, roll_rad=0.0, threshold=None, hint=None, grid_stride=12, step_px=2, max_step_px=8, gap_px=1, refine=True)
///
/// The eight corners of the nearest gate in `mask` ((H, W) uint8, or float32 probabilities;
/// any strides). `threshold`: a pixel is gate when >= threshold (default 128 for uint8, 0.5
/// for float32). `refine`: move the corners to the crossings of the sides' edge lines
/// (rust/snake_gate refine; undoes the network's rounded corners). Returns a dict: corners
/// (8, 2) float64 (outer TL TR BR BL, inner TL TR BR BL; NaN where none), valid (8,) bool,
/// refined (8,) bool, found, pixels_read (the snake's), refine_pixels_read, start (x, y).
#[pyfunction]
#[pyo3(signature = (mask, roll_rad=0.0, threshold=None, hint=None, grid_stride=12, step_px=2, max_step_px=8, gap_px=1, refine=true))]
#[allow(clippy::too_many_arguments)]
pub fn snake_gate<'py>(
    py: Python<'py>,
    mask: &Bound<'py, PyAny>,
    roll_rad: f64,
    threshold: Option<f64>,
    hint: Option<[f64; 2]>,
    grid_stride: usize,
    step_px: usize,
    max_step_px: usize,
    gap_px: usize,
    refine: bool,
) -> Result<Bound<'py, PyDict>, NativeError> {
    if grid_stride == 0 || step_px == 0 || max_step_px == 0 {
        return Err(NativeError::Value("grid_stride, step_px and max_step_px must be at least 1".into()));
    }
    let params = ::snake_gate::Params { grid_stride, step_px, max_step_px, gap_px, ..Default::default() };
    let det = if let Ok(m) = mask.extract::<PyReadonlyArray2<'py, u8>>() {
        let thr = threshold.unwrap_or(128.0).clamp(0.0, 255.0).ceil() as u8;
        let view = m.as_array();
        py.detach(|| run(&NdMask { view, threshold: thr }, roll_rad, hint, &params, refine))
    } else if let Ok(m) = mask.extract::<PyReadonlyArray2<'py, f32>>() {
        let thr = threshold.unwrap_or(0.5) as f32;
        let view = m.as_array();
        py.detach(|| run(&NdMask { view, threshold: thr }, roll_rad, hint, &params, refine))
    } else {
        let what = mask.getattr("shape").map(|s| s.to_string()).unwrap_or_else(|_| mask.get_type().to_string());
        return Err(NativeError::Value(format!("mask must be a 2-D uint8 or float32 array, got {what}")));
    };
    let (det, refined, refine_reads) = det;
    let out = PyDict::new(py);
    let corners: Vec<f64> = det.corners.iter().flatten().copied().collect();
    let corners: Bound<'py, PyArray2<f64>> = corners.into_pyarray(py).reshape([8, 2]).map_err(|e| NativeError::Value(e.to_string()))?;
    let valid: Bound<'py, PyArray1<bool>> = det.valid.to_vec().into_pyarray(py);
    let set = |k: &str, v: Bound<'py, PyAny>| out.set_item(k, v).map_err(|e| NativeError::Value(e.to_string()));
    set("corners", corners.into_any())?;
    set("valid", valid.into_any())?;
    set("refined", refined.to_vec().into_pyarray(py).into_any())?;
    out.set_item("found", det.found).map_err(|e| NativeError::Value(e.to_string()))?;
    out.set_item("pixels_read", det.pixels_read).map_err(|e| NativeError::Value(e.to_string()))?;
    out.set_item("refine_pixels_read", refine_reads).map_err(|e| NativeError::Value(e.to_string()))?;
    out.set_item("start", det.start).map_err(|e| NativeError::Value(e.to_string()))?;
    Ok(out)
}
