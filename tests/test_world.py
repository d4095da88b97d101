"""The border between the drone and the world: the simulator builds the true track, the onboard
program flies the believed one; a map 1 m off still flies on vision, a map 3 m off on ground
truth flies where the map says (and misses the true gates); the simulated autopilot's own
RX-loss failsafe levels the drone."""

import math

import numpy as np
import pytest
import yaml

from racer.camera import load_camera_set
from racer.control.tuning import load_tuning
from racer.geometry import euler_from_quat
from racer.messages import RateCommand
from racer.sim.scenery import environment
from racer.sim.world import SimWorld
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.runtime import GateNetRuntime

DEMO = load_track("demo")


def shifted_map(tmp_path, east_m: float):
    with open(DEMO.source) as f:
        spec = yaml.safe_load(f)
    for g in spec["gates"]:
        g["position_ned_m"][1] += east_m
    path = tmp_path / f"demo-east{east_m}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return load_track(path)


@pytest.mark.slow
def test_a_believed_map_1_m_off_the_true_one_still_flies_on_vision(tmp_path, vehicle):
    believed = shifted_map(tmp_path, 1.0)
    runtime = GateNetRuntime()
    results = [fly_sim(DEMO, vehicle, load_tuning("s5"), seed, state="vision", believed_track=believed, environment=environment("warehouse"),
                       runtime=runtime) for seed in range(3)]
    assert sum(r.finished for r in results) >= 2, [r.end_detail for r in results]
    # the referee judged the true gates: every passage is inside the true opening
    half = DEMO.gates[0].inner_size_m / 2
    assert all(abs(p.offset_gate_m[0]) < half for r in results for p in r.passages)


def test_on_ground_truth_the_drone_flies_through_where_its_map_says(tmp_path, vehicle):
    believed = shifted_map(tmp_path, 3.0)
    r = fly_sim(DEMO, vehicle, load_tuning("s5"), 0, believed_track=believed)
    assert not r.finished and r.end.value == "missed-gate" and "g1" in r.end_detail
    ok = fly_sim(DEMO, vehicle, load_tuning("s5"), 0, believed_track=shifted_map(tmp_path, 0.0))
    assert ok.finished


def test_the_autopilot_levels_the_drone_when_commands_stop(vehicle):
    world = SimWorld(DEMO, vehicle, load_camera_set(), None, seed=0)
    t = 0.0
    while t < 1.5:  # hover, then roll at 1 rad/s to about 30 deg
        rate = 1.0 if t > 1.0 else 0.0
        world.autopilot.send(RateCommand(t, rate, 0.0, 0.0, 0.8 if t < 0.8 else 0.68))
        t = round(t + 0.02, 2)
        world.advance_to(t)
    roll0 = euler_from_quat(world.truth().attitude_world_from_body)[0]
    assert roll0 > math.radians(15)
    world.advance_to(t + 0.08)
    assert not world.autopilot.in_failsafe  # within the 0.1 s hold
    world.advance_to(t + 1.5)
    assert world.autopilot.in_failsafe and world.autopilot.failsafe_s > 1.3
    roll, pitch, _ = euler_from_quat(world.truth().attitude_world_from_body)
    assert abs(roll) < math.radians(3) and abs(pitch) < math.radians(3)
    world.autopilot.send(RateCommand(t + 1.5, 0.0, 0.0, 0.0, 0.67))
    world.advance_to(t + 1.52)
    assert not world.autopilot.in_failsafe


def test_the_world_keeps_the_truth_and_the_program_never_sees_it(vehicle):
    world = SimWorld(DEMO, vehicle, load_camera_set(), environment("warehouse"), seed=2)
    port = world.camera("right_centre")
    world.advance_to(0.1)
    packet = world.sensors.read(0.0)
    assert packet.imu.rows.shape[1] == 7 and 40 <= len(packet.imu) <= 45 and len(packet.range) >= 10
    frame = port.read(0.0)
    assert frame is not None and frame.image.shape == (720, 1200, 3) and 0.03 <= frame.t_arrival_s - frame.t_exposure_s <= 0.04
    assert not hasattr(frame, "truth") and np.isfinite(world.truth().position_ned_m).all()
