"""Horizontal odometry in the flat-body frame (paper: "State estimation", equations 1-2).

The flat-body frame is the local tangent plane turned by the yaw psi. The drag model predicts

    a_fb = -diag(d_x, d_y) R_fb_W(psi) v_W                  (paper eq. 1; racer's d > 0)

and the "alpha" filter mixes it with the accelerometer (subscript m):

    a_W = alpha R_W_fb [a_fb; 0] + (1 - alpha) R_W_B [a_x, a_y, 0]_m + [0, 0, g] + R_W_B [0, 0, a_z]_m

(paper eq. 2). alpha = 1 is the drag-only "flat-body" model, and `inertial` is the
accelerometer alone, a_W = R_W_B a_m + g.

Ours, `rotor_plane`: the same alpha mix, with the drag where a rotor's drag acts, in the rotor
plane (body x-y) on the body-frame velocity v_B = R_B_W v_W:

    a_B = alpha [-diag(d_x, d_y) v_B; 0] + (1 - alpha) [a_x, a_y, 0]_m + [0, 0, a_z]_m,   a_W = R_W_B a_B + g

The flat-body frame is the body only when level: at the 30-45 deg a racer leans, its drag turns
with the rotors, and the flat-body model's drag is the wrong size and direction.

Velocity and position are integrated (Euler, velocity first). Plain floats;
`acceleration_ned` is the one formula every user shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from racer.geometry import GRAVITY_MPS2


class OdometryModel(str, Enum):
    INERTIAL = "inertial"
    FLAT_BODY = "flat_body"
    ALPHA = "alpha"
    ROTOR_PLANE = "rotor_plane"


def acceleration_ned(model: OdometryModel, r_world_from_body, accel_body_mps2, velocity_ned_mps, drag_x_per_s: float, drag_y_per_s: float,  # noqa: ANN001
                     alpha: float) -> tuple[float, float, float]:
    """World acceleration (m/s^2, NED) of the chosen model from the attitude matrix (rows of
    R_W_B), the accelerometer (body FRD specific force) and the velocity the model holds
    (north, east, and optionally down: the rotor-plane model turns it into the body frame, 0
    when not given)."""
    r = r_world_from_body
    fx, fy, fz = accel_body_mps2
    if model is OdometryModel.ROTOR_PLANE:
        vx, vy = velocity_ned_mps[0], velocity_ned_mps[1]
        vz = velocity_ned_mps[2] if len(velocity_ned_mps) > 2 else 0.0
        bx = alpha * -drag_x_per_s * (r[0][0] * vx + r[1][0] * vy + r[2][0] * vz) + (1 - alpha) * fx
        by = alpha * -drag_y_per_s * (r[0][1] * vx + r[1][1] * vy + r[2][1] * vz) + (1 - alpha) * fy
        return (r[0][0] * bx + r[0][1] * by + r[0][2] * fz, r[1][0] * bx + r[1][1] * by + r[1][2] * fz,
                r[2][0] * bx + r[2][1] * by + r[2][2] * fz + GRAVITY_MPS2)
    # thrust axis: R_W_B [0, 0, a_z]
    tx, ty, tz = r[0][2] * fz, r[1][2] * fz, r[2][2] * fz + GRAVITY_MPS2
    mx = r[0][0] * fx + r[0][1] * fy
    my = r[1][0] * fx + r[1][1] * fy
    mz = r[2][0] * fx + r[2][1] * fy
    if model is OdometryModel.INERTIAL:
        return tx + mx, ty + my, tz + mz
    yaw = math.atan2(r[1][0], r[0][0])
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy = velocity_ned_mps[0], velocity_ned_mps[1]
    afx = -drag_x_per_s * (c * vx + s * vy)
    afy = -drag_y_per_s * (-s * vx + c * vy)
    dx, dy = c * afx - s * afy, s * afx + c * afy
    a = 1.0 if model is OdometryModel.FLAT_BODY else alpha
    return tx + a * dx + (1 - a) * mx, ty + a * dy + (1 - a) * my, tz + (1 - a) * mz


@dataclass
class Odometry:
    """Integrates one model from a start state; horizontal axes (the altitude filter owns z)."""

    model: OdometryModel
    drag_x_per_s: float
    drag_y_per_s: float
    alpha: float
    px: float = 0.0
    py: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    def reset(self, px: float, py: float, vx: float, vy: float) -> None:
        self.px, self.py, self.vx, self.vy = px, py, vx, vy

    def turn_velocity(self, yaw_rad: float) -> None:
        """Turns the velocity about the vertical (with a heading correction)."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        self.vx, self.vy = c * self.vx - s * self.vy, s * self.vx + c * self.vy

    def step(self, dt_s: float, r_world_from_body, accel_body_mps2, vz_ned_mps: float = 0.0) -> tuple[float, float, float]:  # noqa: ANN001
        """Advances by dt_s; `vz_ned_mps` is the vertical velocity (the altitude filter's),
        which only the rotor-plane model uses. Returns the world acceleration used."""
        ax, ay, az = acceleration_ned(self.model, r_world_from_body, accel_body_mps2, (self.vx, self.vy, vz_ned_mps), self.drag_x_per_s, self.drag_y_per_s,
                                      self.alpha)
        self.vx += ax * dt_s
        self.vy += ay * dt_s
        self.px += self.vx * dt_s
        self.py += self.vy * dt_s
        return ax, ay, az
