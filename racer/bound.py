"""A reference lap time for the vehicle's physical limits: `racer bound`.

A point mass, built to be faster than any flight of the simulated drone:
- its path is the shortest one from anywhere the drone may stand on the podium (the
  simulator places it up to PODIUM_JITTER_M off in x and y) through every gate's opening in
  order (any crossing point of the opening; a drone must fly at least that far), found as a
  convex problem (a sum of distances over boxes) by projected gradient descent;
- it turns at no cost: along the path only the speed is limited, by the acceleration the motors
  can give along each leg against gravity, |a u - g| <= T_max / m (all four motors at full
  thrust, at the track's air density), and by the least aerodynamic drag the airframe has
  (body drag of its smallest area, in still air; no rotor drag);
- it starts at rest and need not slow down anywhere.
What keeps it from being a proof: the path is the shortest polyline, with each leg's
acceleration limit, where a real path could dive to gain speed (and must then climb back, at a
cost), and the simulator's gusts (0.3 m/s) can lower the drag a little. Against racer's laps it
is far below (austin: 4.6 s against about 11 s; tested below every simulated lap) and it is
exact for a point mass on a straight line (sqrt(2 L / a) without drag, tested). A lap's ratio
to it, `lap_over_bound`, says how much of a lap is left to planning and control.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from racer.atmosphere import isa_air_density_kgpm3
from racer.errors import ConfigError
from racer.sim.vehicle import Vehicle
from racer.track import Track

STEP_M = 0.02  # the speed profile's integration step
PODIUM_JITTER_M = 0.3  # racer.sim.drone's start placement, up to this off the podium in x and y


@dataclass(frozen=True)
class LapBound:
    lap_s: float
    path_m: float
    top_speed_mps: float
    accel_horizontal_mps2: float
    crossings_ned_m: np.ndarray  # (G, 3): where the shortest path crosses each gate

    def to_dict(self) -> dict:
        return {"lap_s": self.lap_s, "path_m": self.path_m, "top_speed_mps": self.top_speed_mps,
                "accel_horizontal_mps2": self.accel_horizontal_mps2, "crossings_ned_m": self.crossings_ned_m.round(3).tolist()}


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


def lap_bound(track: Track, vehicle: Vehicle, drag: bool = True) -> LapBound:
    a = vehicle.values["airframe"]
    g = float(vehicle.values["environment"]["gravity_mps2"])  # type: ignore[arg-type]
    rho = isa_air_density_kgpm3(track.density_altitude_m)
    m = vehicle.mass_kg
    t_over_m = 4 * float(a["max_thrust_per_motor_n"]) * rho / float(a["reference_air_density_kgpm3"]) / m  # type: ignore[arg-type]
    if t_over_m <= g:
        raise ConfigError(track.source, "density_altitude_m", f"{track.density_altitude_m:g} m leaves {vehicle.name} a thrust-to-weight of "
                          f"{t_over_m / g:.2f}: it cannot lift off, so there is no lap to bound")
    k = 0.5 * rho * min(a["body_drag_area_m2"]) / m if drag else 0.0  # type: ignore[type-var]  # quadratic drag per unit mass, 1/m
    pts = shortest_path(track)
    crossings = pts[1:]
    t, v, length, top = 0.0, 0.0, 0.0, 0.0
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
            top = max(top, v)
        length += n
    return LapBound(t, length, top, math.sqrt(t_over_m * t_over_m - g * g), crossings)


def lap_over_bound(lap_s: float | None, track: Track, vehicle: Vehicle) -> float | None:
    """A finished lap as a multiple of the track's bound (None for no lap)."""
    if lap_s is None or not math.isfinite(lap_s):
        return None
    return lap_s / lap_bound(track, vehicle).lap_s
