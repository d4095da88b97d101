"""Path following (ours; tuning `racer`): fly the reference of `racer.control.reference` through
every gate of the believed map, at the speed planned for the whole track.

Each step finds the drone's progress along the path (the nearest sample in a window ahead of
the last), then asks for the reference's velocity there plus a pull back onto the path, and for
the reference's acceleration (turn and speed change) plus the drag as feed-forward; the
acceleration becomes a tilt. The paper's risk-aware idea stays: off the path by more than
`risk_free_m`, the speed falls towards `speed.align_mps`, reached at `risk_full_m`.
Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from racer.control.loops import TiltCommand
from racer.control.reference import PointMass, Reference, build_reference
from racer.control.tuning import Tuning
from racer.geometry import GRAVITY_MPS2
from racer.track import Track

SEARCH_BACK_M = 1.0  # the progress may slip back this far (an estimate's jump)
SEARCH_AHEAD_M = 5.0  # and jump ahead this far in one step


def controller_point_mass(tuning: Tuning, hover_throttle_frac: float, max_speed_mps: float = math.inf) -> PointMass:
    """What the reference may ask of the drone: weight plus `accel_frac` of the horizontal
    acceleration the thrust gives in level flight (thrust is linear in throttle, so
    T/m = g / hover throttle; thin air raises the hover throttle and lowers both), and no more
    than level flight at the reference bank needs (g / cos(bank)); no faster than
    `speed.full_mps` or `max_speed_mps`."""
    p = tuning.path
    g = GRAVITY_MPS2
    thrust = g / hover_throttle_frac
    level = p.accel_frac * math.sqrt(max(thrust * thrust - g * g, 0.0))
    bank = g / math.cos(math.radians(p.reference_bank_deg))
    return PointMass(min(math.hypot(g, level), bank), p.drag_linear_per_s, p.drag_quadratic_per_m, min(tuning.speed.full_mps, max_speed_mps))


def track_reference(track: Track, pm: PointMass, tangent_scale: float) -> Reference:
    """The controller's reference: from above the podium at the first gate's height, through
    every gate's centre along its normal."""
    start = np.array(track.podium_ned_m, dtype=float)
    start[2] = float(track.gates[0].center_ned_m[2])
    centres = np.array([g.center_ned_m for g in track.gates])
    normals = np.array([g.normal_ned for g in track.gates])
    return build_reference(start, centres, normals, pm, tangent_scale)


@dataclass(frozen=True)
class FollowCommand:
    tilt: TiltCommand  # flight frame
    altitude_m: float  # the reference's height a little ahead
    speed_mps: float  # the speed asked for
    lateral_mps: float  # the pull onto the path, flight-frame y
    off_path_m: float  # horizontal distance to the path
    s_m: float  # progress along the path
    target_ned_m: tuple[float, float, float]
    mode: str  # path | risk
    climb_mps: float = 0.0  # the reference's climb rate a little ahead, up positive
    accel_up_mps2: float = 0.0  # and its upward acceleration there


class PathFollower:
    def __init__(self, reference: Reference, tuning: Tuning) -> None:
        self.ref = reference
        self.tuning = tuning
        self.s_m: float | None = None  # progress along the path; the first step searches all of it
        self._p = reference.p_ned_m
        self._back = int(round(SEARCH_BACK_M / reference.ds_m))
        self._ahead = int(round(SEARCH_AHEAD_M / reference.ds_m))

    def _progress(self, position_ned_m: np.ndarray) -> int:
        if self.s_m is None:
            lo, hi = 0, len(self._p)
        else:
            i0 = self.ref.index(self.s_m)
            lo, hi = max(i0 - self._back, 0), min(i0 + self._ahead, len(self._p) - 1) + 1
        d = self._p[lo:hi] - position_ned_m
        i = lo + int(np.argmin(np.einsum("ij,ij->i", d, d)))
        self.s_m = float(self.ref.s_m[i])
        return i

    def step(self, position_ned_m: np.ndarray, velocity_ned_mps: np.ndarray, flight_yaw_rad: float) -> FollowCommand:
        p, ref = self.tuning.path, self.ref
        i = self._progress(position_ned_m)
        px, py, _pz = position_ned_m.tolist()
        vx, vy, _vz = velocity_ned_mps.tolist()
        speed = math.hypot(vx, vy)
        if not math.isfinite(speed):
            speed = 0.0  # (the estimator filters non-finite input; the progress must stay an index)
        s_m = float(ref.s_m[i])
        ia = ref.index(s_m + max(speed, 1.0) * p.lookahead_s)
        tx, ty, _ = ref.tangent_ned[i].tolist()
        th = max(math.hypot(tx, ty), 1e-6)
        tx, ty = tx / th, ty / th
        rx, ry, _rz = ref.p_ned_m[i].tolist()
        ex, ey = rx - px, ry - py
        along = ex * tx + ey * ty
        ex, ey = ex - along * tx, ey - along * ty  # the horizontal pull, perpendicular to the path
        off = math.hypot(ex, ey)

        v_ref = float(ref.speed_mps[ia]) * p.speed_frac
        mode = "path"
        if off > p.risk_free_m:
            slow = min(v_ref, self.tuning.speed.align_mps)
            k = min((off - p.risk_free_m) / max(p.risk_full_m - p.risk_free_m, 1e-6), 1.0)
            v_ref = v_ref + k * (slow - v_ref)
            mode = "risk"
        pull = min(p.position_gain_per_s * off, p.max_pull_mps)
        ux, uy = (ex / off, ey / off) if off > 1e-6 else (0.0, 0.0)
        vcx, vcy = v_ref * tx + pull * ux, v_ref * ty + pull * uy

        # feed-forward: the reference's turn at the speed asked for, its speed change, the drag
        kx, ky, _ = ref.curvature_ned_per_m[ia].tolist()
        j = min(ia + 1, len(ref.speed_mps) - 1)
        dv2_ds = (float(ref.speed_mps[j]) ** 2 - float(ref.speed_mps[ia]) ** 2) / ref.ds_m * p.speed_frac**2
        a_t = 0.5 * dv2_ds if mode == "path" else 0.0
        ax = v_ref * v_ref * kx + a_t * tx + p.velocity_gain_per_s * (vcx - vx)
        ay = v_ref * v_ref * ky + a_t * ty + p.velocity_gain_per_s * (vcy - vy)
        drag = p.drag_linear_per_s + p.drag_quadratic_per_m * speed
        ax, ay = ax + drag * vx, ay + drag * vy

        c, s = math.cos(flight_yaw_rad), math.sin(flight_yaw_rad)
        afx, afy = c * ax + s * ay, -s * ax + c * ay
        pitch = -math.atan2(afx, GRAVITY_MPS2)
        roll = math.atan2(afy, math.hypot(afx, GRAVITY_MPS2))
        lateral = -s * (pull * ux) + c * (pull * uy)
        altitude = -float(ref.p_ned_m[ia][2])
        target = tuple(float(x) for x in ref.p_ned_m[ia])
        climb = accel_up = 0.0
        if p.vertical_feedforward:
            tz = float(ref.tangent_ned[ia][2])
            climb = -v_ref * tz
            accel_up = -(v_ref * v_ref * float(ref.curvature_ned_per_m[ia][2]) + a_t * tz)
        return FollowCommand(TiltCommand(pitch, roll), altitude, v_ref, lateral, off, s_m, target, mode, climb, accel_up)  # type: ignore[arg-type]
