"""The camera mount's yaw estimated in flight (racer/vision/mount.py)."""

import math

import numpy as np
import pytest

from racer.camera import load_camera_set
from racer.campaigns.runner import perturbed_cameras
from racer.control.tuning import load_tuning
from racer.estimation.params import EstimatorParams
from racer.geometry import matrix_from_euler, rot_z
from racer.sim.scenery import environment, track_hall
from racer.sim.vehicle import load_vehicle
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.mount import MountYaw, mount_yaw_sample
from racer.vision.runtime import GateNetRuntime


def test_a_turned_mount_shows_in_the_vertical_once_the_body_leans():
    cam = load_camera_set().cameras[0]
    world_from_gate = rot_z(0.4)
    for turn_deg in (-10.0, 4.0, 10.0):
        believed = rot_z(math.radians(turn_deg)) @ cam.body_from_camera
        for roll, pitch, yaw in ((0.1, -0.5, 0.3), (-0.4, -0.2, -1.0), (0.3, 0.4, 2.0)):
            world_from_camera = matrix_from_euler(roll, pitch, yaw) @ cam.body_from_camera  # the true mount
            camera_from_gate = world_from_camera.T @ world_from_gate
            assert math.degrees(mount_yaw_sample(camera_from_gate, world_from_gate, believed, roll, pitch)) == pytest.approx(turn_deg, abs=1e-6)
        # level: a turned mount is a heading error there, and says nothing
        level = matrix_from_euler(0.0, 0.0, 0.7) @ cam.body_from_camera
        assert math.isnan(mount_yaw_sample(level.T @ world_from_gate, world_from_gate, believed, 0.0, 0.0))


def test_the_window_decides_only_on_near_steady_agreeing_samples():
    m = MountYaw(samples=10)
    rng = np.random.default_rng(0)
    turns = [m.add(math.radians(8.0 + rng.normal(0, 1)), 5.0, 0.2) for _ in range(10)]
    assert turns[:9] == [None] * 9 and math.degrees(turns[9]) == pytest.approx(-8.0, abs=1.0)
    assert m.corrected_rad == turns[9]
    # small medians, far gates, fast tilting, wild or spread samples: no turn
    assert all(m.add(math.radians(2.0), 5.0, 0.2) is None for _ in range(10))
    assert all(m.add(math.radians(8.0), 20.0, 0.2) is None for _ in range(10))
    assert all(m.add(math.radians(8.0), 5.0, math.radians(200)) is None for _ in range(10))
    assert all(m.add(math.radians(40.0), 5.0, 0.2) is None for _ in range(10))
    assert all(m.add(math.radians(v), 5.0, 0.2) is None for v in np.linspace(-2.0, 18.0, 10))
    assert all(m.add(math.nan, 5.0, 0.2) is None for _ in range(10))
    assert m.corrected_rad == turns[9]


def test_the_window_slides_so_spread_samples_hold_a_decision_back_only_while_they_are_in_it():
    m = MountYaw(samples=10)
    # take-off: samples spread from -2 to 18 deg, then agreeing ones at 10 deg
    spread = [m.add(math.radians(v), 5.0, 0.2) for v in np.linspace(-2.0, 18.0, 10)]
    assert spread == [None] * 10
    steady = [m.add(math.radians(10.0), 5.0, 0.2) for _ in range(10)]
    # a batch window would wait for all ten; the sliding one turns once enough spread samples
    # left it: after three (the window then 4.7 to 18 deg and three 10s, interquartile 3.7 deg)
    k = next(i for i, t in enumerate(steady) if t is not None)
    assert k == 2 and math.degrees(steady[k]) == pytest.approx(-10.0, abs=1e-9)
    assert steady[k + 1:] == [None] * (9 - k)  # the window starts again after a turn
    assert m.corrected_rad == pytest.approx(math.radians(-10.0))


def test_flights_with_the_camera_believed_10_deg_off_turn_it_back():
    """Measured with GateNet version 9, seeds 0-5: all six turn the believed mount by -9.7 to
    -13.4 deg and finish; since the PnP leaves out a wrong corner, seed 1 (-13.4) turns back
    by 6.6 deg later and ends 3.2 deg the other side (seeds 6-15: one turn each, -7.8 to
    -12.8, all finish). Before the window slid, seed 0 hit gate 2 before any turn (the S-turn
    out of gate 1). With version 8 every seed turned and seed 1 crashed after its turn. Before the podium's bound
    (the estimator's reach before the first passage) the fixes 3 m off made the MHE jump, and
    only seeds 1 and 5 turned. Without the estimate none of seeds 0-9 finished."""
    track, cams = load_track("austin"), load_camera_set()
    believed = perturbed_cameras(cams, yaw_deg=10.0)
    turned = finished = 0
    for seed in range(6):
        r = fly_sim(track, load_vehicle(), load_tuning("s5"), seed, state="vision", cameras=cams, believed_cameras=believed,
                    params=EstimatorParams.load(), environment=environment(track_hall(track.name)), runtime=GateNetRuntime())
        summary = r.summary()
        turns = summary["vision"]["mount_yaw_corrections_deg"]
        if turns:
            turned += 1
            assert abs(10.0 + sum(turns)) < 4.0, (seed, turns)  # back to within 4 deg of the true mount, 10 deg the other way
            finished += summary["finished"]
    assert turned >= 5
    assert finished >= 5
