"""The failsafe controller: level the drone, brake to a hover and hold the height
(level-and-slow), or sink slowly to the floor and stop the motors there (descend).

The paper has none; ours is the race controller's own loops with gentle limits. It flies on
the estimate while the estimate is sound; when the IMU is lost (no attitude from the
estimator) it flies on an attitude dead-reckoned from its own rate commands, which the rate
controller tracks closely, and holds no velocity or height it cannot see.
Pure: stepped at the control rate. Without an IMU the landing is not seen (the range finder
is blind below 1 m): the motors stop once the descent has had time to reach the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from racer.control.loops import ThrustLoop, TiltCommand, attitude_to_rates, rate_limit, velocity_to_tilt
from racer.control.tuning import Tuning
from racer.geometry import euler_from_quat, quat_after_body_rates, rot_z
from racer.messages import FailsafeAction, RateCommand, StateSample

MAX_TILT_RAD = math.radians(20.0)  # ours: braking gently keeps the attitude dead-reckoning valid
DESCENT_MPS = 0.5  # ours: sink rate of a landing
LANDED_HEIGHT_M = 0.25  # ours: body centre this close to the floor counts as landed
TILT_RATE_RADPS = math.radians(90.0)
SINK_THRUST_OF_HOVER = 0.93  # ours: open-loop descent without an IMU, about 0.5 m/s
BLIND_DESCENT_S = 12.0  # ours: without an IMU, stop the motors after this long sinking (6 m at 0.5 m/s: any race height)


@dataclass
class SafeController:
    tuning: Tuning
    hover_throttle_frac: float

    def __post_init__(self) -> None:
        self.dt_s = 1.0 / self.tuning.control_rate_hz
        self.thrust = ThrustLoop(self.tuning.thrust, hover_throttle_frac=self.hover_throttle_frac)
        self._hold_height_m: float | None = None
        self._tilt_prev: TiltCommand | None = None
        self._euler_cmd_prev: tuple[float, float, float] | None = None
        self._dead_reckoned_q: np.ndarray | None = None
        self._descend_s = 0.0
        self.landed = False

    def reset(self) -> None:
        self.__post_init__()

    def step(self, state: StateSample, action: FailsafeAction, attitude_known: bool) -> RateCommand:
        """`attitude_known` False: the estimate's attitude is stale (IMU lost); fly on the
        attitude dead-reckoned from the commands since."""
        if action is FailsafeAction.DISARM or self.landed:
            return RateCommand(state.t_s, 0.0, 0.0, 0.0, 0.0, armed=False)
        q = np.asarray(state.attitude_world_from_body, dtype=float)
        if np.isfinite(q).all():
            self._dead_reckoned_q = q.copy()  # the estimator's (coasted on these commands when the IMU is lost)
        elif self._dead_reckoned_q is not None:
            q = self._dead_reckoned_q  # a broken estimate: our own reckoning from the last good attitude
        else:
            q = np.array([1.0, 0.0, 0.0, 0.0])
        roll, pitch, yaw = euler_from_quat(q)
        if self._hold_height_m is None:
            self._hold_height_m = state.height_m if math.isfinite(state.height_m) else 1.5
        if attitude_known:
            v_f = rot_z(yaw).T @ np.asarray(state.velocity_ned_mps)
            tilt = velocity_to_tilt((0.0, 0.0), (float(v_f[0]), float(v_f[1])), self.tuning.velocity)
            k = min(1.0, MAX_TILT_RAD / max(math.hypot(tilt.pitch_rad, tilt.roll_rad), 1e-9))
            tilt = TiltCommand(tilt.pitch_rad * k, tilt.roll_rad * k)
        else:
            tilt = TiltCommand(0.0, 0.0)  # no velocity to brake on: level, and let drag slow it
        tilt = rate_limit(self._tilt_prev, tilt, TILT_RATE_RADPS, self.dt_s)
        self._tilt_prev = tilt
        euler_cmd = (tilt.roll_rad, tilt.pitch_rad, yaw)
        rates = attitude_to_rates(euler_cmd, self._euler_cmd_prev, (roll, pitch, yaw), self.tuning.attitude, math.radians(90.0), self.dt_s)
        self._euler_cmd_prev = euler_cmd
        cos_bank = math.cos(roll) * math.cos(pitch)
        height = state.height_m
        climb = -float(state.velocity_ned_mps[2])
        if action is FailsafeAction.DESCEND:
            self._hold_height_m = max(self._hold_height_m - DESCENT_MPS * self.dt_s, -1.0)
            self._descend_s += self.dt_s
            blind_landed = not attitude_known and self._descend_s > BLIND_DESCENT_S
            if (math.isfinite(height) and height < LANDED_HEIGHT_M) or blind_landed:
                self.landed = True
                return RateCommand(state.t_s, 0.0, 0.0, 0.0, 0.0, armed=False)
        if attitude_known and math.isfinite(height) and math.isfinite(climb):
            throttle = self.thrust.step(self._hold_height_m, height, climb, max(cos_bank, 0.5), self.dt_s)
        else:
            # no accelerometer: the height estimate coasts (and the range finder is blind
            # below 1 m), so hold the weight open loop: hover thrust, a little less to sink
            throttle = self.hover_throttle_frac * (SINK_THRUST_OF_HOVER if action is FailsafeAction.DESCEND else 1.0) / max(cos_bank, 0.5)
        if not np.isfinite(state.attitude_world_from_body).all():
            self._dead_reckoned_q = quat_after_body_rates(q, rates, self.dt_s)
        return RateCommand(state.t_s, rates[0], rates[1], rates[2], float(np.clip(throttle, 0.0, 1.0)))
