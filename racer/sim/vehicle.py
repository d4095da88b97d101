"""The vehicle file: every simulator parameter with its unit and source.

Each entry reads `{value: ..., unit: ..., source: ...}`; the unit must be the one listed in
VEHICLE_FIELDS, so a value given in the wrong unit is an error rather than a silent mistake.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from pydantic import Field

from racer.config import SafeName, StrictModel, load_model, resolve
from racer.errors import ConfigError
from racer.geometry import GRAVITY_MPS2

MIN_THRUST_TO_WEIGHT = 1.2  # ours: hover at 83 % throttle or less (the Racer AI: 1.46); below, a run would sit on the podium

# section -> key -> (unit, number of values, lower bound, upper bound)
VEHICLE_FIELDS: dict[str, dict[str, tuple[str, int, float, float]]] = {
    "airframe": {
        "mass_kg": ("kg", 1, 0.05, 100.0),
        "inertia_kgm2": ("kg*m^2", 3, 1e-5, 10.0),
        "arm_length_m": ("m", 1, 0.02, 2.0),
        "max_thrust_per_motor_n": ("N", 1, 0.1, 1000.0),
        "reference_air_density_kgpm3": ("kg/m^3", 1, 0.3, 1.5),
        "motor_time_constant_s": ("s", 1, 1e-4, 1.0),
        "motor_idle_frac": ("fraction", 1, 0.0, 0.3),
        "yaw_torque_per_thrust_m": ("m", 1, 0.0, 0.2),
        "rotor_drag_kgps": ("kg/s", 1, 0.0, 20.0),
        "body_drag_area_m2": ("m^2", 3, 0.0, 5.0),
        "rotational_damping_nmsprad": ("N*m*s/rad", 1, 0.0, 1.0),
    },
    "rate_controller": {
        "loop_rate_hz": ("Hz", 1, 500.0, 32000.0),
        "p_gain": ("betaflight", 3, 0.0, 250.0),
        "i_gain": ("betaflight", 3, 0.0, 250.0),
        "d_gain": ("betaflight", 3, 0.0, 250.0),
        "max_rate_degps": ("deg/s", 3, 10.0, 2000.0),
        "gyro_lowpass_hz": ("Hz", 1, 10.0, 1000.0),
        "dterm_lowpass_hz": ("Hz", 1, 10.0, 1000.0),
        "iterm_limit_frac": ("fraction", 1, 0.0, 1.0),
        "pidsum_limit_frac": ("fraction", 3, 0.0, 1.0),
    },
    "imu": {
        "rate_hz": ("Hz", 1, 1.0, 10000.0),
        "accel_range_g": ("g", 1, 1.0, 100.0),
        "gyro_range_radps": ("rad/s", 1, 1.0, 100.0),
        "accel_resolution_g": ("g", 1, 1e-6, 0.1),
        "gyro_resolution_radps": ("rad/s", 1, 1e-6, 0.1),
        "accel_noise_std_mps2": ("m/s^2", 1, 0.0, 10.0),
        "gyro_noise_std_radps": ("rad/s", 1, 0.0, 1.0),
        "accel_bias_std_mps2": ("m/s^2", 1, 0.0, 10.0),
        "gyro_bias_std_radps": ("rad/s", 1, 0.0, 1.0),
        "vibration_accel_mps2": ("m/s^2", 1, 0.0, 50.0),
        "vibration_gyro_radps": ("rad/s", 1, 0.0, 5.0),
        "vibration_freq_hz": ("Hz", 1, 0.0, 2000.0),
    },
    "range_finder": {
        "rate_hz": ("Hz", 1, 1.0, 1000.0),
        "min_range_m": ("m", 1, 0.0, 10.0),
        "max_range_m": ("m", 1, 1.0, 200.0),
        "resolution_m": ("m", 1, 1e-4, 1.0),
        "noise_std_m": ("m", 1, 0.0, 1.0),
        "boot_delay_s": ("s", 1, 0.0, 10.0),
    },
    "environment": {
        "gravity_mps2": ("m/s^2", 1, 1.0, 30.0),
        "wind_ned_mps": ("m/s", 3, -30.0, 30.0),
        "gust_std_mps": ("m/s", 1, 0.0, 10.0),
        "gust_time_constant_s": ("s", 1, 0.01, 100.0),
    },
    "integration": {
        "max_physics_step_s": ("s", 1, 1e-5, 0.001),
        "truth_rate_hz": ("Hz", 1, 10.0, 2000.0),
    },
}


class Param(StrictModel):
    value: float | Annotated[list[float], Field(max_length=16)]
    unit: str
    source: Annotated[str, Field(min_length=1)]


class VehicleSpec(StrictModel):
    name: SafeName
    airframe: dict[str, Param]
    rate_controller: dict[str, Param]
    imu: dict[str, Param]
    range_finder: dict[str, Param]
    environment: dict[str, Param]
    integration: dict[str, Param]


@dataclass(frozen=True)
class Vehicle:
    """Validated vehicle: `values[section][key]` in the file's units."""

    name: str
    values: dict[str, dict[str, float | tuple[float, ...]]]
    source: str

    def get(self, section: str, key: str) -> float | tuple[float, ...]:
        return self.values[section][key]

    @property
    def mass_kg(self) -> float:
        return float(self.values["airframe"]["mass_kg"])  # type: ignore[arg-type]

    def hover_throttle_frac(self, air_density_kgpm3: float) -> float:
        """Collective throttle that holds hover at this air density (thrust linear in throttle)."""
        a = self.values["airframe"]
        g = float(self.values["environment"]["gravity_mps2"])  # type: ignore[arg-type]
        t_max = float(a["max_thrust_per_motor_n"]) * air_density_kgpm3 / float(a["reference_air_density_kgpm3"])  # type: ignore[arg-type]
        idle = float(a["motor_idle_frac"])  # type: ignore[arg-type]
        frac = self.mass_kg * g / (4 * t_max)
        return (frac - idle) / (1 - idle)


def _check(path: str, spec: VehicleSpec) -> dict[str, dict[str, float | tuple[float, ...]]]:
    values: dict[str, dict[str, float | tuple[float, ...]]] = {}
    for section, fields in VEHICLE_FIELDS.items():
        given: dict[str, Param] = getattr(spec, section)
        for key in given:
            if key not in fields:
                raise ConfigError(path, f"{section}.{key}", "unknown key")
        values[section] = {}
        for key, (unit, n, lo, hi) in fields.items():
            field = f"{section}.{key}"
            if key not in given:
                raise ConfigError(path, field, f"missing; expected {{value, unit: {unit}, source}}")
            p = given[key]
            if p.unit != unit:
                raise ConfigError(path, f"{field}.unit", f"expected {unit!r}, got {p.unit!r}")
            v = p.value if isinstance(p.value, list) else [p.value]
            if len(v) != n:
                raise ConfigError(path, f"{field}.value", f"expected {n} number(s), got {len(v)}")
            for x in v:
                if not (math.isfinite(x) and lo <= x <= hi):
                    raise ConfigError(path, f"{field}.value", f"expected a number in [{lo}, {hi}] {unit}, got {x}")
            values[section][key] = float(v[0]) if n == 1 else tuple(float(x) for x in v)
    if values["range_finder"]["min_range_m"] >= values["range_finder"]["max_range_m"]:  # type: ignore[operator]
        raise ConfigError(path, "range_finder.min_range_m", "expected less than max_range_m")
    a, g = values["airframe"], float(values["environment"]["gravity_mps2"])  # type: ignore[arg-type]
    twr = 4 * float(a["max_thrust_per_motor_n"]) / (float(a["mass_kg"]) * g)  # type: ignore[arg-type]
    if twr < MIN_THRUST_TO_WEIGHT:
        raise ConfigError(path, "airframe.max_thrust_per_motor_n", f"4 motors of {a['max_thrust_per_motor_n']} N lift {twr:.2f} times the weight of "
                          f"{a['mass_kg']} kg; expected at least {MIN_THRUST_TO_WEIGHT} (it must hover with a margin to fly at all)")
    return values


def load_vehicle(name_or_path: str | Path = "racer_ai") -> Vehicle:
    path = resolve(str(name_or_path), "vehicles")
    spec = load_model(path, VehicleSpec)
    return Vehicle(name=spec.name, values=_check(str(path), spec), source=str(path))


def native_params(vehicle: Vehicle, air_density_kgpm3: float) -> dict[str, dict[str, object]]:
    """The nested dict of SI values that racer._native.QuadSimulator takes."""
    v = {s: dict(d) for s, d in vehicle.values.items()}
    rc = v["rate_controller"]
    rc["max_rate_radps"] = tuple(math.radians(x) for x in rc.pop("max_rate_degps"))  # type: ignore[union-attr]
    imu = v["imu"]
    imu["accel_range_mps2"] = float(imu.pop("accel_range_g")) * GRAVITY_MPS2  # type: ignore[arg-type]
    imu["accel_resolution_mps2"] = float(imu.pop("accel_resolution_g")) * GRAVITY_MPS2  # type: ignore[arg-type]
    v["environment"]["air_density_kgpm3"] = air_density_kgpm3
    return v  # type: ignore[return-value]
