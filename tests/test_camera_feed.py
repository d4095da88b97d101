"""The drone's simulated camera: frames at 60 Hz from the true pose, after the delay."""

import numpy as np

from racer.camera import load_camera_set
from racer.sim.camera_feed import SimulatedCamera
from racer.sim.drone import SimulatedRacer
from racer.sim.scenery import environment


def test_frames_arrive_at_60_hz_after_the_delay_and_show_the_first_gate(vehicle, demo_track):
    drone = SimulatedRacer(vehicle, demo_track, seed=1)
    feed = SimulatedCamera(load_camera_set(), "right", demo_track, environment("baltimore_arena"), seed=3)
    got = []
    t = 0.0
    while t < 0.5:
        t += 0.02
        drone.advance_to(t)
        state = drone.truth()
        feed.expose(t, lambda _t: state)
        got += feed.due(t)
    exposures = np.array([f.t_exposure_s for f in got])
    assert len(got) >= 25
    assert np.allclose(np.diff(exposures), 1 / 60)
    delays = np.array([f.t_arrival_s - f.t_exposure_s for f in got])
    timing = feed.timing
    assert (delays >= timing.fixed_delay_s).all() and (delays <= timing.fixed_delay_s + timing.variable_delay_s).all()
    assert all(f.t_arrival_s <= 0.5 + 1e-9 for f in got)
    # on the podium the drone faces the first gate: it is in the mask
    assert got[-1].image.shape == (720, 1200, 3)
    frame = feed.render_at(state)
    assert 0 in frame.gates_in_view()
    assert frame.mask.any()
