"""Race tracks: the approximate map the organisers hand out (paper: "Path planning").

A track file is YAML; see racer/data/tracks/demo.yaml for a commented example. Positions are
NED metres (z negative up), yaw is the direction of flight through the gate, clockwise from
north in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field, field_validator, model_validator

from racer.config import SafeName, StrictModel, load_model, parse_yaml, resolve, shipped_names, validate
from racer.geometry import matrix_from_euler

PositiveM = Annotated[float, Field(gt=0, le=20)]  # ours: an AIRR gate is 2.4 m inside, 3.3 m outside; 20 m is no gate a drone races
CoordM = Annotated[float, Field(ge=-1000, le=1000)]  # ours: a hall, not a country
Vec3 = tuple[CoordM, CoordM, CoordM]
AngleDeg = Annotated[float, Field(ge=-720, le=720)]
MIN_GATE_SPACING_FACTOR = 1.0  # ours: gate centres at least one outer size apart (frames would overlap)
PODIUM_CLEARANCE_M = 0.5  # ours: from the podium to any gate's frame, horizontally
HALL_CEILING_M = 15.0  # ours: the simulated hall's height (the referee ends a run above it); every gate and the podium below


class GateGeometry(StrictModel):
    inner_size_m: PositiveM
    outer_size_m: PositiveM
    depth_m: PositiveM
    leg_width_m: PositiveM = 0.15

    @model_validator(mode="after")
    def _outer_larger(self) -> GateGeometry:
        if self.outer_size_m <= self.inner_size_m:
            raise ValueError("outer_size_m must be larger than inner_size_m")
        return self


class GateSpec(StrictModel):
    name: SafeName
    position_ned_m: Vec3
    yaw_deg: AngleDeg
    pitch_deg: Annotated[float, Field(ge=-90, le=90)] = 0.0
    roll_deg: Annotated[float, Field(ge=-180, le=180)] = 0.0


class PodiumSpec(StrictModel):
    position_ned_m: Vec3
    yaw_deg: AngleDeg


class TrackSpec(StrictModel):
    name: SafeName
    description: Annotated[str, Field(max_length=2000)] = ""
    gate: GateGeometry
    gates: Annotated[list[GateSpec], Field(min_length=1, max_length=200)]
    order: list[str] | None = None
    podium: PodiumSpec
    altitude_m: Annotated[float, Field(gt=0, le=12)]  # the failsafe lands a drone above 12 m
    density_altitude_m: Annotated[float, Field(ge=-500, le=5000)] = 0.0
    time_limit_s: Annotated[float, Field(gt=0, le=3600)] = 60.0  # every run ends: an hour at most
    # ours: how far (m, in x and in y) a real gate may stand from where this map lists it; 0:
    # the map is exact. The estimator then splits each gate's correction between the
    # odometry's drift and the map's error and bounds its fixes (StateEstimator), the
    # gate-prior recovers sooner (prior_for_map), the speed is capped (uncertain_map_speed_mps)
    gate_position_error_m: Annotated[float, Field(ge=0, le=20)] = 0.0
    # ours: how far (deg, either way) a real gate may be turned about its vertical axis from
    # this map's; 0: exact. Its fixes are then bounded by the turn (StateEstimator), PnP does
    # not hold the yaw (PerceptionPipeline.hold_yaw_without_corrected), the gate-prior and the
    # speed as for the position error
    gate_yaw_error_deg: Annotated[float, Field(ge=0, le=90)] = 0.0

    @field_validator("gates")
    @classmethod
    def _unique_names(cls, gates: list[GateSpec]) -> list[GateSpec]:
        seen: set[str] = set()
        for g in gates:
            if g.name in seen:
                raise ValueError(f"duplicate gate name {g.name!r}")
            seen.add(g.name)
        return gates

    @model_validator(mode="after")
    def _gates_fit_the_hall(self) -> TrackSpec:
        """Where the gates stand: above the floor (NED z up is negative), apart from each other
        and from the podium, which stands on or above the floor."""
        half = self.gate.outer_size_m / 2
        if self.podium.position_ned_m[2] > 0:
            raise ValueError(f"podium.position_ned_m: z {self.podium.position_ned_m[2]} m is under the floor (NED: z is 0 on the floor, negative above)")
        if -self.podium.position_ned_m[2] > HALL_CEILING_M - 3.0:
            raise ValueError(f"podium.position_ned_m: {-self.podium.position_ned_m[2]} m up leaves no room under the hall's {HALL_CEILING_M:.0f} m ceiling")
        px, py, _ = self.podium.position_ned_m
        for g in self.gates:
            x, y, z = g.position_ned_m
            rot = matrix_from_euler(math.radians(g.roll_deg), math.radians(g.pitch_deg), math.radians(g.yaw_deg))
            drop = half * (abs(rot[2, 1]) + abs(rot[2, 2]))  # how far the turned frame reaches down from its centre
            if -z < drop - 1e-9:
                raise ValueError(f"gate {g.name}: its centre {-z:.2f} m up puts the frame's bottom under the floor (needs at least {drop:.2f} m)")
            if -z + drop > HALL_CEILING_M - 1.0:
                raise ValueError(f"gate {g.name}: its top {-z + drop:.2f} m up is within 1 m of the hall's {HALL_CEILING_M:.0f} m ceiling")
            if math.hypot(x - px, y - py) < half + PODIUM_CLEARANCE_M:
                raise ValueError(f"gate {g.name}: {math.hypot(x - px, y - py):.2f} m from the podium; expected at least {half + PODIUM_CLEARANCE_M:.2f} m")
        for i, a in enumerate(self.gates):
            for b in self.gates[i + 1:]:
                d = math.dist(a.position_ned_m, b.position_ned_m)
                same = d < 1e-6 and (a.yaw_deg - b.yaw_deg) % 180 == 0 and a.pitch_deg == b.pitch_deg and a.roll_deg == b.roll_deg
                if d < MIN_GATE_SPACING_FACTOR * self.gate.outer_size_m and not same:  # one gate listed twice (a figure eight) is fine
                    raise ValueError(f"gates {a.name} and {b.name}: centres {d:.2f} m apart; expected at least the outer size {self.gate.outer_size_m} m (or the same place and plane: one gate flown twice)")
        return self

    @model_validator(mode="after")
    def _order_names_gates(self) -> TrackSpec:
        if self.order is None:
            return self
        names = {g.name for g in self.gates}
        if not self.order:
            raise ValueError("order: must list at least one gate")
        for n in self.order:
            if n not in names:
                raise ValueError(f"order: unknown gate {n!r}")
        if len(set(self.order)) != len(self.order):
            raise ValueError("order: a gate is listed twice")
        return self


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Gate:
    """One gate in race order. The gate frame: x through the opening in the flight direction,
    y to the right, z down; its origin is the centre of the opening."""

    index: int
    name: str
    center_ned_m: np.ndarray
    world_from_gate: np.ndarray
    inner_size_m: float
    outer_size_m: float
    depth_m: float
    leg_width_m: float

    @property
    def normal_ned(self) -> np.ndarray:
        return self.world_from_gate[:, 0]

    @property
    def yaw_rad(self) -> float:
        n = self.normal_ned
        return math.atan2(float(n[1]), float(n[0]))

    def corners_gate_m(self, face: int = -1) -> np.ndarray:
        """The 8 labelled corners (8, 3) in the gate frame, on the approach face (x = -depth/2,
        face -1; the far face is +1): outer TL, TR, BR, BL, then inner TL, TR, BR, BL, as seen
        when flying through."""
        x = face * self.depth_m / 2
        pts = []
        for s in (self.outer_size_m / 2, self.inner_size_m / 2):
            pts += [(x, -s, -s), (x, s, -s), (x, s, s), (x, -s, s)]
        return np.array(pts)

    def bars_gate_m(self) -> tuple[np.ndarray, np.ndarray]:
        """The frame's four bars (top, bottom, left, right) as boxes in the gate frame:
        centres (4, 3) and half extents (4, 3). The referee's collisions and the log's scene
        both draw on these."""
        i, o, d = self.inner_size_m, self.outer_size_m, self.depth_m
        mid, band = (i + o) / 4, (o - i) / 4
        centres = [(0, 0, -mid), (0, 0, mid), (0, -mid, 0), (0, mid, 0)]
        halves = [(d / 2, o / 2, band), (d / 2, o / 2, band), (d / 2, band, o / 2), (d / 2, band, o / 2)]
        return np.array(centres, dtype=float), np.array(halves, dtype=float)

    def corners_ned_m(self, face: int = -1) -> np.ndarray:
        """The same 8 corners in world NED (8, 3)."""
        return self.corners_gate_m(face) @ self.world_from_gate.T + self.center_ned_m

    # Computed once and read-only: the perception pipeline's per-frame path reads these.
    @cached_property
    def near_corners_gate_m(self) -> np.ndarray:
        return _read_only(self.corners_gate_m(-1))

    @cached_property
    def near_corners_ned_m(self) -> np.ndarray:
        return _read_only(self.corners_ned_m(-1))

    @cached_property
    def far_corners_ned_m(self) -> np.ndarray:
        return _read_only(self.corners_ned_m(+1))

    def to_gate(self, points_ned_m: np.ndarray) -> np.ndarray:
        """Points (N, 3) in NED to the gate frame."""
        return (np.asarray(points_ned_m) - self.center_ned_m) @ self.world_from_gate

    @cached_property
    def _frame_floats(self) -> tuple[tuple[float, float, float], tuple[tuple[float, ...], ...]]:
        return tuple(self.center_ned_m.tolist()), tuple(tuple(col) for col in self.world_from_gate.T.tolist())

    def point_to_gate(self, p_ned_m) -> tuple[float, float, float]:  # noqa: ANN001 - 3 numbers
        """One NED point in the gate frame, in plain floats (the controller's per-step path)."""
        (cx, cy, cz), cols = self._frame_floats
        dx, dy, dz = float(p_ned_m[0]) - cx, float(p_ned_m[1]) - cy, float(p_ned_m[2]) - cz
        return tuple(dx * a + dy * b + dz * c for a, b, c in cols)  # type: ignore[return-value]

    def vector_to_gate(self, v_ned) -> tuple[float, float, float]:  # noqa: ANN001 - 3 numbers
        """A direction (velocity) in the gate frame, in plain floats."""
        vx, vy, vz = float(v_ned[0]), float(v_ned[1]), float(v_ned[2])
        return tuple(vx * a + vy * b + vz * c for a, b, c in self._frame_floats[1])  # type: ignore[return-value]


@dataclass(frozen=True)
class Track:
    name: str
    description: str
    gates: tuple[Gate, ...]
    podium_ned_m: np.ndarray
    podium_yaw_rad: float
    altitude_m: float
    density_altitude_m: float
    time_limit_s: float
    source: str
    gate_position_error_m: float = 0.0  # TrackSpec's: a real gate may be this far off in x and in y
    gate_yaw_error_deg: float = 0.0  # TrackSpec's: a real gate may be turned this far either way

    @cached_property
    def length_m(self) -> float:
        """Straight-line length from the podium through every gate centre."""
        pts = [self.podium_ned_m] + [g.center_ned_m for g in self.gates]
        return float(sum(np.linalg.norm(b[:2] - a[:2]) for a, b in zip(pts, pts[1:])))

    def turn_angles_rad(self) -> list[float]:
        """Signed heading change at each gate along podium → gates (positive: right turn)."""
        pts = [self.podium_ned_m] + [g.center_ned_m for g in self.gates]
        headings = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(pts, pts[1:])]
        turns = []
        for h0, h1 in zip(headings, headings[1:]):
            turns.append((h1 - h0 + math.pi) % (2 * math.pi) - math.pi)
        return turns


def map_declared_off(gate_position_error_m: float, gate_yaw_error_deg: float) -> bool:
    """A map whose gates may stand metres off or turned from their listed place: the gate-prior
    gives way sooner, and the estimator bounds its fixes and jumps sooner after a passage."""
    return gate_position_error_m > 0 or gate_yaw_error_deg > 0


def build_track(spec: TrackSpec, source: str) -> Track:
    by_name = {g.name: g for g in spec.gates}
    names = spec.order if spec.order is not None else [g.name for g in spec.gates]
    gates = []
    for i, n in enumerate(names):
        g = by_name[n]
        rot = matrix_from_euler(math.radians(g.roll_deg), math.radians(g.pitch_deg), math.radians(g.yaw_deg))
        gates.append(
            Gate(
                index=i,
                name=g.name,
                center_ned_m=np.array(g.position_ned_m, dtype=float),
                world_from_gate=rot,
                inner_size_m=spec.gate.inner_size_m,
                outer_size_m=spec.gate.outer_size_m,
                depth_m=spec.gate.depth_m,
                leg_width_m=spec.gate.leg_width_m,
            )
        )
    return Track(
        name=spec.name,
        description=spec.description,
        gates=tuple(gates),
        podium_ned_m=np.array(spec.podium.position_ned_m, dtype=float),
        podium_yaw_rad=math.radians(spec.podium.yaw_deg),
        altitude_m=spec.altitude_m,
        density_altitude_m=spec.density_altitude_m,
        time_limit_s=spec.time_limit_s,
        source=source,
        gate_position_error_m=spec.gate_position_error_m,
        gate_yaw_error_deg=spec.gate_yaw_error_deg,
    )


def load_track(name_or_path: str | Path) -> Track:
    """A shipped track name ('austin') or a path; raises ConfigError on a bad file."""
    path = resolve(str(name_or_path), "tracks")
    return build_track(load_model(path, TrackSpec), str(path))


def track_from_text(text: str, source: str) -> Track:
    """A track from YAML text (a log's attached track.yaml), checked as a file is."""
    return build_track(validate(parse_yaml(text, source), TrackSpec, source), source)


def same_gates(a: Track, b: Track, tol_m: float = 0.01) -> bool:
    """The same gates in the same order and places."""
    return len(a.gates) == len(b.gates) and all(np.allclose(x.center_ned_m, y.center_ned_m, atol=tol_m) for x, y in zip(a.gates, b.gates))


def shipped_tracks() -> list[str]:
    return shipped_names("tracks")
