"""Attitude: a complementary filter on the gyroscope and the accelerometer (paper: "Attitude
estimation was performed using a complementary filter fed by gyroscope and accelerometer
data").

The gyroscope is integrated; while the measured specific force is close to 1 g in magnitude
the accelerometer's gravity direction pulls roll and pitch back (proportional gain) and feeds a
gyroscope-bias estimate (integral gain), as in Mahony's filter. Yaw is left to the gyroscope
and to the vision corrections (`rotate_yaw`). Plain floats: one step costs a few microseconds.

Frames: body FRD, world NED; quaternions (w, x, y, z) rotate body vectors into the world.
"""

from __future__ import annotations

import math

import numpy as np

from racer.estimation.params import Attitude
from racer.geometry import GRAVITY_MPS2


def quat_from_accel(accel_body_mps2: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Roll and pitch of a body at rest from its accelerometer (f = -g down), with a given yaw."""
    fx, fy, fz = (float(v) for v in accel_body_mps2)
    roll = math.atan2(-fy, -fz)
    pitch = math.atan2(fx, math.hypot(fy, fz))
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


class ComplementaryFilter:
    def __init__(self, params: Attitude, q0: np.ndarray) -> None:
        self.params = params
        q = np.asarray(q0, dtype=float)
        self.q = [float(v) for v in q / np.linalg.norm(q)]
        self.gyro_bias_radps = [0.0, 0.0, 0.0]
        self.rate_body_radps = [0.0, 0.0, 0.0]
        self.accel_used = 0
        self.accel_skipped = 0

    def step(self, dt_s: float, accel_body_mps2, gyro_body_radps) -> None:  # noqa: ANN001 - 3 floats each
        w, x, y, z = self.q
        gx = gyro_body_radps[0] - self.gyro_bias_radps[0]
        gy = gyro_body_radps[1] - self.gyro_bias_radps[1]
        gz = gyro_body_radps[2] - self.gyro_bias_radps[2]
        self.rate_body_radps = [gx, gy, gz]
        fx, fy, fz = accel_body_mps2
        n = math.sqrt(fx * fx + fy * fy + fz * fz)
        p = self.params
        if n > 1e-6 and abs(n - GRAVITY_MPS2) < p.accel_gate_g * GRAVITY_MPS2 and dt_s > 0:
            # measured "down" in the body (gravity reaction points up) and the estimated one
            mx, my, mz = -fx / n, -fy / n, -fz / n
            ex_, ey_, ez_ = 2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z
            # error rotation: measured x estimated
            cx, cy, cz = my * ez_ - mz * ey_, mz * ex_ - mx * ez_, mx * ey_ - my * ex_
            gx += p.accel_gain_per_s * cx
            gy += p.accel_gain_per_s * cy
            gz += p.accel_gain_per_s * cz
            b = self.gyro_bias_radps
            self.gyro_bias_radps = [b[0] - p.bias_gain_per_s2 * cx * dt_s, b[1] - p.bias_gain_per_s2 * cy * dt_s, b[2] - p.bias_gain_per_s2 * cz * dt_s]
            self.accel_used += 1
        else:
            self.accel_skipped += 1
        # q <- q * exp(omega dt / 2)
        hx, hy, hz = 0.5 * gx * dt_s, 0.5 * gy * dt_s, 0.5 * gz * dt_s
        w2 = w - x * hx - y * hy - z * hz
        x2 = x + w * hx + y * hz - z * hy
        y2 = y + w * hy - x * hz + z * hx
        z2 = z + w * hz + x * hy - y * hx
        k = 1.0 / math.sqrt(w2 * w2 + x2 * x2 + y2 * y2 + z2 * z2)
        self.q = [w2 * k, x2 * k, y2 * k, z2 * k]

    def rotate_yaw(self, delta_yaw_rad: float) -> None:
        """Turns the estimate about the world's vertical (a yaw correction)."""
        c, s = math.cos(delta_yaw_rad / 2), math.sin(delta_yaw_rad / 2)
        w, x, y, z = self.q
        self.q = [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w]

    @property
    def quat(self) -> np.ndarray:
        return np.array(self.q)

    def matrix(self) -> list[list[float]]:
        w, x, y, z = self.q
        return [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]

    @property
    def yaw_rad(self) -> float:
        w, x, y, z = self.q
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
