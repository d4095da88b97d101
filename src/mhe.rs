//! Bindings of the mhe crate: one RANSAC moving-horizon fit of one axis.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::NativeError;

/// mhe_fit(t_s, value, t_ref_s, *, iterations=200, hypothesis_samples=2, subset_fraction=0.8,
///         ridge_offset=0.1, ridge_velocity=10.0, inlier_threshold=0.5, min_samples=5, seed=0, weights=None)
///
/// Fits value ≈ offset + velocity * (t_s - t_ref_s) to the buffer (1-D float64 arrays of one
/// length) by RANSAC and ridge least squares (rust/mhe). Non-finite samples are dropped and
/// counted. `weights` (one per sample, positive) score the hypotheses and weight the inliers'
/// refit (rust/mhe fit_axis_weighted). Returns a dict: offset, velocity, t_ref_s, inliers, used, rejected_nonfinite, rms.
/// Raises EstimationError with too few finite samples, ParameterError for bad settings.
#[pyfunction]
#[pyo3(signature = (t_s, value, t_ref_s, *, iterations=200, hypothesis_samples=2, subset_fraction=0.8,
                    ridge_offset=0.1, ridge_velocity=10.0, inlier_threshold=0.5, min_samples=5, seed=0, weights=None))]
#[allow(clippy::too_many_arguments)]
pub fn mhe_fit<'py>(
    py: Python<'py>,
    t_s: PyReadonlyArray1<'py, f64>,
    value: PyReadonlyArray1<'py, f64>,
    t_ref_s: f64,
    iterations: usize,
    hypothesis_samples: usize,
    subset_fraction: f64,
    ridge_offset: f64,
    ridge_velocity: f64,
    inlier_threshold: f64,
    min_samples: usize,
    seed: u64,
    weights: Option<PyReadonlyArray1<'py, f64>>,
) -> Result<Bound<'py, PyDict>, NativeError> {
    let cfg = ::mhe::MheConfig { iterations, hypothesis_samples, subset_fraction, ridge_offset, ridge_velocity, inlier_threshold, min_samples };
    let t = t_s.as_array();
    let v = value.as_array();
    let t: Vec<f64> = t.iter().copied().collect();
    let v: Vec<f64> = v.iter().copied().collect();
    let w: Option<Vec<f64>> = weights.map(|w| w.as_array().iter().copied().collect());
    let mut rng = ::mhe::Rng::new(seed);
    let fit = py.detach(|| ::mhe::fit_axis_weighted(&t, &v, w.as_deref(), t_ref_s, &cfg, &mut rng)).map_err(NativeError::Mhe)?;
    let d = PyDict::new(py);
    let set = |k: &str, val: f64| d.set_item(k, val);
    (|| -> PyResult<()> {
        set("offset", fit.offset)?;
        set("velocity", fit.velocity)?;
        set("t_ref_s", fit.t_ref_s)?;
        d.set_item("inliers", fit.inliers)?;
        d.set_item("used", fit.used)?;
        d.set_item("rejected_nonfinite", fit.rejected_nonfinite)?;
        set("rms", fit.rms)
    })()
    .map_err(|e| NativeError::Value(e.to_string()))?;
    Ok(d)
}
