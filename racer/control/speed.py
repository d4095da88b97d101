"""Risk-aware forward speed (paper: "Control", S.5).

Far from the gate: fast. Near it: slow to the alignment speed until the drone is predicted to
pass within `aligned_within_m` of the centre, then full speed. When the gate is out of sight
(too close, or out of the camera's view), keep at least the gate-crossing speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from racer.control.tuning import Speed
from racer.track import Gate


@dataclass(frozen=True)
class SpeedDecision:
    speed_mps: float
    mode: str  # far | align | aligned | blind | cruise
    predicted_offset_m: float  # predicted distance from the centre at the crossing (inf if not approaching)


def predicted_pass_offset_m(gate: Gate, position_ned_m: np.ndarray, velocity_ned_mps: np.ndarray) -> float:
    """Distance from the gate centre where the current velocity line crosses the gate plane."""
    q = gate.point_to_gate(position_ned_m)
    v = gate.vector_to_gate(velocity_ned_mps)
    if q[0] >= 0.0 or v[0] <= 0.5:
        return float("inf")
    t = -q[0] / v[0]
    y, z = q[1] + v[1] * t, q[2] + v[2] * t
    return float(max(abs(y), abs(z)))


class SpeedPolicy:
    """The risk-aware decision of this module, with one bit of memory: once aligned, the drone stays at full speed
    until the predicted miss grows past `aligned_release_factor` times the threshold (ours; a
    bare threshold switches between 5.5 and full speed at the control rate)."""

    def __init__(self, params: Speed) -> None:
        self.params = params
        self.aligned = False
        self._gate_distance_m = float("inf")

    def step(self, risk_aware: bool, distance_m: float, predicted_offset_m: float, in_sight: bool, speed_mps: float) -> SpeedDecision:
        p = self.params
        if distance_m > self._gate_distance_m + 3.0:
            self.aligned = False  # a new gate
        self._gate_distance_m = distance_m
        if not risk_aware:
            return SpeedDecision(p.cruise_mps, "cruise", predicted_offset_m)
        if not in_sight:
            return SpeedDecision(max(speed_mps, p.gate_crossing_mps), "blind", predicted_offset_m)
        limit = p.aligned_within_m * (p.aligned_release_factor if self.aligned else 1.0)
        self.aligned = predicted_offset_m < limit
        if self.aligned:
            return SpeedDecision(p.full_mps, "aligned", predicted_offset_m)
        if distance_m > p.far_distance_m:
            return SpeedDecision(p.far_mps, "far", predicted_offset_m)
        return SpeedDecision(p.align_mps, "align", predicted_offset_m)
