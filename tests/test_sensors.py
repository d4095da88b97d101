"""BMI088 IMU and LIDAR-Lite v3 models."""

import numpy as np
import pytest

from racer._native import QuadSimulator

G0 = 9.80665


def test_imu_at_rest_reads_minus_g_quantised_at_430_hz(sim_params):
    sim = QuadSimulator(sim_params, [0.0, 0.0, -0.1], 0.0, 4)
    sim.advance_to(1.0)
    imu = sim.drain_imu()
    assert len(imu) == pytest.approx(430, abs=1)
    assert np.allclose(np.diff(imu[:, 0]), 1 / 430, atol=1e-9)
    accel_bias, gyro_bias = sim.imu_biases
    assert imu[:, 3].mean() == pytest.approx(-G0 + accel_bias[2], abs=0.01)
    lsb = 7e-4 * G0
    assert np.allclose(imu[:, 1:4] / lsb, np.round(imu[:, 1:4] / lsb), atol=1e-6)
    assert np.allclose(imu[:, 4:7] / 1e-3, np.round(imu[:, 4:7] / 1e-3), atol=1e-6)


def test_imu_clips_at_its_range(sim_params):
    sim_params["imu"]["accel_range_mps2"] = 5.0
    sim_params["imu"]["gyro_range_radps"] = 34.5
    sim = QuadSimulator(sim_params, [0.0, 0.0, -0.1], 0.0, 4)
    sim.advance_to(0.2)
    imu = sim.drain_imu()
    assert imu[:, 3].min() >= -5.0 - 1e-9
    assert np.isclose(imu[:, 3], -5.0, atol=0.01).all()


def test_range_finder_reads_height_along_body_axis(sim_params):
    sim = QuadSimulator(sim_params, [0.0, 0.0, -5.0], 0.0, 5, on_ground=False)
    sim.set_command(0.0, 0.0, 0.0, 0.7)
    sim.advance_to(0.2)
    rng = sim.drain_range()
    assert len(rng) == pytest.approx(24, abs=1)  # 120 Hz
    valid = rng[rng[:, 2] == 1.0]
    assert valid[:, 1].mean() == pytest.approx(5.0, abs=0.05)
    assert np.allclose(valid[:, 1] * 100, np.round(valid[:, 1] * 100), atol=1e-6)


def test_range_finder_invalid_below_one_metre_and_during_boot(sim_params):
    sim = QuadSimulator(sim_params, [0.0, 0.0, -0.1], 0.0, 6)
    sim.advance_to(0.2)
    assert not sim.drain_range()[:, 2].any()
    sim_params["range_finder"]["boot_delay_s"] = 1.5
    sim = QuadSimulator(sim_params, [0.0, 0.0, -5.0], 0.0, 6, on_ground=False)
    sim.set_command(0.0, 0.0, 0.0, 0.7)
    sim.advance_to(1.6)
    rng = sim.drain_range()
    assert not rng[rng[:, 0] < 1.5, 2].any()
    assert rng[rng[:, 0] >= 1.5, 2].all()
