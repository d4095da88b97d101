//! Bindings of the pnp crate: the attitude-aided position and yaw refinement.

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::errors::NativeError;

fn rows<const N: usize>(a: &PyReadonlyArray2<'_, f64>, what: &str) -> Result<Vec<[f64; N]>, NativeError> {
    let v = a.as_array();
    if v.ncols() != N {
        return Err(NativeError::Value(format!("{what} must be (N, {N}) float64, got {:?}", v.shape())));
    }
    Ok(v.rows().into_iter().map(|r| std::array::from_fn(|k| r[k])).collect())
}

/// refine_position_yaw(points_world, normalized, rest_of_rotation, position0, yaw0, max_iter=30, yaw_prior=None, yaw_prior_weight=0.0)
///
/// Camera position (world, m) and yaw (rad) such that world_from_camera = Rz(yaw) @
/// rest_of_rotation projects `points_world` ((N, 3), N >= 3) onto `normalized` ((N, 2)
/// undistorted normalised image points), roll and pitch held in `rest_of_rotation` (3, 3).
/// Starts at (position0, yaw0). Returns (position (3,), yaw_rad, rms, iterations); rms is in
/// normalised image units. `yaw_prior` with a positive `yaw_prior_weight` (normalised image
/// units per radian) adds a residual holding the yaw near it. Raises GeometryError when it
/// cannot be solved.
#[pyfunction]
#[pyo3(signature = (points_world, normalized, rest_of_rotation, position0, yaw0, max_iter=30, yaw_prior=None, yaw_prior_weight=0.0))]
#[allow(clippy::too_many_arguments)]
pub fn refine_position_yaw(
    py: Python<'_>,
    points_world: PyReadonlyArray2<'_, f64>,
    normalized: PyReadonlyArray2<'_, f64>,
    rest_of_rotation: PyReadonlyArray2<'_, f64>,
    position0: PyReadonlyArray1<'_, f64>,
    yaw0: f64,
    max_iter: usize,
    yaw_prior: Option<f64>,
    yaw_prior_weight: f64,
) -> Result<([f64; 3], f64, f64, usize), NativeError> {
    let pts = rows::<3>(&points_world, "points_world")?;
    let obs = rows::<2>(&normalized, "normalized")?;
    let a = rows::<3>(&rest_of_rotation, "rest_of_rotation")?;
    if a.len() != 3 {
        return Err(NativeError::Value("rest_of_rotation must be 3x3".into()));
    }
    let p0 = position0.as_array();
    if p0.len() != 3 {
        return Err(NativeError::Value("position0 must have 3 values".into()));
    }
    let a: [[f64; 3]; 3] = [a[0], a[1], a[2]];
    let p0 = [p0[0], p0[1], p0[2]];
    let prior = yaw_prior.map(|y| (y, yaw_prior_weight));
    let s = py.detach(|| ::pnp::refine_position_yaw_with_prior(&pts, &obs, &a, p0, yaw0, max_iter, prior)).map_err(NativeError::Pnp)?;
    Ok((s.position, s.yaw_rad, s.rms, s.iterations))
}
