"""Physics invariants of the simulated Racer AI (rust/quadsim through racer._native)."""

import math

import numpy as np
import pytest

from racer._native import ParameterError, QuadSimulator
from racer.errors import RacerError

G = 9.80665


def airborne(params, height_m=50.0, seed=1):
    params["environment"]["gust_std_mps"] = 0.0  # still air for the invariants
    return QuadSimulator(params, [0.0, 0.0, -height_m], 0.0, seed, on_ground=False)


def test_hover_throttle_holds_altitude(vehicle, sim_params):
    sim = airborne(sim_params)
    sim.set_command(0.0, 0.0, 0.0, vehicle.hover_throttle_frac(1.225))
    sim.advance_to(0.5)  # motors spin up from zero; the drop while they do is not hover
    vz0 = sim.state_row()[0][6]
    assert vz0 > 0.1  # it did sink while the motors spun up
    sim.advance_to(2.5)
    row = sim.state_row()[0]
    # Once spun up, hover thrust holds the vertical speed (drag only slows the sag).
    assert -0.05 < row[6] <= vz0 + 1e-6
    assert abs(vehicle.hover_throttle_frac(1.225) - 0.67) < 0.005


def test_hover_throttle_is_73_percent_at_littleton(vehicle):
    from racer.atmosphere import isa_air_density_kgpm3
    from racer.track import load_track

    rho = isa_air_density_kgpm3(load_track("littleton").density_altitude_m)
    assert vehicle.hover_throttle_frac(rho) == pytest.approx(0.73, abs=0.005)


def test_free_fall_at_g(sim_params):
    sim_params["airframe"]["motor_idle_frac"] = 0.0
    sim = airborne(sim_params)
    sim.set_command(0.0, 0.0, 0.0, 0.0)
    sim.advance_to(0.3)
    row = sim.state_row()[0]
    # Falling level with no thrust: g less quadratic drag, v = sqrt(g/k) tanh(sqrt(g k) t).
    k = 0.5 * 1.225 * sim_params["airframe"]["body_drag_area_m2"][2] / sim_params["airframe"]["mass_kg"]
    assert row[6] == pytest.approx(math.sqrt(G / k) * math.tanh(math.sqrt(G * k) * 0.3), rel=1e-3)
    assert row[6] == pytest.approx(G * 0.3, rel=0.02)


def test_terminal_speed_from_body_drag(sim_params):
    sim_params["airframe"]["motor_idle_frac"] = 0.0
    sim = airborne(sim_params, height_m=1000.0)
    sim.set_command(0.0, 0.0, 0.0, 0.0)
    sim.advance_to(12.0)
    area = sim_params["airframe"]["body_drag_area_m2"][2]
    expected = math.sqrt(2 * 3.0 * G / (1.225 * area))
    assert sim.state_row()[0][6] == pytest.approx(expected, rel=0.01)


def test_motor_lag_is_first_order(sim_params):
    tau = sim_params["airframe"]["motor_time_constant_s"]
    sim_params["airframe"]["motor_idle_frac"] = 0.0
    sim = airborne(sim_params)
    sim.set_command(0.0, 0.0, 0.0, 1.0)
    sim.advance_to(tau)
    thrust = sim.state_row()[0][14:18]
    full = sim_params["airframe"]["max_thrust_per_motor_n"]
    # The rate loop ticks at 1 kHz, so the first millisecond runs at the old command.
    assert np.all(np.abs(thrust / full - (1 - math.exp(-1))) < 0.03)


def test_drone_rests_on_podium_at_idle(sim_params):
    sim = QuadSimulator(sim_params, [0.0, 0.0, -0.1], 0.3, 2)
    sim.set_command(0.0, 0.0, 0.0, 0.0)
    sim.advance_to(1.0)
    row = sim.state_row()[0]
    assert row[21] == 1.0  # on the ground
    assert np.allclose(row[1:4], [0.0, 0.0, -0.1])


def test_same_seed_same_flight_bit_for_bit(sim_params):
    def fly(seed):
        sim_params["environment"]["gust_std_mps"] = 0.5
        sim = airborne(sim_params, seed=seed)
        sim.set_command(0.3, -0.2, 0.1, 0.7)
        sim.advance_to(1.0)
        return sim.drain_truth(), sim.drain_imu()

    a, b, c = fly(5), fly(5), fly(6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])


def test_bad_parameter_is_a_racer_error(sim_params):
    sim_params["airframe"]["mass_kg"] = -1.0
    with pytest.raises(ParameterError, match="mass_kg"):
        airborne(sim_params)
    del sim_params["imu"]
    with pytest.raises(RacerError, match="imu"):
        airborne(sim_params)


def test_non_finite_command_is_ignored(sim_params):
    sim = airborne(sim_params)
    sim.set_command(0.0, 0.0, 0.0, 0.67)
    sim.set_command(float("nan"), 0.0, 0.0, 0.67)
    sim.advance_to(0.5)
    assert np.all(np.isfinite(sim.state_row()))


def test_stub_lists_what_the_module_has():
    import racer._native as native

    stub = (__import__("pathlib").Path(native.__file__).parent / "_native.pyi").read_text()
    public = [n for n in dir(native) if not n.startswith("_")]
    assert {"QuadSimulator", "RacerError", "ParameterError", "TRUTH_COLUMNS", "fill_polygons"} <= set(public)
    for name in public:
        assert name in stub, f"{name} is missing from racer/_native.pyi"
    for method in ("set_command", "advance_to", "state_row", "drain_imu", "drain_range", "drain_truth", "imu_biases"):
        assert hasattr(native.QuadSimulator, method) and f"def {method}" in stub
