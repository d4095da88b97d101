//! Bindings of the gate_prior crate.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{bits, fisheye, fixed, flags, Lens};
use crate::errors::NativeError;
use crate::snake::PyDetection;

type Judged<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>);

/// judge_gate_corners(detected, valid, prior, prior_in_front, tolerance=0.25, scale_tolerance=0.0)
///
/// The gate-prior's judgement (rust/gate_prior): `detected` (8, 2) pixels with `valid` (8,)
/// against the projected `prior` (8, 2) with `prior_in_front` (8,). Returns (corners (8, 2),
/// with rejected ones corrected where a contour keeps two accepted; checked (8,): agreed with
/// the prior; accepted (8,) = checked; corrected (8,)). `scale_tolerance`: the prior's sides
/// are scaled to the detection's size by at most 1 + this either way (0: not at all).
#[pyfunction]
#[pyo3(signature = (detected, valid, prior, prior_in_front, tolerance=0.25, scale_tolerance=0.0))]
pub fn judge_gate_corners<'py>(
    py: Python<'py>,
    detected: PyReadonlyArray2<'py, f64>,
    valid: PyReadonlyArray1<'py, bool>,
    prior: PyReadonlyArray2<'py, f64>,
    prior_in_front: PyReadonlyArray1<'py, bool>,
    tolerance: f64,
    scale_tolerance: f64,
) -> Result<Judged<'py>, NativeError> {
    check_scale_tolerance(scale_tolerance)?;
    let det = fixed::<8, 2>(&detected, "detected")?;
    let valid = flags::<8>(&valid, "valid")?;
    let prior = fixed::<8, 2>(&prior, "prior")?;
    let front = flags::<8>(&prior_in_front, "prior_in_front")?;
    let usable = [front[..4].iter().all(|&f| f), front[4..].iter().all(|&f| f)];
    let j = ::gate_prior::judge(&det, &valid, &prior, usable, tolerance, scale_tolerance);
    let corners = Array2::from_shape_fn((8, 2), |(i, k)| j.corners[i][k]).into_pyarray(py);
    Ok((corners, j.accepted.to_vec().into_pyarray(py), j.accepted.to_vec().into_pyarray(py), j.corrected.to_vec().into_pyarray(py)))
}

/// (corners, usable, accepted bits, corrected bits, valid bits, agreed bits).
type InImage<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>, u32, u32, u32, u32);

/// judge_gate_in_image(detection, corners_world, world_from_camera, camera_world, lens, crop, tolerance=0.25, recovering=False, scale_tolerance=0.0)
///
/// One frame of the gate-prior in one call (the pipeline's path; `judge_gate_corners` is the
/// same judgement on given pixels): the corners of `detection` (a SnakeGateDetection, read
/// without numpy), in mask pixels, go to full-frame pixels by `crop` = (x0, y0, scale) (full pixel = (mask pixel + 0.5)
/// scale - 0.5 + (x0, y0)); the expected gate, `corners_world` (8, 3) seen from
/// `camera_world` (3,) turned by `world_from_camera` (3, 3), is projected by the fisheye
/// model and judged against them (rust/gate_prior judge_in_image). While `recovering`, and the
/// prior agrees with no corner, the detection is taken as it is. Returns (corners (8, 2) full-frame pixels, usable (8,) bool,
/// and as bit masks, bit i for corner i: accepted, corrected, valid (finite and flagged),
/// agreed (with the prior, recovering or not)).
#[pyfunction]
#[pyo3(signature = (detection, corners_world, world_from_camera, camera_world, lens, crop, tolerance=0.25, recovering=false, scale_tolerance=0.0))]
#[allow(clippy::too_many_arguments)]
pub fn judge_gate_in_image<'py>(
    py: Python<'py>,
    detection: PyRef<'py, PyDetection>,
    corners_world: PyReadonlyArray2<'py, f64>,
    world_from_camera: PyReadonlyArray2<'py, f64>,
    camera_world: [f64; 3],
    lens: Lens,
    crop: [f64; 3],
    tolerance: f64,
    recovering: bool,
    scale_tolerance: f64,
) -> Result<InImage<'py>, NativeError> {
    check_scale_tolerance(scale_tolerance)?;
    let (det_mask, flagged) = (&detection.det.corners, &detection.det.valid);
    let world = fixed::<8, 3>(&corners_world, "corners_world")?;
    let wfc = fixed::<3, 3>(&world_from_camera, "world_from_camera")?;
    let [x0, y0, scale] = crop;
    if !(x0.is_finite() && y0.is_finite() && scale.is_finite() && scale > 0.0) {
        return Err(NativeError::Value(format!("crop must be finite (x0, y0, scale > 0), got {crop:?}")));
    }
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(NativeError::Value(format!("tolerance must be finite and at least 0, got {tolerance}")));
    }
    if !(world.iter().flatten().chain(wfc.iter().flatten()).chain(camera_world.iter()).all(|v| v.is_finite())) {
        return Err(NativeError::Value("corners_world, world_from_camera and camera_world must be finite".into()));
    }
    let det: [[f64; 2]; 8] = std::array::from_fn(|i| [(det_mask[i][0] + 0.5) * scale - 0.5 + x0, (det_mask[i][1] + 0.5) * scale - 0.5 + y0]);
    let valid: [bool; 8] = std::array::from_fn(|i| flagged[i] && det[i][0].is_finite() && det[i][1].is_finite());
    let cam = fisheye(lens);
    let (j, _prior) = ::gate_prior::judge_in_image(&det, &valid, &cam, &world, &wfc, camera_world, tolerance, scale_tolerance);
    // a frame the prior agrees with ends a recovery (the caller's clock then restarts)
    let recovering = recovering && !j.accepted.iter().any(|&a| a);
    let (corners, accepted, corrected) = if recovering { (det, valid, [false; 8]) } else { (j.corners, j.accepted, j.corrected) };
    // a corner is never usable at a pixel that is not a number (a degenerate pose's projection)
    let usable: Vec<bool> = (0..8).map(|i| (accepted[i] || corrected[i]) && corners[i].iter().all(|v| v.is_finite())).collect();
    let corners = Array2::from_shape_fn((8, 2), |(i, c)| corners[i][c]).into_pyarray(py);
    Ok((corners, usable.into_pyarray(py), bits(&accepted), bits(&corrected), bits(&valid), bits(&j.accepted)))
}

fn check_scale_tolerance(scale_tolerance: f64) -> Result<(), NativeError> {
    if scale_tolerance.is_finite() && scale_tolerance >= 0.0 {
        Ok(())
    } else {
        Err(NativeError::Value(format!("scale_tolerance must be finite and at least 0, got {scale_tolerance}")))
    }
}

/// (pixels (N, 2), in front (N,)).
type Projected<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>);

/// project_fisheye(points_camera, lens, min_z=0.05)
///
/// Kannala-Brandt (OpenCV fisheye) projection of camera-frame points (N, 3) to pixels (N, 2)
/// (NaN where not in front) and the in-front flags (N,), rust/fisheye. For the few points of
/// one gate; the vectorised numpy projection in racer.camera serves large batches. `lens` =
/// (fx, fy, cx, cy, k), as FisheyeCamera.lens gives it, here and in every binding that projects.
#[pyfunction]
#[pyo3(signature = (points_camera, lens, min_z=0.05))]
pub fn project_fisheye<'py>(
    py: Python<'py>,
    points_camera: PyReadonlyArray2<'py, f64>,
    lens: Lens,
    min_z: f64,
) -> Result<Projected<'py>, NativeError> {
    let p = points_camera.as_array();
    if p.ncols() != 3 {
        return Err(NativeError::Value(format!("points_camera must be (N, 3) float64, got {:?}", p.shape())));
    }
    let n = p.nrows();
    let cam = fisheye(lens);
    let mut uv = Array2::from_elem((n, 2), f64::NAN);
    let mut front = vec![false; n];
    for i in 0..n {
        if let Some(q) = cam.project([p[[i, 0]], p[[i, 1]], p[[i, 2]]], min_z) {
            uv[[i, 0]] = q[0];
            uv[[i, 1]] = q[1];
            front[i] = true;
        }
    }
    Ok((uv.into_pyarray(py), front.into_pyarray(py)))
}

/// normalize_fisheye(pixels, lens)
///
/// Undistorted normalised image points (x/z, y/z) (N, 2) of pixels (N, 2), NaN where a pixel
/// has none (rust/fisheye).
#[pyfunction]
pub fn normalize_fisheye<'py>(
    py: Python<'py>,
    pixels: PyReadonlyArray2<'py, f64>,
    lens: Lens,
) -> Result<Bound<'py, PyArray2<f64>>, NativeError> {
    let p = pixels.as_array();
    if p.ncols() != 2 {
        return Err(NativeError::Value(format!("pixels must be (N, 2) float64, got {:?}", p.shape())));
    }
    let cam = fisheye(lens);
    let mut out = Array2::from_elem((p.nrows(), 2), f64::NAN);
    for i in 0..p.nrows() {
        if let Some(q) = cam.normalized([p[[i, 0]], p[[i, 1]]]) {
            out[[i, 0]] = q[0];
            out[[i, 1]] = q[1];
        }
    }
    Ok(out.into_pyarray(py))
}

/// frame_silhouette_px(near_px, far_px)
///
/// The 8 corners (8, 2) a gate frame with depth shows in the image, from the projected
/// corners (8, 2) of its near and far faces (rust/gate_prior, silhouette).
#[pyfunction]
pub fn frame_silhouette_px<'py>(py: Python<'py>, near_px: PyReadonlyArray2<'py, f64>, far_px: PyReadonlyArray2<'py, f64>) -> Result<Bound<'py, PyArray2<f64>>, NativeError> {
    let near = fixed::<8, 2>(&near_px, "near_px")?;
    let far = fixed::<8, 2>(&far_px, "far_px")?;
    let s = ::gate_prior::frame_silhouette(&near, &far);
    Ok(Array2::from_shape_fn((8, 2), |(i, j)| s[i][j]).into_pyarray(py))
}
