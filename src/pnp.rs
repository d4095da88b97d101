//! Bindings of the pnp crate: one frame's attitude-aided gate fix.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{fisheye, fixed, flags, vec3, Lens};
use crate::errors::NativeError;

/// (body position (3,), yaw, rms, corners used, OpenCV's body position (3,) or None, distance to the gate,
/// the corner left out or None, the rms with every corner in).
type Fix<'py> = (Bound<'py, PyArray1<f64>>, f64, f64, usize, Option<Bound<'py, PyArray1<f64>>>, f64, Option<usize>, f64);

/// (rvec (3, 1), tvec (3, 1)) as OpenCV takes them.
type PoseArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);
/// (object points (n, 3), normalised points (n, 1, 2), used (8,), the planar start or None).
type PnpInputs<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>, Bound<'py, PyArray1<bool>>, Option<PoseArrays<'py>>);
/// (rvec, tvec, world_from_gate, gate centre).
type OpenCvArgs<'py> = (PyReadonlyArray2<'py, f64>, PyReadonlyArray2<'py, f64>, PyReadonlyArray2<'py, f64>, [f64; 3]);

/// pnp_inputs(corners_px, usable, object_points, lens)
///
/// What OpenCV's Levenberg-Marquardt PnP takes from one frame: of the usable corners (8, 2
/// full-frame pixels) that are finite, with a finite object point, and that the lens model can undo, the object points
/// (n, 3) (rows of `object_points` (8, 3), one plane x = const) and the undistorted normalised
/// points (n, 1, 2); which those are (8,) bool (rust/fisheye); and the camera-from-target
/// start (rvec (3, 1), tvec (3, 1)) from their homography (rust/pnp planar_start), or None
/// with fewer than 4 or a degenerate view.
#[pyfunction]
pub fn pnp_inputs<'py>(
    py: Python<'py>,
    corners_px: PyReadonlyArray2<'py, f64>,
    usable: PyReadonlyArray1<'py, bool>,
    object_points: PyReadonlyArray2<'py, f64>,
    lens: Lens,
) -> Result<PnpInputs<'py>, NativeError> {
    let corners = fixed::<8, 2>(&corners_px, "corners_px")?;
    let usable = flags::<8>(&usable, "usable")?;
    let object = fixed::<8, 3>(&object_points, "object_points")?;
    let mut obj = Vec::with_capacity(24);
    let cam = fisheye(lens);
    let mut used = [false; 8];
    let mut pts = Vec::with_capacity(16);
    for i in (0..8).filter(|&i| usable[i] && object[i].iter().all(|v| v.is_finite())) {
        if let Some(n) = cam.normalized(corners[i]) {
            used[i] = true;
            pts.extend(n);
            obj.extend(object[i]);
        }
    }
    let n = pts.len() / 2;
    let (o3, i2): (Vec<[f64; 3]>, Vec<[f64; 2]>) = ((0..n).map(|i| [obj[3 * i], obj[3 * i + 1], obj[3 * i + 2]]).collect(), (0..n).map(|i| [pts[2 * i], pts[2 * i + 1]]).collect());
    let start = ::pnp::planar_start(&o3, &i2).map(|(r, t)| {
        let col = |v: [f64; 3]| numpy::ndarray::Array2::from_shape_fn((3, 1), |(i, _)| v[i]).into_pyarray(py);
        (col(r), col(t))
    });
    let pts = numpy::ndarray::Array3::from_shape_vec((n, 1, 2), pts).map_err(|e| NativeError::Value(e.to_string()))?;
    let obj = numpy::ndarray::Array2::from_shape_vec((n, 3), obj).map_err(|e| NativeError::Value(e.to_string()))?;
    Ok((obj.into_pyarray(py), pts.into_pyarray(py), used.to_vec().into_pyarray(py), start))
}

/// gate_fix(corners_px, usable, near_world, far_world, roll_rad, pitch_rad, body_from_camera, camera_in_body_m, lens, predicted_body_world, predicted_yaw_rad, opencv=None, yaw_prior_weight=0.0, silhouette_rounds=1, silhouette_corners=None, max_iter=30, drop_outlier=None)
///
/// One frame's position fix in one call (rust/pnp gate_fix): the attitude-aided solve of the
/// usable corners (8, 2 full-frame pixels) against the gate's near face `near_world` (8, 3),
/// then the silhouette rounds with its far face `far_world` on the corners flagged in
/// `silhouette_corners` (8 bools; None: all of them). Roll and pitch are held; the
/// solve starts at OpenCV's six-DoF solution when `opencv` = (rvec (3,), tvec (3,),
/// world_from_gate (3, 3), gate centre (3,)) is given (solvePnP's camera-from-gate pose and
/// the gate's map pose) and finite, else at the prediction. A positive `yaw_prior_weight` holds the yaw
/// near `predicted_yaw_rad`. Returns (body position (3,), yaw_rad, rms in normalised image
/// units, the number of corners used, OpenCV's body position or None, the distance from the
/// body to the gate's centre, the corner left out as an outlier or None, the rms with every
/// corner in). `drop_outlier` = (above_rms, keep_below_frac, min_corners) tries the fix
/// without each corner when its rms is above `above_rms` (rust/pnp OutlierDrop). Raises
/// GeometryError when there is no solution.
#[pyfunction]
#[pyo3(signature = (corners_px, usable, near_world, far_world, roll_rad, pitch_rad, body_from_camera, camera_in_body_m, lens, predicted_body_world, predicted_yaw_rad, opencv=None, yaw_prior_weight=0.0, silhouette_rounds=1, silhouette_corners=None, max_iter=30, drop_outlier=None))]
#[allow(clippy::too_many_arguments)]
pub fn gate_fix<'py>(
    py: Python<'py>,
    corners_px: PyReadonlyArray2<'py, f64>,
    usable: PyReadonlyArray1<'py, bool>,
    near_world: PyReadonlyArray2<'py, f64>,
    far_world: PyReadonlyArray2<'py, f64>,
    roll_rad: f64,
    pitch_rad: f64,
    body_from_camera: PyReadonlyArray2<'py, f64>,
    camera_in_body_m: [f64; 3],
    lens: Lens,
    predicted_body_world: [f64; 3],
    predicted_yaw_rad: f64,
    opencv: Option<OpenCvArgs<'py>>,
    yaw_prior_weight: f64,
    silhouette_rounds: usize,
    silhouette_corners: Option<PyReadonlyArray1<'py, bool>>,
    max_iter: usize,
    drop_outlier: Option<(f64, f64, usize)>,
) -> Result<Fix<'py>, NativeError> {
    let corners = fixed::<8, 2>(&corners_px, "corners_px")?;
    let usable = flags::<8>(&usable, "usable")?;
    let near = fixed::<8, 3>(&near_world, "near_world")?;
    let far = fixed::<8, 3>(&far_world, "far_world")?;
    let silhouette_corners = match &silhouette_corners {
        Some(c) => flags::<8>(c, "silhouette_corners")?,
        None => [true; 8],
    };
    let mount = ::pnp::Mount { body_from_camera: fixed::<3, 3>(&body_from_camera, "body_from_camera")?, camera_in_body_m };
    let opencv = match opencv {
        Some((rvec, tvec, wfg, centre)) => {
            Some(::pnp::OpenCvPose { rvec: vec3(&rvec, "rvec")?, tvec: vec3(&tvec, "tvec")?, world_from_gate: fixed::<3, 3>(&wfg, "world_from_gate")?, gate_center_world_m: centre })
        }
        None => None,
    };
    let problem = ::pnp::GateFixProblem {
        camera: fisheye(lens),
        mount,
        corners_px: &corners,
        usable: &usable,
        near_world_m: &near,
        far_world_m: &far,
        roll_rad,
        pitch_rad,
        predicted_body_world_m: predicted_body_world,
        predicted_yaw_rad,
        opencv,
        yaw_prior: (yaw_prior_weight > 0.0).then_some((predicted_yaw_rad, yaw_prior_weight)),
        silhouette_rounds,
        silhouette_corners,
        max_iter,
        drop_outlier: drop_outlier.map(|(above_rms, keep_below_frac, min_corners)| ::pnp::OutlierDrop { above_rms, keep_below_frac, min_corners }),
    };
    // ~0.1-0.3 ms of Levenberg-Marquardt: the GIL is released so the estimator and control
    // threads run meanwhile (the inputs are owned copies above)
    let f = py.detach(|| ::pnp::gate_fix(&problem)).map_err(NativeError::Pnp)?;
    let arr = |v: [f64; 3]| v.to_vec().into_pyarray(py);
    Ok((arr(f.body_world_m), f.yaw_rad, f.rms, f.used.iter().filter(|&&u| u).count(), f.opencv_body_world_m.map(arr), f.distance_m, f.dropped, f.rms_all))
}
