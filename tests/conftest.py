import copy

import pytest

from racer.sim.vehicle import load_vehicle, native_params
from racer.track import load_track


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="session")
def demo_track():
    return load_track("demo")


@pytest.fixture
def sim_params(vehicle):
    """Native parameters at sea level, a fresh copy per test to modify freely."""
    return copy.deepcopy(native_params(vehicle, 1.225))
