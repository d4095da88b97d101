"""Where the drone is, from a gate's corners (paper: "Localization via perspective-n-point").

Two solutions from the same undistorted corners:
- plain PnP: OpenCV's iterative Levenberg-Marquardt (`cv2.solvePnP`, SOLVEPNP_ITERATIVE) on the
  normalised image points, all six degrees of freedom (needs 4 corners);
- attitude-aided: roll and pitch held at the onboard attitude estimate, only the position and
  the yaw solved, then solved again with the corners moved from the frame's silhouette to its
  near face (rust/pnp gate_fix through racer._native.gate_fix), started from the plain
  solution or, with 3 corners, from the predicted pose. This is the measurement the estimator
  gets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from racer._native import gate_fix, pnp_inputs
from racer.camera import FisheyeCamera
from racer.errors import GeometryError
from racer.messages import GateMeasurement
from racer.geometry import wrap_angle
from racer.track import Gate
from racer.vision.mount import mount_yaw_sample


# ours: weight (normalised image units per radian) of the prior holding the aided solution's
# yaw near the estimate's. A distant gate says little about the yaw, and a free yaw there
# trades against the lateral position (seen on austin's podium, 14 m from g1: fixes 3.5 m
# off). Measured on austin on vision, seeds 0-15: no prior 13 finish, 0.02 14, 0.07 11 (the
# estimate's own yaw is off by up to the podium's 5 deg before the first gate).
YAW_PRIOR_WEIGHT = 0.02
# ours: the same prior where the pipeline solves without the gate-prior's replaced corners
# (PerceptionPipeline.hold_yaw_without_corrected): 1 deg of yaw then weighs as about 10 px,
# as the gyroscope's heading is far better than 3 corners' yaw
HELD_YAW_PRIOR_WEIGHT = 1.0
SILHOUETTE_ROUNDS = 1  # ours: re-solves with the corners moved from silhouette to near face (one is enough: the offsets vary slowly with the pose)
# ours: a fix from OUTLIER_MIN_CORNERS or more corners whose residual is above OUTLIER_ABOVE_PX
# is solved again without each corner in turn, and the best subset kept when its residual is
# below OUTLIER_KEEP_BELOW_FRAC of the whole set's (rust/pnp OutlierDrop): one wrong corner pulls
# a fix by metres, while a turned mount raises every corner's residual alike. The estimator
# still judges the fix by every corner's residual. From 5 corners the 4 left fit a distant
# gate's blur instead of the gate.
OUTLIER_ABOVE_PX = 6.0
OUTLIER_KEEP_BELOW_FRAC = 0.5
OUTLIER_MIN_CORNERS = 6


def plain_pnp(object_points: np.ndarray, normalized: np.ndarray, start: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray] | None:
    """OpenCV's camera-from-gate pose (rvec, tvec) from the gate-frame corners (n, 3) and
    their undistorted normalised points (n, 1, 2), or None (fewer than 4 or no solution).

    OpenCV's iterative Levenberg-Marquardt (solvePnPRefineLM) started, as SOLVEPNP_ITERATIVE
    starts on planar points, from the homography's pose (`start`, rust/pnp planar_start); from
    OpenCV's planar IPPE solution when there is none. Measured on the bench's 75 corner sets:
    this and SOLVEPNP_ITERATIVE agree to 1.2e-6 m (median; 1.8e-4 m at most); cold after
    GateNet ITERATIVE costs 258 us, IPPE + LM 200 us, this 115-140 us."""
    if len(normalized) < 4:
        return None
    try:
        if start is None:
            ok, rvec, tvec = cv2.solvePnP(object_points, normalized, _EYE3, None, flags=cv2.SOLVEPNP_IPPE)
            if not ok:
                return None
        else:
            rvec, tvec = start
        rvec, tvec = cv2.solvePnPRefineLM(object_points, normalized, _EYE3, None, rvec, tvec)
    except cv2.error:  # degenerate point sets (e.g. 4 nearly collinear corners) raise instead of failing
        return None
    return rvec, tvec  # (gate_fix starts at the prediction instead when these are not finite)


_EYE3 = np.eye(3)

def _flags(values: list[bool]) -> np.ndarray:
    a = np.array(values, dtype=bool)
    a.setflags(write=False)
    return a


# which corners the silhouette rounds move (solve's silhouette_corners): shared, read-only
ALL_CORNERS, INNER_CORNERS, NO_CORNERS = _flags([True] * 8), _flags([False] * 4 + [True] * 4), _flags([False] * 8)


def solve(t_frame_s: float, gate: Gate, camera: FisheyeCamera, corners_px: np.ndarray, use: np.ndarray,
          roll_rad: float, pitch_rad: float, predicted_ned_m: np.ndarray, predicted_yaw_rad: float,
          mask_shows: str = "silhouette", silhouette_corners: np.ndarray | None = None, hold_yaw: bool = False,
          drop_outlier: bool = True) -> GateMeasurement:
    """A GateMeasurement from the usable corners; raises GeometryError when there is none.

    roll/pitch: the attitude estimate at the frame time; predicted_*: the state estimate, the
    start when OpenCV has no solution and the yaw prior's centre. The attitude-aided solve and
    its silhouette rounds are one native call (rust/pnp gate_fix). `mask_shows`: what the
    network's masks mark (GateNetConfig.mask_shows); a mask of the face's band needs no
    silhouette rounds, its corners are the near face's. `silhouette_corners` (8 bools)
    overrides which corners the rounds move: those a network shows where the silhouette's
    are whatever its masks were meant to mark. `hold_yaw`: the yaw held at the predicted one
    (HELD_YAW_PRIOR_WEIGHT). `drop_outlier`: one wrong corner left out (OUTLIER_ABOVE_PX); the
    mount's sample is then not taken, as plain PnP solved with the outlier in."""
    corners_px = np.ascontiguousarray(corners_px, dtype=float)
    obj, normalized, used, start = pnp_inputs(corners_px, np.asarray(use, dtype=bool), gate.near_corners_gate_m, camera.lens)
    if len(normalized) < 3:
        raise GeometryError(f"PnP needs at least 3 usable corners the lens model can undo, got {len(normalized)}")
    plain = plain_pnp(obj, normalized, start)
    opencv = None if plain is None else (plain[0], plain[1], gate.world_from_gate, gate.center_ned_m)
    if silhouette_corners is None:
        silhouette_corners = ALL_CORNERS if mask_shows == "silhouette" else NO_CORNERS
    outlier = (OUTLIER_ABOVE_PX / camera.fx_px, OUTLIER_KEEP_BELOW_FRAC, OUTLIER_MIN_CORNERS) if drop_outlier else None
    body, yaw, rms, n_used, plain_body, distance_m, dropped, rms_all = gate_fix(
        corners_px, used, gate.near_corners_ned_m, gate.far_corners_ned_m, roll_rad, pitch_rad, camera.body_from_camera, camera.camera_in_body_m,
        camera.lens, predicted_ned_m, predicted_yaw_rad, opencv, yaw_prior_weight=HELD_YAW_PRIOR_WEIGHT if hold_yaw else YAW_PRIOR_WEIGHT,
        silhouette_rounds=SILHOUETTE_ROUNDS, silhouette_corners=silhouette_corners, drop_outlier=outlier)
    mount_yaw = math.nan if plain is None or dropped is not None else mount_yaw_sample(cv2.Rodrigues(np.asarray(plain[0], dtype=float))[0], gate.world_from_gate,
                                                               camera.body_from_camera, roll_rad, pitch_rad)
    return GateMeasurement(t_frame_s, gate.index, body, yaw, wrap_angle(yaw - gate.yaw_rad), n_used, rms * camera.fx_px, plain_body, distance_m, mount_yaw,
                           dropped_corner=dropped, residual_all_px=None if dropped is None else rms_all * camera.fx_px)
