"""Typed messages between modules. Each carries the time its data was sampled (`t_s`,
seconds on the flight clock); frames and units are in the field names."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from racer.geometry import euler_from_quat, matrix_from_quat


@dataclass(frozen=True)
class StateSample:
    """Vehicle state, true or estimated."""

    t_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    attitude_world_from_body: np.ndarray  # quaternion w, x, y, z
    rate_body_radps: np.ndarray

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw)."""
        return euler_from_quat(self.attitude_world_from_body)

    @property
    def world_from_body(self) -> np.ndarray:
        return matrix_from_quat(self.attitude_world_from_body)

    @property
    def height_m(self) -> float:
        return -float(self.position_ned_m[2])

    def to_record(self) -> dict:
        return {
            "t_s": self.t_s,
            "position_ned_m": self.position_ned_m.tolist(),
            "velocity_ned_mps": self.velocity_ned_mps.tolist(),
            "attitude_world_from_body": self.attitude_world_from_body.tolist(),
            "rate_body_radps": self.rate_body_radps.tolist(),
        }


@dataclass(frozen=True)
class RateCommand:
    """What the flight program sends the rate controller at 50 Hz: body rates (FRD) and
    collective throttle."""

    t_s: float
    roll_rate_radps: float
    pitch_rate_radps: float
    yaw_rate_radps: float
    throttle_frac: float

    def to_record(self) -> dict:
        return {
            "t_s": self.t_s,
            "roll_rate_radps": self.roll_rate_radps,
            "pitch_rate_radps": self.pitch_rate_radps,
            "yaw_rate_radps": self.yaw_rate_radps,
            "throttle_frac": self.throttle_frac,
        }
