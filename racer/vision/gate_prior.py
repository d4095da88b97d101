"""Gate-prior: check snake-gate's corners against where the next gate should be (paper:
"Gate-prior").

The expected gate (track map, state estimate, camera model with its distortion) is projected
into the image. For each contour (outer, inner) a detected corner is accepted when the two
sides next to it and the angle between them are within `tolerance` (25 %) of the projection's.
When a contour keeps at least two accepted corners, the rejected ones are replaced by the
prior's corners moved by the similarity transform that best maps the prior's accepted corners
onto the detected ones. After `recovery_s` (2 s) without any accepted corner, detections are
taken without the prior (the estimate may simply be wrong) until the prior agrees with what is
seen again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from racer._native import judge_gate_corners, project_fisheye
from racer.camera import FisheyeCamera
from racer.track import Gate

# The 8 labelled corners: outer TL, TR, BR, BL, inner TL, TR, BR, BL (Gate.corners_gate_m).
# The geometry (sides, angles, the similarity fit) is rust/gate_prior; this class keeps the
# state (recovery clock) and the counts.


def project_gate(gate: Gate, camera: FisheyeCamera, world_from_camera: np.ndarray, camera_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expected pixels (8, 2) of the gate's corners and whether each is in front."""
    pc = np.ascontiguousarray((gate.corners_ned_m() - camera_ned_m) @ world_from_camera)
    return project_fisheye(pc, camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, camera.k)


@dataclass
class PriorCounts:
    accepted: int = 0
    corrected: int = 0
    rejected: int = 0
    recoveries: int = 0
    frames: int = 0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class PriorResult:
    corners_px: np.ndarray  # (8, 2), corrected where the prior replaced a corner
    usable: np.ndarray  # (8,) bool: accepted or corrected
    accepted: np.ndarray
    corrected: np.ndarray
    recovering: bool


@dataclass
class GatePrior:
    tolerance: float = 0.25
    recovery_s: float = 2.0
    counts: PriorCounts = field(default_factory=PriorCounts)
    _last_accept_s: float | None = None
    _recovering: bool = False

    def reset(self, t_s: float) -> None:
        """A new gate: the clock for recovery starts again."""
        self._last_accept_s = t_s
        self._recovering = False

    def step(self, t_s: float, detected_px: np.ndarray, detected_valid: np.ndarray, prior_px: np.ndarray, prior_in_front: np.ndarray) -> PriorResult:
        self.counts.frames += 1
        if self._last_accept_s is None:
            self._last_accept_s = t_s
        if not self._recovering and t_s - self._last_accept_s > self.recovery_s:
            self._recovering = True
            self.counts.recoveries += 1
        det = np.ascontiguousarray(detected_px, dtype=float)
        valid = np.asarray(detected_valid, dtype=bool) & np.isfinite(det).all(axis=1)
        corners, checked, _, corrected = judge_gate_corners(det, valid, np.ascontiguousarray(prior_px, dtype=float),
                                                            np.ascontiguousarray(prior_in_front, dtype=bool), self.tolerance)
        if self._recovering and checked.any():
            self._recovering = False  # the estimate agrees with what is seen again
        if self._recovering:
            accepted, corrected, corners = valid.copy(), np.zeros(8, dtype=bool), det
        else:
            accepted = checked
        if checked.any():
            self._last_accept_s = t_s
        self.counts.accepted += int(accepted.sum())
        self.counts.corrected += int(corrected.sum())
        self.counts.rejected += int((valid & ~accepted).sum())
        return PriorResult(corners, accepted | corrected, accepted, corrected, self._recovering)
