"""Where the drone is, from a gate's corners (paper: "Localization via perspective-n-point").

Two solutions from the same undistorted corners:
- plain PnP: OpenCV's iterative Levenberg-Marquardt (`cv2.solvePnP`, SOLVEPNP_ITERATIVE) on the
  normalised image points, all six degrees of freedom (needs 4 corners);
- attitude-aided: roll and pitch held at the onboard attitude estimate, only the position and
  the yaw solved (rust/pnp through racer._native.refine_position_yaw), started from the plain
  solution or, with 3 corners, from the predicted pose. This is the measurement the estimator
  gets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from racer._native import normalize_fisheye, refine_position_yaw, silhouette_offsets_px
from racer.camera import FisheyeCamera
from racer.errors import GeometryError
from racer.geometry import euler_from_matrix, rot_x, rot_y, rot_z, wrap_angle
from racer.track import Gate


# ours: weight (normalised image units per radian) of the prior holding the aided solution's
# yaw near the estimate's. A distant gate says little about the yaw, and a free yaw there
# trades against the lateral position (seen on austin's podium, 14 m from g1: fixes 3.5 m
# off). Measured on austin on vision, seeds 0-15: no prior 13 finish, 0.02 14, 0.07 11 (the
# estimate's own yaw is off by up to the podium's 5 deg before the first gate).
YAW_PRIOR_WEIGHT = 0.02
SILHOUETTE_ROUNDS = 1  # ours: re-solves with the corners moved from silhouette to near face (one is enough: the offsets vary slowly with the pose)


@dataclass(frozen=True)
class GateMeasurement:
    """A position fix from one gate in one frame."""

    t_frame_s: float  # exposure time of the frame
    gate_index: int
    position_ned_m: np.ndarray  # drone (body origin) in the world, through the gate's map pose
    yaw_rad: float  # body yaw from the attitude-aided solution
    relative_yaw_rad: float  # body yaw less the gate's yaw
    corners_used: int
    residual_px: float  # RMS reprojection error of the attitude-aided solution
    plain_position_ned_m: np.ndarray | None  # OpenCV's six-DoF solution, for comparison
    distance_m: float = math.nan  # from the drone to the gate's centre, by this solution

    def to_record(self) -> dict:
        return {
            "t_frame_s": self.t_frame_s,
            "gate_index": self.gate_index,
            "position_ned_m": self.position_ned_m.tolist(),
            "yaw_rad": self.yaw_rad,
            "relative_yaw_rad": self.relative_yaw_rad,
            "corners_used": self.corners_used,
            "residual_px": self.residual_px,
            "plain_position_ned_m": None if self.plain_position_ned_m is None else self.plain_position_ned_m.tolist(),
            "distance_m": self.distance_m,
        }


def normalized_points(camera: FisheyeCamera, corners_px: np.ndarray) -> np.ndarray:
    """Undistorted normalised image points (x/z, y/z) of pixels (N, 2); NaN where none."""
    return normalize_fisheye(np.ascontiguousarray(corners_px, dtype=float), camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, camera.k)


def plain_pnp(gate: Gate, normalized: np.ndarray, use: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(world_from_camera, camera position NED) from OpenCV, or None (fewer than 4 corners or
    no solution)."""
    if use.sum() < 4:
        return None
    obj = gate.corners_gate_m()[use].astype(np.float64)
    img = normalized[use].astype(np.float64).reshape(-1, 1, 2)
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, img, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error:  # degenerate point sets (e.g. 4 nearly collinear corners) raise instead of failing
        return None
    if not ok or not np.isfinite(tvec).all():
        return None
    cam_from_gate, _ = cv2.Rodrigues(rvec)
    gate_from_cam = cam_from_gate.T
    cam_in_gate = -gate_from_cam @ tvec.ravel()
    world_from_camera = gate.world_from_gate @ gate_from_cam
    return world_from_camera, gate.world_from_gate @ cam_in_gate + gate.center_ned_m


def solve(t_frame_s: float, gate: Gate, camera: FisheyeCamera, corners_px: np.ndarray, use: np.ndarray,
          roll_rad: float, pitch_rad: float, predicted_ned_m: np.ndarray, predicted_yaw_rad: float) -> GateMeasurement:
    """A GateMeasurement from the usable corners; raises GeometryError when there is none.

    roll/pitch: the attitude estimate at the frame time; predicted_*: the state estimate, the
    start when OpenCV has no solution."""
    use = np.asarray(use, dtype=bool) & np.isfinite(corners_px).all(axis=1)
    if use.sum() < 3:
        raise GeometryError(f"PnP needs at least 3 usable corners, got {int(use.sum())}")
    normalized = normalized_points(camera, corners_px)
    use = use & np.isfinite(normalized).all(axis=1)
    if use.sum() < 3:
        raise GeometryError(f"PnP needs at least 3 corners the lens model can undo, got {int(use.sum())}")
    plain = plain_pnp(gate, normalized, use)
    b = camera.body_from_camera
    if plain is not None:
        wfc, cam_pos = plain
        _, _, yaw0 = euler_from_matrix(wfc @ b.T)
        plain_body = cam_pos - (wfc @ b.T) @ camera.camera_in_body_m
    else:
        yaw0 = predicted_yaw_rad
        cam_pos = predicted_ned_m + rot_z(yaw0) @ rot_y(pitch_rad) @ rot_x(roll_rad) @ camera.camera_in_body_m
        plain_body = None
    # world_from_camera = Rz(yaw) @ A with A = Ry(pitch) Rx(roll) body_from_camera
    rest = rot_y(pitch_rad) @ rot_x(roll_rad) @ b
    world = gate.corners_ned_m()[use]
    prior = {"yaw_prior": float(predicted_yaw_rad), "yaw_prior_weight": YAW_PRIOR_WEIGHT} if YAW_PRIOR_WEIGHT > 0 else {}
    pos, yaw, rms, _ = refine_position_yaw(world, np.ascontiguousarray(normalized[use]), rest, np.asarray(cam_pos, dtype=float), float(yaw0), **prior)
    for _ in range(SILHOUETTE_ROUNDS):
        # The mask shows the frame's silhouette, not its near face: a frame 0.2 m deep seen at
        # 30 deg shows an opening narrower, and an outline wider, than its near face by several
        # pixels, which biases a near-face PnP by decimetres. Move the corners to where the
        # near face would be at this solution and solve again.
        wfc = rot_z(yaw) @ rest
        near_c = np.ascontiguousarray((gate.corners_ned_m(-1) - pos) @ wfc)
        far_c = np.ascontiguousarray((gate.corners_ned_m(+1) - pos) @ wfc)
        offsets = silhouette_offsets_px(near_c, far_c, camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, camera.k)
        fixed = normalized_points(camera, corners_px - offsets)
        if not np.isfinite(fixed[use]).all():
            break
        pos2, yaw2, rms2, _ = refine_position_yaw(world, np.ascontiguousarray(fixed[use]), rest, np.asarray(pos, dtype=float), float(yaw), **prior)
        if not (np.isfinite(pos2).all() and math.isfinite(yaw2)):
            break
        pos, yaw, rms = pos2, yaw2, rms2
    world_from_body = rot_z(yaw) @ rot_y(pitch_rad) @ rot_x(roll_rad)
    body = np.asarray(pos) - world_from_body @ camera.camera_in_body_m
    if not np.isfinite(body).all() or not math.isfinite(yaw):
        raise GeometryError("PnP gave a non-finite solution")
    return GateMeasurement(t_frame_s, gate.index, body, float(yaw), float(wrap_angle(yaw - gate.yaw_rad)), int(use.sum()),
                           float(rms * camera.fx_px), plain_body, float(np.linalg.norm(gate.center_ned_m - body)))
