"""The simulated drone as flight code sees it: an autopilot that takes rate commands, sensors
that produce samples, and (for the referee and the log only) ground truth.

Physics sit behind the `Dynamics` protocol; `racer._native.QuadSimulator` (rust/quadsim) is
the default implementation and another model can be swapped in through `dynamics_factory`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from racer._native import QuadSimulator
from racer.atmosphere import isa_air_density_kgpm3
from racer.messages import MOTORS, ON_GROUND, POS, QUAT, RATE, SPECIFIC_FORCE, T, VEL, RateCommand, StateSample, state_from_truth_row
from racer.sim.vehicle import Vehicle, native_params
from racer.track import Track

__all__ = ["MOTORS", "ON_GROUND", "POS", "QUAT", "RATE", "SPECIFIC_FORCE", "T", "VEL", "Dynamics", "SensorBatch", "SimulatedRacer"]


class Dynamics(Protocol):
    """What a physics model offers the simulated drone."""

    def set_command(self, roll_rate_radps: float, pitch_rate_radps: float, yaw_rate_radps: float, throttle_frac: float) -> None: ...
    def advance_to(self, t_end_s: float) -> None: ...
    def drain_imu(self) -> np.ndarray: ...
    def drain_range(self) -> np.ndarray: ...
    def drain_truth(self) -> np.ndarray: ...
    def state_row(self) -> np.ndarray: ...


DynamicsFactory = Callable[[dict, list[float], float, int], Dynamics]


@dataclass(frozen=True)
class SensorBatch:
    """Samples produced since the previous batch."""

    imu: np.ndarray  # (N, 7): t_s, accel body xyz m/s^2, gyro body xyz rad/s
    range: np.ndarray  # (N, 3): t_s, range m (NaN if none), valid 0/1
    truth: np.ndarray  # (N, 22): truth rows




class SimulatedRacer:
    """The Racer AI on its podium, on a lockstep clock."""

    def __init__(
        self,
        vehicle: Vehicle,
        track: Track,
        seed: int,
        air_density_kgpm3: float | None = None,
        dynamics_factory: DynamicsFactory | None = None,
        podium_jitter_m: float = 0.3,
        podium_jitter_yaw_deg: float = 5.0,
    ) -> None:
        """`seed` sets the sensor noise, the gusts and where exactly the drone stands: the
        podium pose is perturbed uniformly by up to `podium_jitter_m` and
        `podium_jitter_yaw_deg` (the real races started from podiums placed by hand)."""
        self.air_density_kgpm3 = air_density_kgpm3 or isa_air_density_kgpm3(track.density_altitude_m)
        params = native_params(vehicle, self.air_density_kgpm3)
        rng = np.random.default_rng(seed)
        start = track.podium_ned_m + np.array([*rng.uniform(-podium_jitter_m, podium_jitter_m, 2), 0.0])
        yaw = track.podium_yaw_rad + np.radians(rng.uniform(-podium_jitter_yaw_deg, podium_jitter_yaw_deg))
        self.start_ned_m = start
        factory = dynamics_factory or QuadSimulator
        self.dynamics: Dynamics = factory(params, [float(x) for x in start], float(yaw), seed)
        self.hover_throttle_frac = vehicle.hover_throttle_frac(self.air_density_kgpm3)

    def send(self, command: RateCommand) -> None:
        self.dynamics.set_command(command.roll_rate_radps, command.pitch_rate_radps, command.yaw_rate_radps, command.throttle_frac)

    def advance_to(self, t_end_s: float) -> SensorBatch:
        self.dynamics.advance_to(t_end_s)
        return SensorBatch(self.dynamics.drain_imu(), self.dynamics.drain_range(), self.dynamics.drain_truth())

    def truth(self) -> StateSample:
        return state_from_truth_row(self.dynamics.state_row()[0])
