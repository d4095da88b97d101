"""Altitude: a Kalman filter on the 6 Hz low-passed vertical acceleration (prediction) and the
50 Hz low-passed, attitude-corrected range finder (update) (paper: "State estimation").

State: height above the floor h (m, up) and vertical speed (m/s, up). Invalid ranges (outside
1-40 m, the boot delay, too much tilt) and ranges far from the prediction are not used and are
counted; the range low-pass restarts after a gap so that it never blends in stale readings.
"""

from __future__ import annotations

import math

from racer.estimation.params import Altitude


class LowPass:
    """First-order low-pass on irregular samples."""

    def __init__(self, cutoff_hz: float) -> None:
        self.tau_s = 1.0 / (2 * math.pi * cutoff_hz)
        self.value: float | None = None

    def step(self, x: float, dt_s: float) -> float:
        if self.value is None or dt_s <= 0:
            self.value = x if self.value is None else self.value
            return self.value
        k = dt_s / (dt_s + self.tau_s)
        self.value += k * (x - self.value)
        return self.value

    def reset(self) -> None:
        self.value = None


class AltitudeFilter:
    def __init__(self, params: Altitude, height_m: float, climb_mps: float = 0.0) -> None:
        self.params = params
        self.h = height_m
        self.v = climb_mps
        self.p = [[0.01, 0.0], [0.0, 0.01]]
        self.accel_lp = LowPass(params.accel_cutoff_hz)
        self.range_lp = LowPass(params.range_cutoff_hz)
        self._last_range_t: float | None = None
        self.updates = 0
        self.invalid = 0
        self.rejected = 0

    def predict(self, dt_s: float, accel_up_mps2: float) -> None:
        a = self.accel_lp.step(accel_up_mps2, dt_s)
        self.h += self.v * dt_s + 0.5 * a * dt_s * dt_s
        self.v += a * dt_s
        q = self.params.accel_noise_mps2 ** 2
        p = self.p
        # P = F P F' + G q G', F = [[1, dt], [0, 1]], G = [dt^2/2, dt]
        p00 = p[0][0] + dt_s * (p[1][0] + p[0][1]) + dt_s * dt_s * p[1][1] + q * dt_s ** 4 / 4
        p01 = p[0][1] + dt_s * p[1][1] + q * dt_s ** 3 / 2
        p11 = p[1][1] + q * dt_s * dt_s
        self.p = [[p00, p01], [p01, p11]]

    def update_range(self, t_s: float, range_m: float, valid: bool, down_component: float) -> None:
        """down_component: world-z of the body z axis (cos of the tilt) at the reading."""
        if not valid or not math.isfinite(range_m) or down_component < self.params.min_down_component:
            self.invalid += 1
            self._last_range_t = None
            self.range_lp.reset()
            return
        dt = 0.0 if self._last_range_t is None else t_s - self._last_range_t
        if dt > 0.1:
            self.range_lp.reset()
        self._last_range_t = t_s
        z = self.range_lp.step(range_m * down_component, dt)
        innovation = z - self.h
        if abs(innovation) > self.params.max_innovation_m:
            self.rejected += 1
            self.range_lp.reset()
            return
        r = self.params.range_noise_m ** 2
        p = self.p
        s = p[0][0] + r
        k0, k1 = p[0][0] / s, p[1][0] / s
        self.h += k0 * innovation
        self.v += k1 * innovation
        self.p = [[(1 - k0) * p[0][0], (1 - k0) * p[0][1]], [p[1][0] - k1 * p[0][0], p[1][1] - k1 * p[0][1]]]
        self.updates += 1
