"""A reference through the gates: a smooth path and the fastest speed a point mass can hold
along it, used by the path-following controller (tuning `racer`) and by `racer bound`.

The path: cubic Hermite segments from the start through each gate's crossing point, leaving
each gate along its normal (the way a drone flies through it), each tangent `tangent_scale`
times its segment's chord long; it runs `run_out_m` straight on past the last gate.

The speed: a point mass whose specific force (thrust over mass) is at most `force_mps2` in any
direction, against gravity and a drag of `drag_linear_per_s` v + `drag_quadratic_per_m` v^2
along the path. Along a fixed path this is a one-dimensional problem solved exactly by the
classic two passes: forward at the most acceleration the force leaves after the turn and
gravity, backward at the most braking, each capped by the speed at which the turn alone takes
all of the force. So turning is charged, unlike a bound along the shortest polyline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from racer import _native
from racer.geometry import GRAVITY_MPS2


@dataclass(frozen=True)
class PointMass:
    force_mps2: float  # the most specific force (thrust / mass) in any direction
    drag_linear_per_s: float = 0.0
    drag_quadratic_per_m: float = 0.0
    max_speed_mps: float = 40.0
    gravity_mps2: float = GRAVITY_MPS2


@dataclass(frozen=True)
class Reference:
    """Samples every `ds_m` along the path: position, unit tangent, curvature vector (d2p/ds2,
    perpendicular to the tangent), speed, and the time to reach each sample."""

    s_m: np.ndarray
    p_ned_m: np.ndarray
    tangent_ned: np.ndarray
    curvature_ned_per_m: np.ndarray
    speed_mps: np.ndarray
    t_s: np.ndarray
    gate_s_m: np.ndarray  # arc length at each gate's crossing
    ds_m: float

    @property
    def lap_s(self) -> float:
        """Time from the start (at rest) to the last gate's crossing."""
        return float(np.interp(self.gate_s_m[-1], self.s_m, self.t_s))

    @property
    def length_m(self) -> float:
        return float(self.gate_s_m[-1])

    def index(self, s_m: float) -> int:
        return int(min(max(round(s_m / self.ds_m), 0), len(self.s_m) - 1))


def hermite_path(points_ned_m: np.ndarray, directions_ned: np.ndarray, tangent_scale: float | np.ndarray, ds_m: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s, p, unit tangent, curvature vector, knots) resampled every ds_m along Hermite segments
    through `points` (W, 3) with unit `directions` (W, 3); `tangent_scale` per segment or one for
    all; `knots` is the arc length at each of the points."""
    pts = np.asarray(points_ned_m, dtype=float)
    dirs = np.asarray(directions_ned, dtype=float)
    n_seg = len(pts) - 1
    scale = np.broadcast_to(np.asarray(tangent_scale, dtype=float), (n_seg,))[:, None]
    p0, p1 = pts[:-1], pts[1:]
    chord = np.linalg.norm(p1 - p0, axis=1)[:, None]
    m0, m1 = dirs[:-1] * chord * scale, dirs[1:] * chord * scale
    # every segment sampled alike, finely enough for the longest, its end left to the next
    n = max(8, int(math.ceil(4 * float(chord.max()) / ds_m)))
    u = (np.arange(n) / n)[None, :, None]
    u2, u3 = u * u, u * u * u
    a, b, c, d = p0[:, None], m0[:, None], p1[:, None], m1[:, None]
    p = (2 * u3 - 3 * u2 + 1) * a + (u3 - 2 * u2 + u) * b + (-2 * u3 + 3 * u2) * c + (u3 - u2) * d
    d1 = (6 * u2 - 6 * u) * a + (3 * u2 - 4 * u + 1) * b + (-6 * u2 + 6 * u) * c + (3 * u2 - 2 * u) * d
    d2 = (12 * u - 6) * a + (6 * u - 4) * b + (-12 * u + 6) * c + (6 * u - 2) * d
    p = np.vstack([p.reshape(-1, 3), pts[-1:]])
    d1 = np.vstack([d1.reshape(-1, 3), m1[-1:]])  # at u = 1
    d2 = np.vstack([d2.reshape(-1, 3), (6 * p0[-1] + 2 * m0[-1] - 6 * p1[-1] + 4 * m1[-1])[None]])
    s_fine = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    speed = np.maximum(np.linalg.norm(d1, axis=1, keepdims=True), 1e-9)
    tangent = d1 / speed
    curvature = (d2 - np.sum(d2 * tangent, axis=1, keepdims=True) * tangent) / speed**2
    s = np.arange(0.0, s_fine[-1], ds_m)
    res = [np.column_stack([np.interp(s, s_fine, a[:, j]) for j in range(3)]) for a in (p, tangent, curvature)]
    res[1] /= np.maximum(np.linalg.norm(res[1], axis=1, keepdims=True), 1e-9)
    # each sample keeps the sharpest turn between its neighbours, so that no turn tighter than
    # the samples falls between them (a tight hairpin, or a near-cusp the search would exploit)
    k2 = np.sum(curvature * curvature, axis=1)
    bins = np.minimum(np.rint(s_fine / ds_m).astype(int), len(s) - 1)
    order = np.lexsort((k2, bins))
    last = np.flatnonzero(np.diff(np.append(bins[order], len(s))))  # each bin's sharpest sample
    sharpest = order[last]
    b = bins[sharpest]
    sharper = k2[sharpest] > np.sum(res[2][b] ** 2, axis=1)
    res[2][b[sharper]] = curvature[sharpest[sharper]]
    knots = s_fine[np.arange(n_seg + 1) * n]
    return s, res[0], res[1], res[2], knots


def speed_profile(tangent: np.ndarray, curvature: np.ndarray, ds_m: float, pm: PointMass, v_start_mps: float = 0.0) -> np.ndarray:
    """The fastest speed at each sample for the point mass, starting at v_start (see the module;
    the two passes run in rust/pointmass, which raises ParameterError for a force below the
    weight or a sample that is not finite)."""
    g = np.array([0.0, 0.0, pm.gravity_mps2])  # NED: gravity along +z
    g_along = np.ascontiguousarray(tangent @ g)
    g_across = np.ascontiguousarray(g - g_along[:, None] * tangent)
    return _native.speed_profile(np.ascontiguousarray(curvature, dtype=float), g_across, g_along, ds_m, pm.force_mps2,
                                 pm.drag_linear_per_s, pm.drag_quadratic_per_m, pm.max_speed_mps, v_start_mps)


def build_reference(start_ned_m: np.ndarray, crossings_ned_m: np.ndarray, directions_ned: np.ndarray, pm: PointMass,
                    tangent_scale: float | np.ndarray = 1.0, ds_m: float = 0.05, run_out_m: float = 10.0,
                    v_start_mps: float = 0.0) -> Reference:
    """The reference from a start through gate crossings (G, 3) leaving along `directions`
    (G, 3); the start's direction points at the first crossing."""
    crossings = np.asarray(crossings_ned_m, dtype=float)
    dirs = np.asarray(directions_ned, dtype=float)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    start = np.asarray(start_ned_m, dtype=float)
    first = crossings[0] - start
    d0 = first / max(float(np.linalg.norm(first)), 1e-9)
    pts = np.vstack([start, crossings, crossings[-1] + dirs[-1] * run_out_m])
    all_dirs = np.vstack([d0, dirs, dirs[-1]])
    scales = np.append(np.broadcast_to(np.asarray(tangent_scale, dtype=float), (len(crossings),)), 1.0)
    s, p, t, k, knots = hermite_path(pts, all_dirs, scales, ds_m)
    v = speed_profile(t, k, ds_m, pm, v_start_mps)
    dt = 2 * ds_m / np.maximum(v[:-1] + v[1:], 1e-6)
    times = np.concatenate([[0.0], np.cumsum(dt)])
    return Reference(s, p, t, k, v, times, knots[1:-1], ds_m)
