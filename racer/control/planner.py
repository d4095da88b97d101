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
        q = self.gate.point_to_gate(position_ned_m)
        passed = (
            self._last_along is not None
            and self._last_along < 0.0 <= q[0]
            and abs(q[1]) < self.window_m
            and abs(q[2]) < self.window_m
        )
        self._last_along = q[0]
        if passed:
            self.index += 1
            self._last_along = None
            if not self.done:
                self._last_along = self.gate.point_to_gate(position_ned_m)[0]
        return passed


def plan(gate: Gate, position_ned_m: np.ndarray, altitude_m: float, params: Planner, centerline: bool) -> PlanTarget:
    # plain floats: this runs every control step, where numpy on 3-vectors costs ten times more
    cx, cy = float(gate.center_ned_m[0]), float(gate.center_ned_m[1])
    nx, ny = float(gate.normal_ned[0]), float(gate.normal_ned[1])
    norm = max(math.sqrt(nx * nx + ny * ny), 1e-9)
    nx, ny = nx / norm, ny / norm
    px, py = float(position_ned_m[0]), float(position_ned_m[1])
    along = (px - cx) * nx + (py - cy) * ny
    to_cl_x, to_cl_y = cx + along * nx - px, cy + along * ny - py
    tx, ty = cx, cy
    if centerline:
        sx, sy = cx - params.centerline_offset_m * nx, cy - params.centerline_offset_m * ny
        r = params.carrot_distance_m
        if math.sqrt((sx - px) ** 2 + (sy - py) ** 2) > r:
            tx, ty = sx, sy
        else:
            # Farthest point of the segment start → centre within r of the drone.
            lateral_sq = to_cl_x * to_cl_x + to_cl_y * to_cl_y
            reach = math.sqrt(max(r * r - lateral_sq, 0.0))
            s = max(min(along + reach, 0.0), -params.centerline_offset_m)
            tx, ty = cx + s * nx, cy + s * ny
    return PlanTarget(np.array([tx, ty, -altitude_m]), gate.index, np.array([to_cl_x, to_cl_y, 0.0]), along)


def choose_camera_sign(track: Track, camera: str) -> float:
    """+1 for the right-centre camera, -1 for the left (paper: right for tracks with right
    turns, left for tracks with only left turns)."""
    if camera == "right":
        return 1.0
    if camera == "left":
        return -1.0
    turns = track.turn_angles_rad()
    return 1.0 if any(t > math.radians(5) for t in turns) or not turns else -1.0
