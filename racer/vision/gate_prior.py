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

from racer.camera import FisheyeCamera
from racer.track import Gate

# The 8 labelled corners: outer TL, TR, BR, BL, inner TL, TR, BR, BL (Gate.corners_gate_m).
CONTOURS = (slice(0, 4), slice(4, 8))


def project_gate(gate: Gate, camera: FisheyeCamera, world_from_camera: np.ndarray, camera_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expected pixels (8, 2) of the gate's corners and whether each is in front."""
    pc = (gate.corners_ned_m() - camera_ned_m) @ world_from_camera
    uv, imaged = camera.project(pc)
    return uv, imaged & (pc[:, 2] > 0.05)


def _sides_and_angles(quad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per corner k: length of the side to the previous and to the next corner, and the angle."""
    prev = np.roll(quad, 1, axis=0) - quad
    nxt = np.roll(quad, -1, axis=0) - quad
    a, b = np.linalg.norm(prev, axis=1), np.linalg.norm(nxt, axis=1)
    cosang = np.einsum("ij,ij->i", prev, nxt) / np.maximum(a * b, 1e-9)
    return a, b, np.arccos(np.clip(cosang, -1.0, 1.0))


def similarity_fit(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """2x3 similarity (scale, rotation, translation) mapping src (N, 2) onto dst in least
    squares (Umeyama), N >= 2."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    s, d = src - ms, dst - md
    # complex-number form: d = z s with z = scale * e^(i angle)
    sc = s[:, 0] + 1j * s[:, 1]
    dc = d[:, 0] + 1j * d[:, 1]
    z = np.vdot(sc, dc) / max(np.vdot(sc, sc).real, 1e-12)
    m = np.array([[z.real, -z.imag], [z.imag, z.real]])
    return np.hstack([m, (md - m @ ms)[:, None]])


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

    def _check(self, det: np.ndarray, valid: np.ndarray, prior_px: np.ndarray, prior_in_front: np.ndarray) -> np.ndarray:
        """Corners whose sides and angle agree with the prior's within the tolerance; both
        contours at once, (2, 4) arrays, a few dozen microseconds."""
        q = np.where(np.isfinite(det), det, prior_px).reshape(2, 4, 2)  # unreadable corners are flagged anyway
        p = prior_px.reshape(2, 4, 2)
        v = valid.reshape(2, 4)
        usable = prior_in_front.reshape(2, 4).all(axis=1) & np.isfinite(p).all(axis=(1, 2))

        def geometry(quad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            prev = np.roll(quad, 1, axis=1) - quad
            nxt = np.roll(quad, -1, axis=1) - quad
            a = np.sqrt((prev * prev).sum(axis=2))
            b = np.sqrt((nxt * nxt).sum(axis=2))
            cosang = (prev * nxt).sum(axis=2) / np.maximum(a * b, 1e-9)
            return a, b, np.arccos(np.clip(cosang, -1.0, 1.0))

        a, b, ang = geometry(q)
        pa, pb, pang = geometry(p)
        tol = self.tolerance
        side_a = np.abs(a - pa) <= tol * pa
        side_b = np.abs(b - pb) <= tol * pb
        angle = np.abs(ang - pang) <= tol * pang
        prev_ok, next_ok = np.roll(v, 1, axis=1), np.roll(v, -1, axis=1)
        # Ours: a side to a corner snake-gate itself flagged (cut by the border, say) says
        # nothing about this corner, so it is not judged; nor is the angle then.
        ok = (side_a | ~prev_ok) & (side_b | ~next_ok) & (angle | ~(prev_ok & next_ok)) & (prev_ok | next_ok)
        return (ok & v & usable[:, None]).reshape(8)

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
        det = np.asarray(detected_px, dtype=float)
        valid = np.asarray(detected_valid, dtype=bool) & np.isfinite(det).all(axis=1)
        corrected = np.zeros(8, dtype=bool)
        out = det.copy()
        checked = self._check(det, valid, prior_px, prior_in_front)
        if self._recovering and checked.any():
            self._recovering = False  # the estimate agrees with what is seen again
        if self._recovering:
            accepted = valid.copy()
        else:
            accepted = checked
            for sl in CONTOURS:
                acc = accepted[sl]
                if acc.sum() >= 2 and (~acc).any() and prior_in_front[sl].all():
                    m = similarity_fit(prior_px[sl][acc], det[sl][acc])
                    fix = np.flatnonzero(~acc)
                    moved = prior_px[sl][fix] @ m[:, :2].T + m[:, 2]
                    idx = np.arange(8)[sl][fix]
                    out[idx] = moved
                    corrected[idx] = True
        if checked.any():
            self._last_accept_s = t_s
        self.counts.accepted += int(accepted.sum())
        self.counts.corrected += int(corrected.sum())
        self.counts.rejected += int((valid & ~accepted).sum())
        return PriorResult(out, accepted | corrected, accepted, corrected, self._recovering)
