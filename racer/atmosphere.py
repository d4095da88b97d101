"""Air density, which sets how much throttle hovering takes (paper: 67 % at sea level, 73 % at
Littleton's density altitude)."""

from __future__ import annotations

SEA_LEVEL_DENSITY_KGPM3 = 1.225


def isa_air_density_kgpm3(density_altitude_m: float) -> float:
    """ISA troposphere density at a density altitude."""
    return SEA_LEVEL_DENSITY_KGPM3 * (1.0 - 2.25577e-5 * density_altitude_m) ** 4.2559
