//! Bindings of the pointmass crate.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::errors::NativeError;

/// speed_profile(curvature, gravity_across, gravity_along, ds, force, drag_linear, drag_quadratic, max_speed, v_start)
///
/// The fastest speed (N,) of a point mass at each of N path samples `ds` apart (rust/pointmass):
/// `curvature` (N, 3) d2p/ds2, `gravity_across` (N, 3) and `gravity_along` (N,) gravity's parts
/// across and along the path; at most `force` m/s^2 of specific force; drag
/// `drag_linear v + drag_quadratic v^2` along the path. Pure arithmetic; it keeps the GIL (0.1 ms).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn speed_profile<'py>(
    py: Python<'py>,
    curvature: PyReadonlyArray2<'py, f64>,
    gravity_across: PyReadonlyArray2<'py, f64>,
    gravity_along: PyReadonlyArray1<'py, f64>,
    ds: f64,
    force: f64,
    drag_linear: f64,
    drag_quadratic: f64,
    max_speed: f64,
    v_start: f64,
) -> Result<Bound<'py, PyArray1<f64>>, NativeError> {
    let k = curvature.as_array();
    let g = gravity_across.as_array();
    let gt = gravity_along.as_array();
    let n = k.nrows();
    if k.ncols() != 3 || g.ncols() != 3 || g.nrows() != n || gt.len() != n {
        return Err(NativeError::Value(format!(
            "curvature and gravity_across must be (N, 3) and gravity_along (N,), got {:?}, {:?}, {:?}",
            k.shape(), g.shape(), gt.shape()
        )));
    }
    let samples: Vec<pointmass::Sample> = (0..n)
        .map(|i| pointmass::Sample {
            curvature: [k[[i, 0]], k[[i, 1]], k[[i, 2]]],
            gravity_across: [g[[i, 0]], g[[i, 1]], g[[i, 2]]],
            gravity_along: gt[i],
        })
        .collect();
    let limits = pointmass::Limits { force, drag_linear, drag_quadratic, max_speed };
    let w = pointmass::speed_squared(&samples, &limits, ds, v_start * v_start).map_err(NativeError::Profile)?;
    Ok(w.into_iter().map(|x| x.sqrt()).collect::<Vec<f64>>().into_pyarray(py))
}
