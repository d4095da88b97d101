"""The referee: counts gates passed through the inner opening, in order and in the flight
direction, and ends the run on a collision, a missed gate, a timeout or leaving the hall.

It judges the ground-truth path sample by sample (200 Hz by default), treating the drone as
a sphere of `collision_radius_m` for collisions with gate frames, legs and the floor.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from racer._native import RefereeScreen
from racer.track import HALL_CEILING_M, Gate, Track


class RunEnd(str, enum.Enum):
    FINISHED = "finished"
    CRASHED_GATE = "crashed-gate"
    CRASHED_FLOOR = "crashed-floor"
    MISSED_GATE = "missed-gate"
    TIMEOUT = "timeout"
    OUT_OF_BOUNDS = "out-of-bounds"


@dataclass(frozen=True)
class GatePassage:
    gate_index: int
    gate_name: str
    t_s: float
    offset_gate_m: tuple[float, float]  # (y right, z down) of the crossing in the gate frame
    speed_mps: float

    def to_record(self) -> dict:
        return {"t_s": self.t_s, "gate_index": self.gate_index, "gate_name": self.gate_name, "offset_gate_m": list(self.offset_gate_m), "speed_mps": self.speed_mps}

    @classmethod
    def from_record(cls, r: dict) -> GatePassage:
        return cls(r["gate_index"], r["gate_name"], r["t_s"], tuple(r["offset_gate_m"]), r["speed_mps"])


@dataclass(frozen=True)
class RefereeParams:
    collision_radius_m: float = 0.35  # half the 0.7 m frame: the motor tips
    floor_clearance_m: float = 0.08  # body centre above the floor at touch-down
    airborne_height_m: float = 0.3  # above the podium before floor contact counts as a crash
    miss_window_m: float = 6.0  # a plane crossing this far from the centre is a miss, farther is not judged
    hall_margin_m: float = 20.0
    ceiling_m: float = HALL_CEILING_M


def _frame_boxes(gate: Gate) -> tuple[np.ndarray, np.ndarray]:
    """Centres and half extents (gate frame) of the four bars and two legs, (6, 3) each; a gate
    without room for legs gets empty far-away boxes in their place."""
    o, d, w = gate.outer_size_m, gate.depth_m, gate.leg_width_m
    bar_centres, bar_halves = gate.bars_gate_m()
    centres, halves = [tuple(c) for c in bar_centres], [tuple(h) for h in bar_halves]
    leg_len = -float(gate.center_ned_m[2]) - o / 2
    for y in (-(o / 2 - w / 2), o / 2 - w / 2):
        if leg_len > 0:
            centres.append((0, y, o / 2 + leg_len / 2))
            halves.append((d / 2, w / 2, leg_len / 2))
        else:
            centres.append((0, 0, 1e9))
            halves.append((0, 0, 0))
    return np.array(centres, dtype=float), np.array(halves, dtype=float)


class GateSet:
    """Every gate of a track stacked for vectorised tests."""

    def __init__(self, gates: tuple[Gate, ...]) -> None:
        self.centres = np.array([g.center_ned_m for g in gates])  # (G, 3)
        self.world_from_gate = np.array([g.world_from_gate for g in gates])  # (G, 3, 3)
        boxes = [_frame_boxes(g) for g in gates]
        self.box_centres = np.array([b[0] for b in boxes])  # (G, 6, 3)
        self.box_halves = np.array([b[1] for b in boxes])
        self.inner_half_m = np.array([g.inner_size_m / 2 for g in gates])
        # How far along its normal (gate-frame x) any part of a gate reaches: a point farther
        # than this plus a radius is at least the radius from the frame, with no box test.
        self.reach_x_m = (np.abs(self.box_centres[:, :, 0]) + self.box_halves[:, :, 0]).max(axis=1)  # (G,)

    def to_gates(self, points_ned_m: np.ndarray) -> np.ndarray:
        """(N, 3) NED points to (N, G, 3) in every gate frame."""
        rel = np.atleast_2d(points_ned_m)[:, None, :] - self.centres[None, :, :]
        return np.einsum("ngj,gji->ngi", rel, self.world_from_gate)

    def frame_distance(self, q_gates: np.ndarray) -> np.ndarray:
        """(G, 3) gate-frame points of one sample to (G,) distances to each gate's frame; or
        (N, G, 3) of N samples to (N, G)."""
        d = np.abs(q_gates[..., None, :] - self.box_centres) - self.box_halves
        return np.linalg.norm(np.maximum(d, 0.0), axis=-1).min(axis=-1)


def distance_to_gate_frame(gate: Gate, points_ned_m: np.ndarray) -> np.ndarray:
    """Distance (N,) from each point to the nearest solid part of one gate."""
    gs = GateSet((gate,))
    q = gs.to_gates(points_ned_m)
    return np.array([gs.frame_distance(row)[0] for row in q])


@dataclass
class Referee:
    track: Track
    params: RefereeParams = field(default_factory=RefereeParams)
    next_gate: int = 0
    passages: list[GatePassage] = field(default_factory=list)
    end: RunEnd | None = None
    end_t_s: float | None = None
    end_detail: str = ""
    airborne: bool = False

    def __post_init__(self) -> None:
        pts = np.array([self.track.podium_ned_m] + [g.center_ned_m for g in self.track.gates])
        self._lo = pts[:, :2].min(axis=0) - self.params.hall_margin_m
        self._hi = pts[:, :2].max(axis=0) + self.params.hall_margin_m
        self._podium_height_m = -float(self.track.podium_ned_m[2])
        self._gates = GateSet(self.track.gates)
        g, prm = self._gates, self.params
        self._screen = RefereeScreen(
            [(g.centres[i].tolist(), g.world_from_gate[i].tolist(), g.box_centres[i].tolist(), g.box_halves[i].tolist(), float(g.reach_x_m[i])) for i in range(len(g.centres))],
            (self._podium_height_m, prm.airborne_height_m, prm.floor_clearance_m, prm.ceiling_m, self._lo.tolist(), self._hi.tolist(), prm.collision_radius_m))
        self._last_q: np.ndarray | None = None  # (G, 3) of the previous sample
        self._last_t = 0.0

    @property
    def finished(self) -> bool:
        return self.end is RunEnd.FINISHED

    def _stop(self, reason: RunEnd, t_s: float, detail: str) -> None:
        self.end, self.end_t_s, self.end_detail = reason, t_s, detail

    def judge(self, t_s: np.ndarray, positions_ned_m: np.ndarray, velocities_ned_mps: np.ndarray) -> RunEnd | None:
        """Judges consecutive truth samples; returns the end of the run once there is one."""
        if len(t_s) == 0 or self.end is not None:
            return self.end
        # Screened natively over the batch (rust/referee): only the samples where something may
        # happen (a bound, a floor, a frame or a gate plane crossed) go through the
        # sample-by-sample rules.
        p = np.ascontiguousarray(positions_ned_m, dtype=float)
        last_x = None if self._last_q is None else np.ascontiguousarray(self._last_q[:, 0])
        q_all, air, odd = self._screen.screen(p, self.airborne, last_x)
        for k in np.flatnonzero(odd):
            if k > 0:
                self.airborne = bool(air[k - 1])
                self._last_q, self._last_t = q_all[k - 1], float(t_s[k - 1])
            self._judge_sample(float(t_s[k]), p[k], velocities_ned_mps[k], q_all[k])
            if self.end is not None:
                return self.end
        self.airborne = bool(air[-1])
        self._last_q, self._last_t = q_all[-1], float(t_s[-1])
        return self.end

    def _judge_sample(self, t: float, p: np.ndarray, v: np.ndarray, q: np.ndarray) -> None:
        prm = self.params
        if not np.all(np.isfinite(p)):
            self._stop(RunEnd.OUT_OF_BOUNDS, t, "state is not finite")
            return
        height = -float(p[2])
        if not self.airborne and height > self._podium_height_m + prm.airborne_height_m:
            self.airborne = True
        below_podium = height < self._podium_height_m - 0.05  # sinking from the podium into the floor
        if (self.airborne and height < prm.floor_clearance_m) or below_podium:
            self._stop(RunEnd.CRASHED_FLOOR, t, f"touched the floor at {p[0]:.1f}, {p[1]:.1f} m")
            return
        if height > prm.ceiling_m or np.any(p[:2] < self._lo) or np.any(p[:2] > self._hi):
            self._stop(RunEnd.OUT_OF_BOUNDS, t, f"left the hall at {p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f} m")
            return
        dist = self._gates.frame_distance(q)
        hit = int(np.argmin(dist))
        if dist[hit] < prm.collision_radius_m:
            self._stop(RunEnd.CRASHED_GATE, t, f"hit gate {self.track.gates[hit].name}")
            return
        if self._last_q is not None:
            self._judge_crossings(self._last_t, self._last_q, t, q, v)
        self._last_q, self._last_t = q, t

    def _judge_crossings(self, t0: float, q0_all: np.ndarray, t1: float, q1_all: np.ndarray, v: np.ndarray) -> None:
        prm = self.params
        crossed = np.nonzero((q0_all[:, 0] < 0.0) & (q1_all[:, 0] >= 0.0))[0]
        for g in crossed:
            if g < self.next_gate:
                continue
            gate = self.track.gates[g]
            q0, q1 = q0_all[g], q1_all[g]
            f = -q0[0] / (q1[0] - q0[0])
            q = q0 + f * (q1 - q0)
            half = self._gates.inner_half_m[g]
            inside = abs(q[1]) < half and abs(q[2]) < half
            near = abs(q[1]) < prm.miss_window_m and abs(q[2]) < prm.miss_window_m
            if g == self.next_gate:
                if inside:
                    t_cross = t0 + f * (t1 - t0)
                    self.passages.append(GatePassage(int(g), gate.name, t_cross, (float(q[1]), float(q[2])), float(np.linalg.norm(v))))
                    self.next_gate += 1
                    if self.next_gate == len(self.track.gates):
                        self._stop(RunEnd.FINISHED, t_cross, "passed every gate")
                    return
                if near:
                    self._stop(RunEnd.MISSED_GATE, t1, f"passed beside gate {gate.name} ({q[1]:+.2f}, {q[2]:+.2f} m)")
                    return
            elif inside:
                self._stop(RunEnd.MISSED_GATE, t1, f"flew through gate {gate.name} before gate {self.track.gates[self.next_gate].name}")
                return

    def timeout(self, t_s: float) -> RunEnd | None:
        if self.end is None and t_s >= self.track.time_limit_s:
            self._stop(RunEnd.TIMEOUT, t_s, f"time limit {self.track.time_limit_s:.0f} s")
        return self.end
