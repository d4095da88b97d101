"""A reference lap time for the vehicle's physical limits: `racer bound`.

Two figures, both for a point mass with the motors' full thrust (at the track's air density)
in any direction and only the least aerodynamic drag the airframe has (body drag of its
smallest area, in still air; no rotor drag), starting at rest:
- `lap_s`, the bound `lap_over_bound` divides by: the fastest lap found for the point mass along
  smooth paths (racer/control/reference.py: Hermite segments, each gate crossed anywhere its
  centre may pass with the frame's arms clear, in a direction up to 60 deg off the gate's
  normal in yaw and 30 deg in pitch), the speed along each path the exact fastest under the
  thrust limit, so that turning is charged; the path is found by a coordinate search, a local
  optimum;
- `floor_s`, below it by construction: the shortest polyline from anywhere the drone may stand
  on the podium (the simulator places it up to PODIUM_JITTER_M off in x and y) through every
  opening, turning at no cost, only the speed limited along each leg by |a u - g| <= T_max / m.
Neither is a proof that no flight is faster: the search may miss the global optimum, the
simulator's gusts (0.3 m/s) can lower the drag a little, and a real path could dive to gain
speed. Against racer's laps both are far below (austin: 5.8 s and 4.6 s against 10-11 s; tested
below S.5's laps there), and both are exact for a point mass on a straight line (tested).
A lap's ratio to `lap_s`, `lap_over_bound`, says how much of a lap is left to planning and control.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from racer.atmosphere import isa_air_density_kgpm3
from racer.control import reference
from racer.control.reference import PointMass, Reference, build_reference
from racer.errors import ConfigError
from racer.sim.vehicle import Vehicle
from racer.track import Track

STEP_M = 0.02  # the speed profile's integration step
PODIUM_JITTER_M = 0.3  # racer.sim.drone's start placement, up to this off the podium in x and y
SEARCH_ROUNDS = 4  # step halvings of the coordinate search (austin: 5.83 s after 3, 5.76 after 4, 5.76 after 5)
SEARCH_DS_M = 0.2  # the search's sample step (the lap it finds moves by a few ms at the final 0.05 m)
MAX_OBLIQUE_RAD = math.radians(60.0)
MAX_CLIMB_RAD = math.radians(30.0)


@dataclass(frozen=True)
class LapBound:
    lap_s: float  # the point mass along the fastest smooth path found, turning charged
    path_m: float  # that path's length to the last gate
    top_speed_mps: float
    crossings_ned_m: np.ndarray  # (G, 3): where that path crosses each gate
    floor_s: float  # the shortest polyline, turning free
    floor_path_m: float
    accel_horizontal_mps2: float  # the most the thrust gives in level flight

    def to_dict(self) -> dict:
        return {"lap_s": self.lap_s, "path_m": self.path_m, "top_speed_mps": self.top_speed_mps,
                "crossings_ned_m": self.crossings_ned_m.round(3).tolist(), "floor_s": self.floor_s,
                "floor_path_m": self.floor_path_m, "accel_horizontal_mps2": self.accel_horizontal_mps2}


def shortest_path(track: Track, iterations: int = 600) -> np.ndarray:
    """(G + 1, 3): the start (on the podium, within its jitter square) and the points where
    the shortest path from there through the openings in order crosses each gate's plane
    (inside its inner square)."""
    podium = np.asarray(track.podium_ned_m, dtype=float)
    start_xy = np.zeros(2)  # the start's offset from the podium, within the jitter square
    centres = np.array([g.center_ned_m for g in track.gates], dtype=float)
    axes = np.array([g.world_from_gate[:, 1:3] for g in track.gates])  # (G, 3, 2): the opening's y and z axes
    half = np.array([g.inner_size_m / 2 for g in track.gates])
    uv = np.zeros((len(centres), 2))
    step = 0.5
    for _ in range(iterations):
        pts = centres + np.einsum("gij,gj->gi", axes, uv)
        start = podium + np.array([start_xy[0], start_xy[1], 0.0])
        prev = np.vstack([start, pts[:-1]])
        d_in = pts - prev
        unit_in = d_in / np.maximum(np.linalg.norm(d_in, axis=1, keepdims=True), 1e-9)
        grad = unit_in.copy()
        grad[:-1] -= unit_in[1:]
        g_uv = np.einsum("gij,gi->gj", axes, grad)
        uv = np.clip(uv - step * g_uv, -half[:, None], half[:, None])
        start_xy = np.clip(start_xy + step * unit_in[0, :2], -PODIUM_JITTER_M, PODIUM_JITTER_M)
        step *= 0.995
    start = podium + np.array([start_xy[0], start_xy[1], 0.0])
    return np.vstack([start, centres + np.einsum("gij,gj->gi", axes, uv)])


def _floor(track: Track, t_over_m: float, g: float, k: float) -> tuple[float, float]:
    """(lap, path length) of the shortest polyline at each leg's most acceleration, turning free."""
    pts = shortest_path(track)
    t, v, length = 0.0, 0.0, 0.0
    for p0, p1 in zip(pts[:-1], pts[1:]):
        seg = p1 - p0
        n = float(np.linalg.norm(seg))
        if n < 1e-9:
            continue
        down = float(seg[2] / n) * g  # u . g with g along NED +z
        acc = down + math.sqrt(down * down - g * g + t_over_m * t_over_m)  # the most |a u - g| <= T/m allows along u
        steps = max(1, int(math.ceil(n / STEP_M)))
        ds = n / steps
        for _ in range(steps):
            # v^2 grows by 2 (a - k v^2) ds; the time of the step at its mean speed (exact as ds -> 0)
            v2 = max(v * v + 2 * (acc - k * v * v) * ds, 0.0)
            v_next = math.sqrt(v2)
            t += 2 * ds / max(v + v_next, 1e-9)
            v = v_next
        length += n
    return t, length


def lap_bound(track: Track, vehicle: Vehicle, drag: bool = True, search_rounds: int = SEARCH_ROUNDS) -> LapBound:
    """Both figures of the module for `track` and `vehicle`; `drag` False drops the drag."""
    a = vehicle.values["airframe"]
    g = float(vehicle.values["environment"]["gravity_mps2"])  # type: ignore[arg-type]
    rho = isa_air_density_kgpm3(track.density_altitude_m)
    m = vehicle.mass_kg
    t_over_m = 4 * float(a["max_thrust_per_motor_n"]) * rho / float(a["reference_air_density_kgpm3"]) / m  # type: ignore[arg-type]
    if t_over_m <= g:
        raise ConfigError(track.source, "density_altitude_m", f"{track.density_altitude_m:g} m leaves {vehicle.name} a thrust-to-weight of "
                          f"{t_over_m / g:.2f}: it cannot lift off, so there is no lap to bound")
    k = 0.5 * rho * min(a["body_drag_area_m2"]) / m if drag else 0.0  # type: ignore[type-var]  # quadratic drag per unit mass, 1/m
    floor_s, floor_m = _floor(track, t_over_m, g, k)
    pm = PointMass(t_over_m, 0.0, k, max_speed_mps=200.0, gravity_mps2=g)
    clear_m = float(vehicle.values["airframe"]["arm_length_m"])  # type: ignore[arg-type]  # the arms' reach from the centre
    ref = _search(track, pm, clear_m, search_rounds)
    last = ref.index(ref.gate_s_m[-1])
    crossings = np.array([ref.p_ned_m[ref.index(s)] for s in ref.gate_s_m])  # the nearest samples, within 0.025 m
    return LapBound(ref.lap_s, ref.length_m, float(ref.speed_mps[: last + 1].max()), crossings, floor_s, floor_m,
                    math.sqrt(t_over_m * t_over_m - g * g))


def _reference(track: Track, pm: PointMass, x: np.ndarray, ds_m: float) -> Reference:
    """The path of parameters x: the start's (dx, dy) on the podium, then per gate its crossing
    (y, z) in the opening and its direction (yaw, pitch) off the normal, then per leg the
    tangent scale."""
    n = len(track.gates)
    start = np.asarray(track.podium_ned_m, dtype=float) + np.array([x[0], x[1], 0.0])
    per = x[2:2 + 4 * n].reshape(n, 4)
    scales = x[2 + 4 * n:]
    crossings, dirs = [], []
    for gate, (y, z, yaw, pitch) in zip(track.gates, per):
        r = gate.world_from_gate
        crossings.append(gate.center_ned_m + r @ np.array([0.0, y, z]))
        dirs.append(r @ np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), -math.sin(pitch)]))
    return build_reference(start, np.array(crossings), np.array(dirs), pm, scales, ds_m)


def _search(track: Track, pm: PointMass, clear_m: float, rounds: int) -> Reference:
    """A coordinate search over the path's parameters (see _reference) from the gates' centres
    along their normals: each parameter tried a step either way, the steps halved when no
    trial gains. Bounds: the podium's jitter square, the opening less the arms, the angles."""
    n = len(track.gates)
    half = np.array([max(g.inner_size_m / 2 - clear_m, 0.0) for g in track.gates])
    lo = np.concatenate([[-PODIUM_JITTER_M] * 2, np.column_stack([-half, -half, [-MAX_OBLIQUE_RAD] * n, [-MAX_CLIMB_RAD] * n]).ravel(), [0.3] * n])
    hi = np.concatenate([[PODIUM_JITTER_M] * 2, np.column_stack([half, half, [MAX_OBLIQUE_RAD] * n, [MAX_CLIMB_RAD] * n]).ravel(), [2.0] * n])
    step0 = np.concatenate([[0.15] * 2, np.tile([0.4, 0.4, 0.25, 0.15], n), [0.3] * n])
    x = np.concatenate([[0.0, 0.0], np.zeros(4 * n), np.ones(n)])
    best = _reference(track, pm, x, SEARCH_DS_M).lap_s
    step = step0.copy()
    for _ in range(rounds):
        gained = True
        while gained:
            gained = False
            for i in range(len(x)):
                for sign in (1.0, -1.0):
                    trial = x.copy()
                    trial[i] = min(max(trial[i] + sign * step[i], lo[i]), hi[i])
                    if trial[i] == x[i]:
                        continue
                    lap = _reference(track, pm, trial, SEARCH_DS_M).lap_s
                    if lap < best - 1e-4:
                        x, best, gained = trial, lap, True
                        break
        step /= 2
    return _reference(track, pm, x, 0.05)


def bound_lap_s(track: Track, vehicle: Vehicle) -> float:
    """`lap_bound(...).lap_s`, remembered on disk (the search takes seconds; every flight's summary
    asks): under $RACER_CACHE_DIR, else ~/.cache/racer, keyed by a digest of everything it
    depends on (the track's gates and podium, the vehicle, this module's and the reference's
    code, BOUND_VERSION for the Rust passes). A cache that cannot be read or written, or holds
    no positive lap, is passed over, never an error."""
    key = hashlib.sha256(json.dumps([BOUND_VERSION, _code_digest(),
                                     [(g.center_ned_m.tolist(), g.world_from_gate.tolist(), g.inner_size_m) for g in track.gates],
                                     np.asarray(track.podium_ned_m).tolist(), track.density_altitude_m, vehicle.values],
                                    sort_keys=True, default=str).encode()).hexdigest()[:24]
    if key in _MEMO:
        return _MEMO[key]
    try:
        path = Path(os.environ.get("RACER_CACHE_DIR") or Path.home() / ".cache" / "racer") / "bounds" / f"{key}.json"
    except RuntimeError:  # no home directory to be found
        path = None
    lap = math.nan
    if path is not None:
        try:
            lap = float(json.loads(path.read_text())["lap_s"])
        except (OSError, ValueError, KeyError, TypeError):
            pass
    if not (math.isfinite(lap) and lap > 0):
        lap = lap_bound(track, vehicle).lap_s
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps({"lap_s": lap, "track": track.name}))
                os.replace(tmp, path)
            except OSError:
                pass
    _MEMO[key] = lap
    return lap


@functools.cache
def _code_digest() -> str:
    """SHA-256 of this module's and the reference's source, read once a process."""
    return hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in (sys.modules[__name__], reference))).hexdigest()  # type: ignore[arg-type]


BOUND_VERSION = 2  # bump when rust/pointmass changes what it computes (the Python code is in the key)
_MEMO: dict[str, float] = {}


def lap_over_bound(lap_s: float | None, track: Track, vehicle: Vehicle) -> float | None:
    """A finished lap as a multiple of the track's bound (None for no lap)."""
    if lap_s is None or not math.isfinite(lap_s):
        return None
    return lap_s / bound_lap_s(track, vehicle)
