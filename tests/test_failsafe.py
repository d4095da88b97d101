"""Failsafes: each fault, injected, is detected within 0.2 s and answered with its action; the
pure monitor's rules one by one; the safe controller levels a banked drone."""

import math

import numpy as np
import pytest

from racer.control.safe import SafeController
from racer.control.tuning import load_tuning
from racer.flight.failsafe import FailsafeMonitor, FailsafeParams
from racer.flight.faults import FaultPlan, parse_fault
from racer.messages import FailsafeAction, FailsafeKind, LinkStatus, StateSample
from racer.sim.scenery import environment
from racer.sim.vehicle import load_vehicle
from racer.simflight import fly_sim
from racer.track import load_track
from racer.vision.runtime import GateNetRuntime
from tests.conftest import resting_imu


def monitor(**kw) -> FailsafeMonitor:
    return FailsafeMonitor(FailsafeParams(**kw), np.array([-50.0, -50.0]), np.array([50.0, 50.0]), watch_camera=False)


def kinds(events):
    return [(e.kind, e.cleared) for e in events]


def test_given_a_nan_sample_when_judged_then_the_imu_fault_is_immediate_and_clears_after_good_samples():
    m = monitor()
    imu, _ = resting_imu(1.0)
    m.observe_imu(imu[:200])
    assert m.update(float(imu[199, 0])) == []
    bad = imu[200:210].copy()
    bad[:, 4] = np.nan
    ok = m.observe_imu(bad)
    assert not ok.any()
    ev = m.update(float(bad[-1, 0]))
    assert kinds(ev) == [(FailsafeKind.IMU_NONFINITE, False)] and ev[0].action is FailsafeAction.LEVEL_AND_SLOW
    assert ev[0].t_fault_s == pytest.approx(bad[0, 0])
    # 0.1 s of good samples clears it
    m.observe_imu(imu[210:240])
    assert m.update(float(imu[239, 0])) == []
    m.observe_imu(imu[240:300])
    assert kinds(m.update(float(imu[299, 0]))) == [(FailsafeKind.IMU_NONFINITE, True)]
    assert m.action is FailsafeAction.CONTINUE


def test_given_silence_the_imu_is_declared_silent_after_80_ms_and_a_long_fault_lands():
    m = monitor()
    imu, _ = resting_imu(0.5)
    m.observe_imu(imu)
    t_last = float(imu[-1, 0])
    assert m.update(t_last + 0.07) == []
    ev = m.update(t_last + 0.09)
    assert kinds(ev) == [(FailsafeKind.IMU_SILENT, False)] and ev[0].t_fault_s == pytest.approx(t_last)
    ev = m.update(t_last + 1.2)
    assert ev[0].action is FailsafeAction.DESCEND and m.action is FailsafeAction.DESCEND


def test_given_repeated_samples_the_imu_is_stuck_but_a_drone_at_rest_never_is():
    m = monitor()
    imu, _ = resting_imu(20.0, seed=3)  # noise makes even a quantised resting IMU differ sample to sample
    for k in range(0, len(imu), 9):
        m.observe_imu(imu[k:k + 9])
        assert m.update(float(imu[min(k + 8, len(imu) - 1), 0])) == []
    t = float(imu[-1, 0])
    stuck = np.tile(imu[-1], (30, 1))
    stuck[:, 0] = t + np.arange(1, 31) / 430
    ok = m.observe_imu(stuck)
    assert ok[:23].all() and not ok[24:].any()
    ev = m.update(float(stuck[-1, 0]))
    assert kinds(ev) == [(FailsafeKind.IMU_STUCK, False)]
    assert ev[0].t_fault_s == pytest.approx(stuck[0, 0])


def test_a_repeated_frame_is_refused_at_once_and_three_are_a_frozen_camera():
    m = FailsafeMonitor(FailsafeParams(), np.zeros(2) - 50, np.zeros(2) + 50)
    assert m.observe_frame(0.0, b"a") and m.observe_frame(1 / 60, b"b")
    assert not m.observe_frame(2 / 60, b"b")  # no fix from a repeat
    assert m.update(2 / 60) == []  # one repeat is not yet a frozen camera (a static scene's noise may repeat in simulation)
    assert not m.observe_frame(3 / 60, b"b")
    ev = m.update(3 / 60)
    assert (FailsafeKind.CAMERA_FROZEN, False) in kinds(ev) and ev[0].t_fault_s == pytest.approx(1 / 60)
    assert m.observe_frame(4 / 60, b"c")


def test_link_estimate_and_bounds_faults():
    m = monitor()
    imu, _ = resting_imu(0.3)
    m.observe_imu(imu)
    t = float(imu[-1, 0])
    m.observe_link(LinkStatus(t, True, t - 0.05, 10, 0, False))
    assert m.update(t) == []
    m.observe_link(LinkStatus(t, True, t - 0.15, 10, 0, False))
    assert kinds(m.update(t)) == [(FailsafeKind.LINK_LOST, False)]
    q = np.array([1.0, 0, 0, 0])
    m.observe_state(StateSample(t, np.array([np.nan, 0, -1]), np.zeros(3), q, np.zeros(3)))
    assert (FailsafeKind.ESTIMATE_DIVERGED, False) in kinds(m.update(t))
    m.observe_state(StateSample(t, np.array([80.0, 0, -1]), np.zeros(3), q, np.zeros(3)))
    ev = m.update(t)
    assert (FailsafeKind.OUT_OF_BOUNDS, False) in kinds(ev) and (FailsafeKind.ESTIMATE_DIVERGED, True) in kinds(ev)
    assert m.action is FailsafeAction.DESCEND


def test_the_safe_controller_levels_a_banked_drone_and_disarms_when_landed():
    tu = load_tuning("s5")
    sc = SafeController(tu, 0.67)
    roll = math.radians(30)
    q = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    st = StateSample(0.0, np.array([0.0, 0.0, -2.0]), np.array([5.0, 0.0, 0.0]), q, np.zeros(3))
    cmd = sc.step(st, FailsafeAction.LEVEL_AND_SLOW, attitude_known=True)
    assert cmd.roll_rate_radps < -0.5 and cmd.armed and 0.5 < cmd.throttle_frac <= 1.0
    # braking from 5 m/s forward pitches the nose up (positive pitch rate), gently
    assert cmd.pitch_rate_radps > 0
    low = StateSample(0.1, np.array([0.0, 0.0, -0.2]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    assert not sc.step(low, FailsafeAction.DESCEND, attitude_known=True).armed


def test_fault_specs_parse_and_bad_ones_name_the_option():
    f = parse_fault("link-loss@4.5+0.5")
    assert (f.kind, f.t_s, f.duration_s) == ("link-loss", 4.5, 0.5) and f.active(4.9) and not f.active(5.0)
    assert math.isinf(parse_fault("imu-silent@3").duration_s)
    for bad in ("imu-nan", "imu-nan@x", "warp@1", "imu-nan@1+0", "imu-nan@-1"):
        with pytest.raises(Exception, match="--fault"):
            parse_fault(bad)


EXPECTED = {
    "imu-nan": (FailsafeKind.IMU_NONFINITE, FailsafeAction.LEVEL_AND_SLOW),
    "imu-silent": (FailsafeKind.IMU_SILENT, FailsafeAction.LEVEL_AND_SLOW),
    "imu-stuck": (FailsafeKind.IMU_STUCK, FailsafeAction.LEVEL_AND_SLOW),
    "camera-freeze": (FailsafeKind.CAMERA_FROZEN, FailsafeAction.CONTINUE),
    "camera-lost": (FailsafeKind.CAMERA_LOST, FailsafeAction.CONTINUE),
    "link-loss": (FailsafeKind.LINK_LOST, FailsafeAction.LEVEL_AND_SLOW),
    "vision-stall": (FailsafeKind.THREAD_STALLED, FailsafeAction.CONTINUE),
    "gatenet-nan": (FailsafeKind.GATENET_NONFINITE, FailsafeAction.CONTINUE),
}


@pytest.fixture(scope="module")
def runtime():
    return GateNetRuntime()


@pytest.mark.parametrize("kind", sorted(EXPECTED))
def test_each_injected_fault_is_detected_within_200_ms_and_answered(kind, runtime):
    """Lockstep, demo on vision, the fault 2 s after take-off for 0.5 s: detected within 0.2 s
    of simulated time with its action, and the drone still flying a second after it began."""
    t_fault = 3.0
    plan = FaultPlan((parse_fault(f"{kind}@{t_fault}+0.5"),))
    r = fly_sim(load_track("demo"), load_vehicle(), load_tuning("s5"), 1,
                state="vision", environment=environment("warehouse"), runtime=runtime, faults=plan)
    want_kind, want_action = EXPECTED[kind]
    seen = [f for f in r.failsafes if f["kind"] == want_kind.value]
    assert seen, r.failsafes
    f = seen[0]
    assert t_fault - 0.02 <= f["t_detected_s"] <= t_fault + 0.2, f
    assert f["action"] == want_action.value and f["t_cleared_s"] is not None and f["t_cleared_s"] < t_fault + 0.8
    end_t = r.passages[-1].t_s if r.finished else r.sim_time_s
    assert r.finished or end_t > t_fault + 1.0, (r.end, r.end_detail)
    if kind == "camera-freeze":
        assert r.extra["vision"]["frames_rejected"] >= 20  # the frozen image gave no fix
    if kind == "link-loss":
        assert r.extra["autopilot_failsafe_s"] > 0.3  # the autopilot's own failsafe flew the drone meanwhile


def test_a_dead_imu_lands_the_drone_and_stops_the_motors(vehicle, runtime):
    r = fly_sim(load_track("demo"), vehicle, load_tuning("s5"), 1, state="vision", environment=environment("warehouse"), runtime=runtime,
                faults=FaultPlan((parse_fault("imu-silent@1.2"),)))
    f = next(f for f in r.failsafes if f["kind"] == "imu-silent")
    assert f["action"] == "descend" and f["t_detected_s"] < 1.4 and f["t_cleared_s"] is None
    # it came down on the floor slowly, not at race speed: the referee ends the run there
    assert r.end.value == "crashed-floor" and r.sim_time_s > 4.0


def test_a_blind_descent_stops_the_motors_even_when_the_floor_is_never_seen():
    sc = SafeController(load_tuning("s5"), 0.67)
    st = StateSample(0.0, np.array([0.0, 0.0, -1.5]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))  # a frozen estimate
    cmds = [sc.step(st, FailsafeAction.DESCEND, attitude_known=False) for _ in range(50 * 14)]
    assert cmds[0].armed and cmds[0].throttle_frac < 0.67
    assert not cmds[-1].armed and sum(c.armed for c in cmds) == pytest.approx(50 * 12, abs=2)
