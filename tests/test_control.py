"""Controller units: limits, saturations, anti-windup, pitch-for-altitude, rate commands."""

import math

import numpy as np
import pytest

from racer.control.loops import (
    PitchForAltitudeLoop,
    ThrustLoop,
    TiltCommand,
    attitude_to_rates,
    body_attitude,
    limit_tilt,
    rate_limit,
    velocity_to_tilt,
)
from racer.control.planner import plan
from racer.control.speed import SpeedPolicy
from racer.control.tuning import Attitude, PitchForAltitude, Planner, Speed, Thrust, Velocity, load_tuning
from racer.track import load_track

D = math.radians


def test_velocity_loop_uses_paper_gains():
    t = velocity_to_tilt((10.0, 0.0), (9.0, 1.0), Velocity())
    assert t.pitch_rad == pytest.approx(-(0.009 * 10 + 0.4 * 1.0))
    assert t.roll_rad == pytest.approx(0.4 * -1.0)


def test_pitch_stays_between_minus_45_and_minus_14_deg():
    p = Velocity()
    assert limit_tilt(TiltCommand(D(5), 0), p, True, 0).pitch_rad == pytest.approx(-D(14))
    assert limit_tilt(TiltCommand(-D(80), 0), p, False, 0).pitch_rad == pytest.approx(-D(45))


def test_a_negative_minimum_pitch_down_lets_the_drone_brake_nose_up():
    """The path follower's tuning (min_pitch_down_deg -30) may pitch up to brake; the paper's
    +14 never lets the nose above level, even when pitch-for-altitude gives way."""
    up = TiltCommand(math.radians(20.0), 0.0)
    brake = limit_tilt(up, Velocity(min_pitch_down_deg=-30.0), True, 0.0)
    assert brake.pitch_rad == pytest.approx(math.radians(20.0))
    assert limit_tilt(TiltCommand(math.radians(40.0), 0.0), Velocity(min_pitch_down_deg=-30.0), True, 0.0).pitch_rad == pytest.approx(math.radians(30.0))
    assert limit_tilt(up, Velocity(), True, math.radians(25.0)).pitch_rad == pytest.approx(0.0)  # S.1-S.5: at most level


def test_the_path_following_tuning_refuses_a_risk_band_that_is_no_band():
    from pydantic import ValidationError

    from racer.control.tuning import PathFollowing

    with pytest.raises(ValidationError, match="risk_full_m"):
        PathFollowing(risk_free_m=2.0, risk_full_m=1.0)


def test_coupled_saturation_keeps_ratio_and_bank():
    t = limit_tilt(TiltCommand(-D(40), D(40)), Velocity(), coupled=True, bank_reduction_rad=0.0)
    assert math.hypot(t.pitch_rad, t.roll_rad) == pytest.approx(D(45))
    assert t.pitch_rad == pytest.approx(-t.roll_rad)


def test_separate_limits_allow_42_percent_more_bank():
    t = limit_tilt(TiltCommand(-D(60), D(60)), Velocity(), coupled=False, bank_reduction_rad=0.0)
    assert math.hypot(t.pitch_rad, t.roll_rad) / D(45) == pytest.approx(math.sqrt(2), rel=1e-6)


def test_pitch_for_altitude_pitches_up_and_reduces_bank():
    loop = PitchForAltitudeLoop(PitchForAltitude(time_constant_s=0.0), enabled=True)
    assert loop.reduction_rad(False, 1.0, 0.0, 0.02) == 0.0
    r = loop.reduction_rad(True, 0.5, 0.0, 0.02)
    assert r == pytest.approx(D(30 * 0.5))
    t = limit_tilt(TiltCommand(-D(30), D(40)), Velocity(), True, r)
    assert math.hypot(t.pitch_rad, t.roll_rad) == pytest.approx(D(45) - r)
    forward = limit_tilt(TiltCommand(-D(30), 0.0), Velocity(), True, r)
    assert forward.pitch_rad == pytest.approx(-D(30) + r)
    off = PitchForAltitudeLoop(PitchForAltitude(), enabled=False)
    assert off.reduction_rad(True, 2.0, 0.0, 0.02) == 0.0


def test_attitude_rate_limiter():
    t = rate_limit(TiltCommand(0.0, 0.0), TiltCommand(-1.0, 1.0), D(320), 0.02)
    assert t.pitch_rad == pytest.approx(-D(320) * 0.02)
    assert t.roll_rad == pytest.approx(D(320) * 0.02)


def test_thrust_feedforward_over_cos_bank_and_limits():
    loop = ThrustLoop(Thrust(), hover_throttle_frac=0.67)
    assert loop.step(1.75, 1.75, 0.0, math.cos(D(30)), 0.02) == pytest.approx(0.67 / math.cos(D(30)))
    low = ThrustLoop(Thrust(kp_per_m=1.0), hover_throttle_frac=0.67)
    assert low.step(0.0, 10.0, 0.0, 1.0, 0.02) == pytest.approx(0.15)
    # The altitude error is saturated at 2 m: 5 m and 2 m below give the same P term.
    a = ThrustLoop(Thrust(ki_per_ms=0.0, kp_per_m=0.1), 0.5).step(5.0, 0.0, 0.0, 1.0, 0.02)
    b = ThrustLoop(Thrust(ki_per_ms=0.0, kp_per_m=0.1), 0.5).step(2.0, 0.0, 0.0, 1.0, 0.02)
    assert a == pytest.approx(b)


def test_the_thrust_loop_follows_a_climb_it_is_given_and_feeds_forward_its_acceleration():
    """The D term damps the climb rate's error, not the climb rate: climbing at the rate asked
    for costs nothing extra, while without it the same climb is braked. An upward
    acceleration of g asks for twice the hover throttle, a fall at g for none."""
    p = Thrust(ki_per_ms=0.0)
    on_rate = ThrustLoop(p, 0.5).step(2.0, 2.0, 1.0, 1.0, 0.02, climb_cmd_mps=1.0)
    braked = ThrustLoop(p, 0.5).step(2.0, 2.0, 1.0, 1.0, 0.02)
    assert on_rate == pytest.approx(0.5)
    assert braked == pytest.approx(0.5 - p.kd_per_mps * 1.0)
    assert ThrustLoop(p, 0.4).step(2.0, 2.0, 0.0, 1.0, 0.02, accel_up_mps2=9.80665) == pytest.approx(0.8)
    assert ThrustLoop(p, 0.4).step(2.0, 2.0, 0.0, 1.0, 0.02, accel_up_mps2=-9.80665) == pytest.approx(p.min_throttle_frac)


def test_no_integration_while_thrust_saturated():
    loop = ThrustLoop(Thrust(), hover_throttle_frac=0.67)
    for _ in range(100):
        assert loop.step(10.0, 0.0, 0.0, 0.5, 0.02) == 1.0
    # Only the first step (before saturation was known) integrated.
    assert loop.integral_ms == pytest.approx(2.0 * 0.02)


def test_attitude_to_rates_feedforward_and_bounded_feedback():
    p = Attitude(kp=0.12, max_feedback_radps=4.0, yaw_feedforward=False)
    rates = attitude_to_rates((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), p, math.pi, 0.02)
    assert rates[0] == pytest.approx(0.1 / 0.02)  # pure feed-forward: no error
    big = attitude_to_rates((1.5, 0.0, 0.0), (1.5, 0.0, 0.0), (0.0, 0.0, 0.0), p, math.pi, 0.02)
    assert big[0] == pytest.approx(4.0)  # feedback bounded
    yaw = attitude_to_rates((0.0, 0.0, 3.0), (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), p, math.pi, 0.02)
    assert yaw[2] == pytest.approx(math.pi)  # yaw rate limited to 180 deg/s


def test_body_attitude_turns_tilt_by_camera_yaw():
    roll, pitch, yaw = body_attitude(TiltCommand(-D(20), 0.0), flight_yaw_rad=D(30), camera_yaw_rad=D(30))
    assert yaw == pytest.approx(0.0)
    # Flying 30 deg right of the body axis: forward tilt shows as nose down and right roll.
    assert pitch == pytest.approx(-D(20) * math.cos(D(30)))
    assert roll == pytest.approx(D(20) * math.sin(D(30)))


def test_centreline_target_6_m_before_gate_then_sliding_carrot():
    gate = load_track("demo").gates[0]  # at (12, 0), yaw 0
    far = plan(gate, np.array([-10.0, 3.0, -1.75]), 1.75, Planner(), centerline=True)
    assert far.target_ned_m[:2] == pytest.approx([6.0, 0.0])
    near = plan(gate, np.array([4.0, 0.0, -1.75]), 1.75, Planner(), centerline=True)
    assert near.target_ned_m[:2] == pytest.approx([11.0, 0.0])  # 7 m ahead on the centre-line
    direct = plan(gate, np.array([-10.0, 3.0, -1.75]), 1.75, Planner(), centerline=False)
    assert direct.target_ned_m[:2] == pytest.approx([12.0, 0.0])


def test_risk_aware_speed_modes():
    s = SpeedPolicy(Speed())
    assert s.step(True, 15.0, 3.0, True, 5.0).speed_mps == 7.5
    assert s.step(True, 8.0, 3.0, True, 5.0).speed_mps == 5.5
    assert s.step(True, 7.0, 0.5, True, 5.0).mode == "aligned"
    assert s.step(True, 6.0, 1.0, True, 5.0).mode == "aligned"  # hysteresis keeps it
    assert s.step(True, 1.5, 1.0, False, 6.0).speed_mps == 7.5  # out of sight: at least 7.5
    assert s.step(False, 8.0, 3.0, True, 5.0).mode == "cruise"


def test_shipped_tunings_switch_additions():
    s1, s5 = load_tuning("s1").additions, load_tuning("s5").additions
    assert not any(s1.model_dump().values())
    ours = ("lookahead_speed", "path_following")  # racer's, off in S.5
    assert all(v for k, v in s5.model_dump().items() if k not in ours) and not any(getattr(s5, k) for k in ours)
    assert load_tuning("racer").additions.path_following and load_tuning("s5-lookahead").additions.lookahead_speed


def test_yaw_yields_to_thrust_while_it_saturates():
    from racer.control.controller import RaceController
    from racer.messages import StateSample

    track = load_track("austin")
    # past the take-off, turned away from gate 1 and sinking below the altitude target: the
    # heading loop wants yaw, the thrust loop wants more than full throttle
    q = np.array([math.cos(0.5), 0.0, 0.0, math.sin(0.5)])  # 57 deg of yaw off the podium's
    state = StateSample(2.0, np.array([-2.0, 0.0, -1.2]), np.array([3.0, 0.0, 2.0]), q, np.zeros(3))
    yaw_rates = {}
    for name, yields in (("yields", True), ("classic", False)):
        tun = load_tuning("s5")
        tun = tun.model_copy(update={"additions": tun.additions.model_copy(update={"boost": False, "yaw_yields_to_thrust": yields})})
        ctl = RaceController(track, tun)
        for _ in range(5):
            cmd = ctl.step(state)
        assert ctl.thrust.saturated_high
        yaw_rates[name] = cmd.yaw_rate_radps
    assert abs(yaw_rates["classic"]) > 0.1
    assert yaw_rates["yields"] == pytest.approx(0.2 * yaw_rates["classic"], rel=0.05)


def test_yaw_yields_near_full_throttle_only_below_the_threshold_it_is_given():
    """With yaw_yields_above_throttle_frac below 1 yaw also yields while the throttle is near
    full but not saturated (the racer tuning: from 85 %); at 1 (the paper's tunings) it does not."""
    from racer.control.controller import RaceController
    from racer.messages import StateSample

    track = load_track("austin")
    q = np.array([math.cos(0.5), 0.0, 0.0, math.sin(0.5)])
    # level at the altitude target, banked 45 deg: hover over cos(45) is 95 % throttle, below saturation
    bank = np.array([math.cos(D(22.5)), math.sin(D(22.5)), 0.0, 0.0])
    qb = np.array([q[0] * bank[0], q[0] * bank[1], q[3] * bank[1], q[3] * bank[0]])  # yaw then roll
    state = StateSample(2.0, np.array([-2.0, 0.0, -track.altitude_m]), np.array([3.0, 0.0, 0.0]), qb, np.zeros(3))
    yaw_rates = {}
    for frac in (1.0, 0.85):
        tun = load_tuning("s5")
        tun = tun.model_copy(update={"additions": tun.additions.model_copy(update={"boost": False}),
                                     "heading": tun.heading.model_copy(update={"yaw_yields_above_throttle_frac": frac}),
                                     "takeoff": tun.takeoff.model_copy(update={"level_until_height_m": 0.0})})
        ctl = RaceController(track, tun)
        for _ in range(5):
            cmd = ctl.step(state)
        assert not ctl.thrust.saturated_high and 0.85 <= cmd.throttle_frac < 1.0
        yaw_rates[frac] = cmd.yaw_rate_radps
    assert abs(yaw_rates[1.0]) > 0.1
    assert yaw_rates[0.85] == pytest.approx(0.2 * yaw_rates[1.0], rel=0.05)


def test_close_to_a_gate_the_racer_tuning_turns_the_camera_to_the_gate_after_it():
    """Within no_realign_distance_m of a gate the paper's tuning holds the heading; with
    next_gate_when_close (the racer tuning) the camera turns to the gate after it, here the
    hairpin's next gate, 38 deg aside from here, at the heading loop's acceleration limit."""
    from racer.control.controller import RaceController
    from racer.geometry import wrap_angle
    from racer.messages import StateSample
    from racer.track import track_from_text
    from racer.trackgen import generate

    trk = track_from_text(generate("hairpin", 8, 2000), "hairpin")
    gate, after = trk.gates[2], trk.gates[3]
    normal = gate.world_from_gate[:, 0]
    p = gate.center_ned_m - 1.5 * normal
    to_after = math.atan2(after.center_ned_m[1] - p[1], after.center_ned_m[0] - p[0])
    turned = {}
    for on in (False, True):
        tun = load_tuning("racer")
        tun = tun.model_copy(update={"additions": tun.additions.model_copy(update={"boost": False}),
                                     "heading": tun.heading.model_copy(update={"next_gate_when_close": on})})
        ctl = RaceController(trk, tun)
        ctl.gates.index = 2
        ctl._taking_off = False
        body_yaw = gate.yaw_rad - ctl.camera_yaw_rad  # the camera on the gate
        q = np.array([math.cos(body_yaw / 2), 0.0, 0.0, math.sin(body_yaw / 2)])
        state = StateSample(5.0, p, 5.0 * normal, q, np.zeros(3))
        for _ in range(15):  # 0.3 s
            ctl.step(state)
            flight_yaw = ctl.internals.attitude_cmd_rad[2] + ctl.camera_yaw_rad
        turned[on] = (wrap_angle(flight_yaw - gate.yaw_rad), wrap_angle(to_after - gate.yaw_rad))
    held, (turn, wanted) = turned[False][0], turned[True]
    assert abs(held) < 1e-9
    assert abs(wanted) > D(30)
    # 0.3 s at 360 deg/s^2 from rest: 0.5 a t^2 = 16 deg towards the gate after it
    assert math.copysign(1.0, turn) == math.copysign(1.0, wanted)
    assert D(10) < abs(turn) < D(20)


@pytest.mark.parametrize("rate_hz", [25.0, 200.0, 500.0])
def test_the_controller_flies_at_any_allowed_control_rate(rate_hz, tmp_path):
    """k_p is a rate per 20 ms step: a 200 or 500 Hz loop has the same feedback as 50 Hz (it
    once had 4 or 10 times the gain and hit the first gate)."""
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim

    path = tmp_path / "t.yaml"
    path.write_text(f"name: r{int(rate_hz)}\ncontrol_rate_hz: {rate_hz}\n")
    r = fly_sim(load_track("demo"), load_vehicle(), load_tuning(str(path)), 0)
    assert r.finished, r.summary()


def test_the_heights_tuning_flies_each_gate_at_its_own_height():
    """s5-heights (ours) aims at the height of the gate it flies to; S.5 holds the track's one
    altitude, which on a climb track puts it into the frames."""
    import numpy as np

    from racer.control.controller import RaceController
    from racer.control.tuning import load_tuning
    from racer.messages import StateSample
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.track import track_from_text
    from racer.trackgen import generate

    trk = track_from_text(generate("climb", 6, 2), "climb")
    assert len({round(float(g.center_ned_m[2]), 2) for g in trk.gates}) > 2  # gates at several heights
    state = StateSample(0.0, np.array([0.0, 0.0, -2.0]), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
    for name, z in (("s5-heights", float(trk.gates[0].center_ned_m[2])), ("s5", -trk.altitude_m)):
        c = RaceController(trk, load_tuning(name))
        c.step(state)
        assert c.internals.target_ned_m[2] == pytest.approx(z)
    heights = fly_sim(trk, load_vehicle(), load_tuning("s5-heights"), 0)
    assert heights.finished, heights.end_detail


def test_the_lookahead_cap_slows_for_the_s_turn_into_the_next_gate():
    """The s5-lookahead tuning's cap: over a leg x ahead and y aside, v <= x sqrt(a / 4|y|), and for
    the turn between the gates' directions v^2 <= a x / angle; it lets the drone fly s-curves
    that S.5 crashes on."""
    import math

    import numpy as np

    from racer.control.controller import RaceController
    from racer.control.tuning import load_tuning
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.track import track_from_text
    from racer.trackgen import generate

    trk = track_from_text(generate("s-curve", 8, 1), "s-curve")
    c = RaceController(trk, load_tuning("s5-lookahead"))
    a, b = trk.gates[0], trk.gates[1]
    x, y, _ = a.point_to_gate(b.center_ned_m)
    la = c.tuning.lookahead
    expect = min(x * math.sqrt(la.lateral_accel_mps2 / (4 * abs(y))),
                 math.sqrt(la.lateral_accel_mps2 * x / abs(math.remainder(b.yaw_rad - a.yaw_rad, 2 * math.pi))))
    near = a.center_ned_m - 2.0 * a.normal_ned  # 2 m before gate 1: within the window
    assert c._lookahead_cap_mps(near) == pytest.approx(max(expect, la.min_speed_mps))
    far = a.center_ned_m - 20.0 * a.normal_ned
    assert c._lookahead_cap_mps(far) == math.inf  # outside the window: no cap
    assert not load_tuning("s5").additions.lookahead_speed  # the paper's S.1-S.5 are as they were
    veh = load_vehicle()
    assert not fly_sim(trk, veh, load_tuning("s5"), 0).finished
    assert fly_sim(trk, veh, load_tuning("s5-lookahead"), 0).finished


def test_the_reference_speed_is_the_point_mass_limit_on_a_line_and_a_circle():
    """racer/control/reference.py: from rest along a level line the speed grows at what the
    force leaves after gravity, v^2 = 2 a s; around a level circle of radius r it holds
    v^2 = a r; drag lowers both; and it brakes in time for a turn."""
    import math

    import numpy as np

    from racer.control.reference import PointMass, build_reference, hermite_path, speed_profile

    pm = PointMass(14.0, 0.0, 0.0, 100.0)
    a = math.sqrt(14.0**2 - 9.80665**2)
    line = build_reference(np.zeros(3), np.array([[40.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]), pm, run_out_m=1.0)
    i = line.index(30.0)
    assert line.speed_mps[i] == pytest.approx(math.sqrt(2 * a * line.s_m[i]), rel=1e-3)
    assert line.lap_s == pytest.approx(math.sqrt(2 * 40.0 / a), rel=2e-3)
    r = 6.0
    th = np.linspace(0, 2 * math.pi, 400)
    t = np.column_stack([-np.sin(th), np.cos(th), 0 * th])
    k = np.column_stack([-np.cos(th), -np.sin(th), 0 * th]) / r
    v = speed_profile(t, k, 2 * math.pi * r / 399, pm, v_start_mps=math.sqrt(a * r))
    assert v[200] == pytest.approx(math.sqrt(a * r), rel=1e-6)
    slow = speed_profile(t, k, 2 * math.pi * r / 399, PointMass(14.0, 0.3, 0.02, 100.0), v_start_mps=math.sqrt(a * r))
    assert slow[200] < v[200]
    # a right angle after 30 m: the speed at the turn is its limit, and it is reached by braking
    s, p, t2, k2, knots = hermite_path(np.array([[0, 0, 0], [30, 0, 0], [30, 30, 0.0]]), np.array([[1, 0, 0], [1, 0, 0], [0, 1, 0.0]]), 1.0, 0.05)
    v2 = speed_profile(t2, k2, 0.05, pm)
    w_cap = a / np.maximum(np.linalg.norm(k2, axis=1), 1e-9)
    assert np.all(v2**2 <= w_cap * (1 + 1e-6))
    assert np.all(np.abs(np.diff(v2**2)) <= 2 * 14.0 * 0.05 * 1.01)  # no jump: every change is one the force can make


def test_the_path_follower_pulls_back_onto_the_path_and_slows_when_far_off():
    """racer/control/follow.py: on the path it asks for the reference's speed along it; a metre
    to one side it pulls back towards the path; beyond risk_full_m it slows to align_mps."""
    import numpy as np

    from racer.control.follow import PathFollower, controller_point_mass, track_reference

    trk = load_track("demo")
    tu = load_tuning("racer")
    ref = track_reference(trk, controller_point_mass(tu, 0.67), tu.path.tangent_scale)
    i = ref.index(8.0)
    p, t = ref.p_ned_m[i], ref.tangent_ned[i]
    side = np.array([-t[1], t[0], 0.0]) / np.hypot(t[0], t[1])  # left of the path
    yaw = float(np.arctan2(t[1], t[0]))
    on = PathFollower(ref, tu).step(p, t * 6.0, yaw)
    assert on.mode == "path" and on.off_path_m < 0.05
    assert on.speed_mps == pytest.approx(ref.speed_mps[ref.index(8.0 + 6.0 * tu.path.lookahead_s)], rel=0.05)
    off = PathFollower(ref, tu).step(p + side * 1.0, t * 6.0, yaw)
    assert off.off_path_m == pytest.approx(1.0, abs=0.05)
    assert off.lateral_mps < -0.5  # flight-frame y points right: back to the right, onto the path
    assert off.tilt.roll_rad < on.tilt.roll_rad  # banks right, towards it
    far = PathFollower(ref, tu).step(p + side * (tu.path.risk_full_m + 0.5), t * 6.0, yaw)
    assert far.mode == "risk" and far.speed_mps == pytest.approx(min(tu.speed.align_mps, on.speed_mps), rel=0.05)


def test_with_vertical_feedforward_the_path_follower_asks_for_the_paths_climb_and_its_curve():
    """On a straight climb the follower hands the thrust loop the reference's climb rate
    (speed times the sine of the slope) and the upward part of its speeding up; where the path levels off
    over a crest it asks for a downward one; switched off, both are zero."""
    import numpy as np

    from racer.control.follow import PathFollower
    from racer.control.reference import PointMass, build_reference

    tu = load_tuning("racer")
    on = tu.model_copy(update={"path": tu.path.model_copy(update={"vertical_feedforward": True})})
    slope = math.atan2(5.0, 20.0)
    up = np.array([math.cos(slope), 0.0, -math.sin(slope)])
    ref = build_reference(np.zeros(3), np.array([[20.0, 0.0, -5.0]]), up[None], PointMass(14.0, 0.0, 0.0, 100.0), run_out_m=1.0)
    i = ref.index(10.0)
    cmd = PathFollower(ref, on).step(ref.p_ned_m[i], ref.tangent_ned[i] * 5.0, 0.0)
    assert cmd.climb_mps == pytest.approx(cmd.speed_mps * math.sin(slope), rel=0.02)
    # the straight line has no curvature: what is up is the speeding up along the slope
    ia = ref.index(ref.s_m[i] + 5.0 * math.cos(slope) * tu.path.lookahead_s)
    a_t = (ref.speed_mps[ia + 1] ** 2 - ref.speed_mps[ia] ** 2) / (2 * ref.ds_m)
    assert a_t > 1.0
    assert cmd.accel_up_mps2 == pytest.approx(a_t * math.sin(slope), rel=0.02)
    off = PathFollower(ref, tu).step(ref.p_ned_m[i], ref.tangent_ned[i] * 5.0, 0.0)
    assert (off.climb_mps, off.accel_up_mps2) == (0.0, 0.0)
    crest = build_reference(np.zeros(3), np.array([[15.0, 0.0, -4.0], [30.0, 0.0, -4.0]]), np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
                            PointMass(14.0, 0.0, 0.0, 100.0), run_out_m=1.0)
    j = crest.index(crest.gate_s_m[0] - 2.0)  # arriving at the crest, the climb bending over into level flight
    over = PathFollower(crest, on).step(crest.p_ned_m[j], crest.tangent_ned[j] * 5.0, 0.0)
    assert over.accel_up_mps2 < -0.5


@pytest.mark.parametrize("kind", ["slalom", "hairpin", "climb"])
def test_the_racer_tuning_flies_generated_tracks_the_paper_tuning_crashes_on(kind):
    """The path follower finishes a slalom, a hairpin and a climb on ground truth (seed 0, the
    kinds where the paper's S.5 crashes), each gate at its own height."""
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.track import track_from_text
    from racer.trackgen import generate

    trk = track_from_text(generate(kind, 8, 0), kind)
    veh = load_vehicle()
    r = fly_sim(trk, veh, load_tuning("racer"), 0)
    assert r.finished, r.end_detail
    assert not fly_sim(trk, veh, load_tuning("s5"), 0).finished


def test_the_path_follower_keeps_flying_in_thin_air():
    """At 1500 m the hover throttle is 0.78: the reference still asks for its weight plus a
    share of the sideways acceleration that is left, and the drone finishes demo."""
    from pathlib import Path

    from racer.control.controller import RaceController
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.track import track_from_text

    thin = track_from_text(Path(load_track("demo").source).read_text() + "\ndensity_altitude_m: 1500\n", "thin")
    c = RaceController(thin, load_tuning("racer"))
    assert c.follower.ref.speed_mps.max() > 5.0
    assert fly_sim(thin, load_vehicle(), load_tuning("racer"), 0).finished


def test_a_map_declared_metres_off_caps_the_speed_to_what_a_sideways_correction_allows():
    """Gates that may be E m off: from map_seen_m before a gate the drone must still go E
    sideways, accelerating then braking at map_lateral_accel_mps2 (E = a T^2 / 4); never below
    the alignment speed, and no cap for an exact map. The cap holds in flight."""
    from dataclasses import replace

    from racer.control.controller import RaceController, uncertain_map_speed_mps

    p = Speed()
    assert uncertain_map_speed_mps(p, 0.0) == math.inf
    for e in (0.5, 1.0, 3.0):
        t = 2.0 * math.sqrt(e / p.map_lateral_accel_mps2)
        assert uncertain_map_speed_mps(p, e) == pytest.approx(max(p.align_mps, p.map_seen_m / t))
    assert uncertain_map_speed_mps(p, 3.0) == pytest.approx(8.0 / (2 * math.sqrt(3 / 8)))  # 6.5 m/s
    assert uncertain_map_speed_mps(p, 8.0) == p.align_mps
    # a gate turned by Y moves its approach line map_seen_m sin(Y) sideways there
    assert uncertain_map_speed_mps(p, 0.0, 20.0) == pytest.approx(uncertain_map_speed_mps(p, 8.0 * math.sin(math.radians(20))))  # 6.8 m/s
    assert uncertain_map_speed_mps(p, 0.0, 40.0) == p.align_mps and uncertain_map_speed_mps(p, 3.0, 5.0) == uncertain_map_speed_mps(p, 3.0)
    # the racer tuning's path following plans under the same cap
    racer = load_tuning("racer")
    plans = {e: RaceController(replace(load_track("austin"), gate_yaw_error_deg=e), racer).follower.ref.speed_mps.max() for e in (0.0, 20.0)}
    cap = uncertain_map_speed_mps(racer.speed, 0.0, 20.0)
    assert plans[0.0] > cap + 2.0 and plans[20.0] == pytest.approx(cap)
    trk = load_track("austin")
    tuning = load_tuning("s5")
    exact, declared = RaceController(trk, tuning), RaceController(replace(trk, gate_position_error_m=3.0), tuning)
    g = trk.gates[2]
    from racer.messages import StateSample

    # 5 m before a gate, on its centre-line and at 9 m/s: aligned, so full speed for an exact map
    state = StateSample(0.0, g.center_ned_m - 5.0 * g.normal_ned, 9.0 * g.normal_ned, np.array([math.cos(g.yaw_rad / 2), 0, 0, math.sin(g.yaw_rad / 2)]), np.zeros(3))
    for c in (exact, declared):
        c.gates.index = 2
        c.step(state)
    assert exact.internals.speed_mode == "aligned" and exact.internals.speed_cmd_mps == tuning.speed.full_mps
    assert declared.internals.speed_mode == "map" and declared.internals.speed_cmd_mps == pytest.approx(uncertain_map_speed_mps(p, 3.0))
