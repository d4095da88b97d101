"""The threaded program on the wall clock: it flies the demo track against the simulator in its
own process with sane thread figures; against the fake camera and IMU its failsafes act within
0.2 s of wall time; lockstep and real time run the same components to the same estimate."""

import os
import threading

import numpy as np
import pytest

from racer.camera import load_camera_set
from racer.control.tuning import load_tuning
from racer.estimation.params import EstimatorParams
from racer.flight.faults import FaultPlan, parse_fault, wrap_ports
from racer.flight.lockstep import run_lockstep
from racer.flight.onboard import OnboardProgram
from racer.flight.realtime import run_realtime
from racer.messages import FailsafeKind
from racer.priority import CONTROL_RT_PRIORITY, raise_thread_priority
from racer.sim.scenery import environment
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.pipeline import PerceptionPipeline
from racer.vision.runtime import GateNetRuntime


@pytest.fixture(scope="module")
def runtime():
    return GateNetRuntime()


@pytest.mark.slow
def test_the_threaded_program_flies_demo_in_real_time_against_the_simulator(vehicle, runtime):
    r = fly_sim(load_track("demo"), vehicle, load_tuning("s5"), 0, state="vision", environment=environment("warehouse"), runtime=runtime, realtime=True)
    s = r.summary()
    assert s["mode"] == "realtime" and s["gates_passed"] >= 2, (s["end"], s["end_detail"])
    th = s["threads"]
    assert {"control", "estimator", "sensors", "vision"} <= set(th)
    c = th["control"]
    assert 45 <= c["rate_hz"] <= 51 and 19.0 <= c["period_ms_p50"] <= 21.0 and c["processing_ms_p50"] < 5.0
    assert c["priority"] in (f"rr{CONTROL_RT_PRIORITY}", "unchanged") and "priority" not in th["vision"]
    assert th["vision"]["rate_hz"] > 20 and 2 < th["vision"]["processing_ms_p50"] < 60
    assert th["sensors"]["rate_hz"] > 100 and th["estimator"]["samples"] >= th["sensors"]["samples"] - th["sensors"]["dropped"]
    assert all(isinstance(t["dropped"], int) and t["dropped"] >= 0 for k, t in th.items() if k != "end_to_end")
    e2e = th["end_to_end"]
    assert e2e["fixes"] > 50 and 30 < e2e["exposure_to_command_ms_p50"] < 300
    assert s["wall_time_s"] == pytest.approx(s["sim_time_s"], abs=3.0)


def test_a_thread_that_raises_its_priority_gets_round_robin_or_stays_as_it_was():
    seen = {}

    def body():
        before = os.sched_getscheduler(0)
        seen["got"] = raise_thread_priority()
        seen["before"], seen["after"] = before, os.sched_getscheduler(0)
        seen["param"] = os.sched_getparam(0).sched_priority

    main_policy = os.sched_getscheduler(0)
    t = threading.Thread(target=body)
    t.start()
    t.join()
    if seen["got"] == "unchanged":  # no CAP_SYS_NICE or RLIMIT_RTPRIO here
        assert seen["after"] == seen["before"]
    else:
        assert seen["got"] == f"rr{CONTROL_RT_PRIORITY}" and seen["after"] == os.SCHED_RR and seen["param"] == CONTROL_RT_PRIORITY
    assert os.sched_getscheduler(0) == main_policy  # only the calling thread changed


def _program(track, runtime, pipeline=True):
    cams = load_camera_set()
    cam = cams.camera("right_centre")
    return OnboardProgram(track, load_tuning("s5"), EstimatorParams.load(), cam, PerceptionPipeline(runtime, cam) if pipeline else None, seed=0)


def test_failsafes_act_within_200_ms_of_wall_time_against_the_fake_camera_and_imu(fake_drone, rendered_frames, demo_track, runtime):
    drone = fake_drone(3.2, rendered_frames)
    plan = FaultPlan((parse_fault("imu-nan@1.5+0.3"), parse_fault("camera-freeze@2.2+0.4")))
    program = _program(demo_track, runtime)
    assert program.camera_name == "right_centre"
    sensors, camera, link = wrap_ports(drone.sensors, drone.camera, drone.autopilot, plan)
    _, threads = run_realtime(drone, program, sensors, camera, link, faults=plan, max_s=3.3)
    first = {}
    for ev in program.failsafes:
        first.setdefault(ev.kind, ev)
    imu = first[FailsafeKind.IMU_NONFINITE]
    assert 1.5 <= imu.t_s <= 1.7 and imu.t_fault_s == pytest.approx(1.5, abs=0.01)
    frozen = first[FailsafeKind.CAMERA_FROZEN]
    assert 2.2 <= frozen.t_s <= 2.4
    assert program.stats.frames_rejected >= 5 and threads["vision"]["samples"] > 40
    assert drone.commands[-1].armed is False  # the last command is the disarm


def test_lockstep_and_real_time_run_the_same_components_to_the_same_estimate(fake_drone, demo_track, runtime):
    a, b = fake_drone(2.0, seed=4), fake_drone(2.0, seed=4)
    pa, pb = _program(demo_track, runtime, pipeline=False), _program(demo_track, runtime, pipeline=False)
    run_lockstep(a, pa, a.sensors, None, a.autopilot)
    run_realtime(b, pb, b.sensors, None, b.autopilot, max_s=2.1)
    assert [type(x) for x in (pa.estimator, pa.controller, pa.monitor, pa.safe)] == [type(x) for x in (pb.estimator, pb.controller, pb.monitor, pb.safe)]
    sa, sb = pa.estimator.state(), pb.estimator.state()
    assert pa.estimator.counts["imu"] == pb.estimator.counts["imu"] == len(a.imu_rows)
    assert np.linalg.norm(sa.position_ned_m - sb.position_ned_m) < 0.01
    # the gyroscope calibration takes the samples up to take-off: in real time the last packet may differ
    assert np.allclose(sa.attitude_world_from_body, sb.attitude_world_from_body, atol=1e-4)
