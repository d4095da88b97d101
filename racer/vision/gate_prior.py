"""Gate-prior: check snake-gate's corners against where the next gate should be (paper:
"Gate-prior").

The expected gate (track map, state estimate, camera model with its distortion) is projected
into the image. For each contour (outer, inner) a detected corner is accepted when the two
sides next to it and the angle between them are within `tolerance` (25 %) of the projection's,
its size first matched to the detection's within `scale_tolerance` (ours: an estimate carrying
a map's metres of error sees the gate nearer or farther than it is; judged on size alone, the
good corners were rejected and the correction put in the wrong perspective's).
When a contour keeps at least two accepted corners, the rejected ones are replaced by the
prior's corners moved by the similarity transform that best maps the prior's accepted corners
onto the detected ones. After `recovery_s` (2 s) without any accepted corner, detections are
taken without the prior (the estimate may simply be wrong) until the prior agrees with what is
seen again.

Ours, beyond the paper: on the way to the first gate the accepted corners must also sit where
the prior expects the gate in the image, within `position_tolerance` gate sizes of the
projection (the paper checks the shape alone, so a gate of the same size elsewhere in view
passes: on a hairpin's start the return leg's gates, 7 m aside, were taken for the first
gate). Only there: the estimate is then the podium's, good to a metre, while after a passage
it carries the map's errors, which the fixes must be free to correct (a gate yawed 40 deg
moves the next one 6 m in the estimate's frame). Off while recovering, as the shape check is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from racer._native import SnakeGateDetection, judge_gate_corners, judge_gate_in_image, project_fisheye
from racer.camera import FisheyeCamera
from racer.track import Gate, map_declared_off

# The 8 labelled corners: outer TL, TR, BR, BL, inner TL, TR, BR, BL (Gate.corners_gate_m).
# The geometry (sides, angles, the similarity fit) is rust/gate_prior; this class keeps the
# state (recovery clock) and the counts.


def project_gate(gate: Gate, camera: FisheyeCamera, world_from_camera: np.ndarray, camera_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expected pixels (8, 2) of the gate's corners and whether each is in front."""
    pc = np.ascontiguousarray((gate.corners_ned_m() - camera_ned_m) @ world_from_camera)
    return project_fisheye(pc, camera.lens)


@dataclass
class PriorCounts:
    accepted: int = 0
    corrected: int = 0
    rejected: int = 0
    recoveries: int = 0
    frames: int = 0
    misplaced: int = 0  # frames whose corners had the gate's shape but not its place in the image

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class PriorResult:
    corners_px: np.ndarray  # (8, 2), corrected where the prior replaced a corner
    usable: np.ndarray  # (8,) bool: accepted or corrected
    accepted_bits: int  # bit i: corner i agreed with the prior (or, recovering, was taken as seen)
    corrected_bits: int  # bit i: corner i was replaced from the prior's shape
    recovering: bool

    @property
    def accepted(self) -> np.ndarray:
        return flags_from_bits(self.accepted_bits)

    @property
    def corrected(self) -> np.ndarray:
        return flags_from_bits(self.corrected_bits)


@dataclass
class GatePrior:
    tolerance: float = 0.25
    scale_tolerance: float = 0.3  # ours: the prior's size may be off by up to 1.3x either way before its sides are judged (0: the paper's bare size check)
    position_tolerance: float = 1.5  # ours: gate sizes (mean outer side in the image) between where the corners are and where the prior projects them; 0: no check
    position_check_gates: int = 1  # ours: the position check holds for the first this many gates
    recovery_s: float = 2.0
    counts: PriorCounts = field(default_factory=PriorCounts)
    _last_accept_s: float | None = None
    _recovering: bool = False

    def reset(self, t_s: float) -> None:
        """A new gate: the clock for recovery starts again."""
        self._last_accept_s = t_s
        self._recovering = False

    def _clock(self, t_s: float) -> bool:
        """Advances the recovery clock for a frame at t_s; True while recovering."""
        self.counts.frames += 1
        if self._last_accept_s is None:
            self._last_accept_s = t_s
        if not self._recovering and t_s - self._last_accept_s > self.recovery_s:
            self._recovering = True
            self.counts.recoveries += 1
        return self._recovering

    def _agreed(self, t_s: float, any_agreed: bool) -> None:
        if any_agreed:
            self._recovering = False  # the estimate agrees with what is seen again
            self._last_accept_s = t_s

    def step(self, t_s: float, detected_px: np.ndarray, detected_valid: np.ndarray, prior_px: np.ndarray, prior_in_front: np.ndarray,
             gate_index: int | None = None) -> PriorResult:
        """One frame on given pixels (full frame): detected corners against the prior's.
        `gate_index`: the gate's place in the track, for the position check (None: none)."""
        recovering = self._clock(t_s)
        det = np.ascontiguousarray(detected_px, dtype=float)
        valid = np.asarray(detected_valid, dtype=bool) & np.isfinite(det).all(axis=1)
        prior_px = np.ascontiguousarray(prior_px, dtype=float)
        prior_in_front = np.ascontiguousarray(prior_in_front, dtype=bool)
        corners, checked, _, corrected = judge_gate_corners(det, valid, prior_px, prior_in_front, self.tolerance, self.scale_tolerance)
        if checked.any() and not recovering and self._misplaced(corners, checked | corrected, prior_px, prior_in_front, gate_index):
            checked, corrected = np.zeros(8, dtype=bool), np.zeros(8, dtype=bool)
        if recovering and not checked.any():  # (a frame the prior agrees with ends the recovery)
            accepted, corrected, corners = valid.copy(), np.zeros(8, dtype=bool), det
        else:
            accepted = checked
        self._agreed(t_s, bool(checked.any()))
        self.counts.accepted += int(accepted.sum())
        self.counts.corrected += int(corrected.sum())
        self.counts.rejected += int((valid & ~accepted).sum())
        return PriorResult(corners, accepted | corrected, flag_bits(accepted), flag_bits(corrected), self._recovering)

    def step_in_image(self, t_s: float, detection: SnakeGateDetection, gate: Gate, camera: FisheyeCamera,
                      world_from_camera: np.ndarray, camera_ned_m: np.ndarray, crop: tuple[float, float, float]) -> PriorResult:
        """One frame of the pipeline in one native call: snake-gate's corners in mask pixels
        (to full-frame by crop = (x0, y0, scale), read in Rust from the detection) against the gate projected from the
        estimated camera pose; the same judgement as `step` (tests/test_corners.py checks)."""
        recovering = self._clock(t_s)
        corners, usable, acc, cor, val, agreed = judge_gate_in_image(
            detection, gate.near_corners_ned_m, world_from_camera, camera_ned_m,
            camera.lens, crop, self.tolerance, recovering, self.scale_tolerance)
        if agreed and not recovering and gate.index < self.position_check_gates:
            prior_px, front = project_gate(gate, camera, world_from_camera, camera_ned_m)
            if self._misplaced(corners, usable, prior_px, front, gate.index):
                usable, acc, cor, agreed = np.zeros(8, dtype=bool), 0, 0, 0
        self._agreed(t_s, agreed != 0)
        self.counts.accepted += acc.bit_count()
        self.counts.corrected += cor.bit_count()
        self.counts.rejected += (val & ~acc).bit_count()
        return PriorResult(corners, usable, acc, cor, self._recovering)

    def _misplaced(self, corners_px: np.ndarray, usable: np.ndarray, prior_px: np.ndarray, prior_in_front: np.ndarray, gate_index: int | None) -> bool:
        """The usable corners' centroid farther than position_tolerance gate sizes from the
        same corners' centroid in the projection (counted); False where the check is off."""
        if self.position_tolerance <= 0 or gate_index is None or gate_index >= self.position_check_gates or not usable.any():
            return False
        if not prior_in_front.all():
            return False  # the projection is cut by the camera plane: no size to measure by
        size_px = float(np.mean(np.linalg.norm(prior_px[:4] - np.roll(prior_px[:4], -1, axis=0), axis=1)))
        offset_px = float(np.linalg.norm(corners_px[usable].mean(axis=0) - prior_px[usable].mean(axis=0)))
        if offset_px > self.position_tolerance * size_px:
            self.counts.misplaced += 1
            return True
        return False


# ours: a map declared metres off (Track.gate_position_error_m) or turned (gate_yaw_error_deg)
# draws its prior from an estimate that is off by as much: a whole gate seen where the believed
# one is not fails the shape check (austin, gates 5 m off, g2: every corner of the true gate
# rejected for 0.6 s). Its detections are then taken after 0.1 s, the estimator bounding where
# they may put the drone (StateEstimator.on_gate_measurement).
UNCERTAIN_MAP_RECOVERY_S = 0.1


def prior_for_map(gate_position_error_m: float, gate_yaw_error_deg: float = 0.0) -> GatePrior:
    """The gate-prior for a map whose gates may be this far off (m) and turned (deg)."""
    return GatePrior(recovery_s=UNCERTAIN_MAP_RECOVERY_S) if map_declared_off(gate_position_error_m, gate_yaw_error_deg) else GatePrior()


def flag_bits(flags: np.ndarray) -> int:
    """Bit i set where flags[i] is (the 8 corners' flags as one int)."""
    return sum(1 << i for i, f in enumerate(flags) if f)


def flags_from_bits(bits: int) -> np.ndarray:
    """The 8 corners' flags (bools) from their bits (flag_bits undone)."""
    return np.array([(bits >> i) & 1 for i in range(8)], dtype=bool)
