//! Bindings of the snake_gate crate.

use numpy::ndarray::{Array2, ArrayView2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{fixed, flags};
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

/// What snake_gate found. The corners stay in Rust until Python asks for them: the
/// gate-prior's binding reads them directly, so the pipeline's frame makes no numpy arrays
/// between the two stages (cold after GateNet, each array cost about a microsecond).
/// `SnakeGateDetection(corners, valid)` wraps corners found otherwise (tests, other finders).
#[pyclass(frozen, name = "SnakeGateDetection", module = "racer._native")]
pub struct PyDetection {
    pub det: ::snake_gate::Detection,
    pub refined: [bool; 8],
    pub refine_reads: usize,
}

#[pymethods]
impl PyDetection {
    #[new]
    fn new(corners: PyReadonlyArray2<'_, f64>, valid: PyReadonlyArray1<'_, bool>) -> Result<Self, NativeError> {
        let corners = fixed::<8, 2>(&corners, "corners")?;
        let valid = flags::<8>(&valid, "valid")?;
        let found = valid.iter().any(|&v| v);
        let det = ::snake_gate::Detection { corners, valid, start: [f64::NAN; 2], pixels_read: 0, found };
        Ok(PyDetection { det, refined: [false; 8], refine_reads: 0 })
    }
    /// (8, 2) float64: outer TL TR BR BL, inner TL TR BR BL, mask pixels; NaN where none.
    #[getter]
    fn corners<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Array2::from_shape_fn((8, 2), |(i, c)| self.det.corners[i][c]).into_pyarray(py)
    }
    /// (8,) bool.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.det.valid.to_vec().into_pyarray(py)
    }
    /// (8,) bool: moved to the crossing of its sides' edge lines.
    #[getter]
    fn refined<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.refined.to_vec().into_pyarray(py)
    }
    #[getter]
    fn found(&self) -> bool {
        self.det.found
    }
    /// Mask values the snake read, histograms included.
    #[getter]
    fn pixels_read(&self) -> usize {
        self.det.pixels_read
    }
    /// Mask values the refinement read.
    #[getter]
    fn refine_pixels_read(&self) -> usize {
        self.refine_reads
    }
    /// Where the snake started (x, y), mask pixels.
    #[getter]
    fn start(&self) -> (f64, f64) {
        (self.det.start[0], self.det.start[1])
    }
    fn __repr__(&self) -> String {
        let n = self.det.valid.iter().filter(|&&v| v).count();
        format!("SnakeGateDetection(found={}, valid corners={n}, pixels_read={})", if self.det.found { "True" } else { "False" }, self.det.pixels_read)
    }
}

/// snake_gate(mask, roll_rad=0.0, threshold=None, hint=None, grid_stride=12, step_px=2, max_step_px=8, gap_px=1, refine=True)
///
/// The eight corners of the nearest gate in `mask` ((H, W) uint8, or float32 probabilities;
/// any strides). `threshold`: a pixel is gate when >= threshold (default 128 for uint8, 0.5
/// for float32). `refine`: move the corners to the crossings of the sides' edge lines
/// (rust/snake_gate refine; undoes the network's rounded corners). Returns a
/// SnakeGateDetection.
///
/// The call keeps the GIL: it takes some 20 microseconds, and a thread that gives the GIL up
/// may wait a whole switch interval (5 ms) to get it back from a busy thread.
#[pyfunction]
#[pyo3(signature = (mask, roll_rad=0.0, threshold=None, hint=None, grid_stride=12, step_px=2, max_step_px=8, gap_px=1, refine=true))]
#[allow(clippy::too_many_arguments)]
pub fn snake_gate<'py>(
    mask: &Bound<'py, PyAny>,
    roll_rad: f64,
    threshold: Option<f64>,
    hint: Option<[f64; 2]>,
    grid_stride: usize,
    step_px: usize,
    max_step_px: usize,
    gap_px: usize,
    refine: bool,
) -> Result<PyDetection, NativeError> {
    if grid_stride == 0 || step_px == 0 || max_step_px == 0 {
        return Err(NativeError::Value("grid_stride, step_px and max_step_px must be at least 1".into()));
    }
    let params = ::snake_gate::Params { grid_stride, step_px, max_step_px, gap_px, ..Default::default() };
    // `cast` rather than `extract`: a failed try builds no Python exception
    let (det, refined, refine_reads) = if let Ok(m) = mask.cast::<PyArray2<u8>>() {
        let thr = threshold.unwrap_or(128.0).clamp(0.0, 255.0).ceil() as u8;
        let m = m.try_readonly().map_err(|e| NativeError::Value(format!("mask: {e}")))?;
        run(&NdMask { view: m.as_array(), threshold: thr }, roll_rad, hint, &params, refine)
    } else if let Ok(m) = mask.cast::<PyArray2<f32>>() {
        let thr = threshold.unwrap_or(0.5) as f32;
        let m = m.try_readonly().map_err(|e| NativeError::Value(format!("mask: {e}")))?;
        run(&NdMask { view: m.as_array(), threshold: thr }, roll_rad, hint, &params, refine)
    } else {
        let what = mask.getattr("shape").map(|s| s.to_string()).unwrap_or_else(|_| mask.get_type().to_string());
        return Err(NativeError::Value(format!("mask must be a 2-D uint8 or float32 array, got {what}")));
    };
    Ok(PyDetection { det, refined, refine_reads })
}
