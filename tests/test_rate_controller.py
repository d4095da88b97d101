"""The Betaflight-style rate loop: step response of each axis from hover."""

import numpy as np
import pytest

from racer._native import QuadSimulator


def step_response(params, hover, axis, amplitude_radps=2.0):
    sim = QuadSimulator(params, [0.0, 0.0, -20.0], 0.0, 3, on_ground=False)
    sim.set_command(0.0, 0.0, 0.0, hover)
    sim.advance_to(0.5)
    cmd = [0.0, 0.0, 0.0]
    cmd[axis] = amplitude_radps
    sim.set_command(*cmd, hover)
    sim.drain_truth()
    sim.advance_to(1.0)
    tr = sim.drain_truth()
    t = tr[:, 0] - 0.5
    w = tr[:, 11 + axis] / amplitude_radps
    return t, w


@pytest.mark.parametrize("axis", [0, 1])
def test_roll_and_pitch_rate_step_is_fast_and_damped(vehicle, sim_params, axis):
    t, w = step_response(sim_params, vehicle.hover_throttle_frac(1.225), axis)
    rise = t[np.argmax(w >= 0.63)]
    assert rise < 0.08  # 63 % within 80 ms
    assert w.max() < 1.15  # overshoot under 15 %
    assert abs(w[-1] - 1.0) < 0.05  # settles on the setpoint


def test_yaw_rate_step_reaches_setpoint(vehicle, sim_params):
    t, w = step_response(sim_params, vehicle.hover_throttle_frac(1.225), 2)
    # Yaw is the weak axis of a quad: slower, and the I term overshoots a little.
    assert t[np.argmax(w >= 0.63)] < 0.3
    assert w.max() < 1.25
    assert abs(w[-1] - 1.0) < 0.2


def test_commanded_rate_is_limited_to_betaflight_full_stick(vehicle, sim_params):
    t, w = step_response(sim_params, vehicle.hover_throttle_frac(1.225), 0, amplitude_radps=20.0)
    max_rate = sim_params["rate_controller"]["max_rate_radps"][0]
    assert w[-1] * 20.0 == pytest.approx(max_rate, rel=0.05)
