"""Path planning (paper: "Path planning") and the gate bookkeeping it needs.

The target is placed `centerline_offset_m` before the next gate on its centre-line; once the
drone is within `carrot_distance_m` of it, the target stays that far ahead of the drone and
slides along the centre-line to the gate centre. Without the S.4 centre-line the target is the
gate centre itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from racer.control.tuning import Planner
from racer.track import Gate, Track


@dataclass(frozen=True)
class PlanTarget:
    target_ned_m: np.ndarray  # horizontal target, z is the altitude target
    gate_index: int
    centerline_offset_ned_m: np.ndarray  # from the drone to its foot on the centre-line (horizontal)
    along_gate_m: float  # drone's position along the gate normal (negative before the gate)


class GateSequence:
    """Which gate is next, advanced when the drone's state crosses the gate plane near it.

    Flight code must count passages itself; it never asks the simulator's referee.
    """

    def __init__(self, track: Track, window_m: float) -> None:
        self.track = track
        self.window_m = window_m
        self.index = 0
        self._last_along: float | None = None

    @property
    def done(self) -> bool:
        return self.index >= len(self.track.gates)

    @property
    def gate(self) -> Gate:
        return self.track.gates[min(self.index, len(self.track.gates) - 1)]

    @property
    def is_last(self) -> bool:
        return self.index == len(self.track.gates) - 1

    def update(self, position_ned_m: np.ndarray) -> bool:
        """True when this position completed a passage of the current gate."""
        if self.done:
            return False
        q = self.gate.to_gate(position_ned_m[None, :])[0]
        passed = (
            self._last_along is not None
            and self._last_along < 0.0 <= q[0]
            and abs(q[1]) < self.window_m
            and abs(q[2]) < self.window_m
        )
        self._last_along = float(q[0])
        if passed:
            self.index += 1
            self._last_along = None
            if not self.done:
                self._last_along = float(self.gate.to_gate(position_ned_m[None, :])[0][0])
        return passed


def plan(gate: Gate, position_ned_m: np.ndarray, altitude_m: float, params: Planner, centerline: bool) -> PlanTarget:
    c = gate.center_ned_m
    n = np.array([gate.normal_ned[0], gate.normal_ned[1], 0.0])
    n /= max(float(np.linalg.norm(n)), 1e-9)
    p = np.array([position_ned_m[0], position_ned_m[1], 0.0])
    rel = p - np.array([c[0], c[1], 0.0])
    along = float(rel @ n)
    foot = np.array([c[0], c[1], 0.0]) + along * n
    to_centerline = foot - p
    if centerline:
        start = np.array([c[0], c[1], 0.0]) - params.centerline_offset_m * n
        r = params.carrot_distance_m
        if np.linalg.norm(start - p) > r:
            target = start
        else:
            # Farthest point of the segment start → centre within r of the drone.
            lateral = float(np.linalg.norm(to_centerline))
            reach = math.sqrt(max(r * r - lateral * lateral, 0.0))
            s = min(along + reach, 0.0)
            s = max(s, -params.centerline_offset_m)
            target = np.array([c[0], c[1], 0.0]) + s * n
    else:
        target = np.array([c[0], c[1], 0.0])
    target[2] = -altitude_m
    return PlanTarget(target, gate.index, to_centerline, along)


def choose_camera_sign(track: Track, camera: str) -> float:
    """+1 for the right-centre camera, -1 for the left (paper: right for tracks with right
    turns, left for tracks with only left turns)."""
    if camera == "right":
        return 1.0
    if camera == "left":
        return -1.0
    turns = track.turn_angles_rad()
    return 1.0 if any(t > math.radians(5) for t in turns) or not turns else -1.0
