"""The state estimator: MHE-RANSAC (rust/mhe through the binding), its buffers, the attitude,
odometry and altitude filters against analytic cases, and the estimator as a whole."""

import math
from dataclasses import replace

import numpy as np
import pytest

from racer._native import mhe_fit
from racer.errors import EstimationError, ParameterError
from racer.estimation.altitude import AltitudeFilter
from racer.estimation.attitude import ComplementaryFilter, quat_from_accel
from racer.estimation.estimator import StateEstimator, passage_gain
from racer.estimation.mhe import MovingHorizon
from racer.estimation.odometry import Odometry, OdometryModel
from racer.estimation.params import Altitude, Attitude, EstimatorParams, Mhe
from racer.geometry import GRAVITY_MPS2, euler_from_quat
from racer.vision.pnp import GateMeasurement


def outlier_buffer(seed=0, n=180, offset=0.8, velocity=-0.5, outliers=0.3):
    g = np.random.default_rng(seed)
    t = np.sort(g.uniform(-2.0, 0.0, n))
    y = offset + velocity * t + g.normal(0, 0.05, n)
    bad = g.permutation(n)[: int(outliers * n)]
    y[bad] += g.choice([-1, 1], bad.size) * g.uniform(2, 8, bad.size)
    return t, y


# ---- MHE fit (Rust) -----------------------------------------------------------------------

def test_mhe_recovers_offset_and_velocity_with_30_percent_outliers():
    t, y = outlier_buffer()
    fit = mhe_fit(t, y, 0.0, ridge_velocity=1.0, ridge_offset=0.0)
    assert fit["offset"] == pytest.approx(0.8, abs=0.05)
    assert fit["velocity"] == pytest.approx(-0.5, abs=0.06)
    assert fit["inliers"] == pytest.approx(126, abs=3)
    # plain least squares on the same buffer is far off: the outliers matter
    a = np.column_stack([np.ones_like(t), t])
    ls = np.linalg.lstsq(a, y, rcond=None)[0]
    assert abs(ls[0] - 0.8) > 3 * abs(fit["offset"] - 0.8)


def test_mhe_ridge_prefers_small_velocity_with_few_samples():
    t = np.array([-0.04, -0.03, -0.02, -0.01, 0.0])
    y = np.array([0.0, 0.05, 0.0, 0.05, 0.0])
    free = mhe_fit(t, y, 0.0, ridge_velocity=0.0)
    held = mhe_fit(t, y, 0.0)
    assert abs(held["velocity"]) < 0.05 * max(abs(free["velocity"]), 1e-9) + 0.01


def test_mhe_degrades_gracefully_and_never_panics():
    with pytest.raises(EstimationError, match="at least 5"):
        mhe_fit(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(EstimationError):
        mhe_fit(np.zeros(0), np.zeros(0), 0.0)
    t = np.linspace(-1, 0, 20)
    y = np.full(20, 0.3)
    y[[2, 5]] = np.nan
    t[7] = np.inf
    fit = mhe_fit(t, y, 0.0)
    assert fit["rejected_nonfinite"] == 3 and fit["used"] == 17
    assert fit["offset"] == pytest.approx(0.3, abs=0.01) and abs(fit["velocity"]) < 0.01
    same = mhe_fit(np.zeros(10), np.full(10, 2.0), 0.0, ridge_velocity=0.0, ridge_offset=0.0)
    assert same["offset"] == pytest.approx(2.0) and same["velocity"] == 0.0
    with pytest.raises(ParameterError):
        mhe_fit(t, y, 0.0, subset_fraction=0.0, hypothesis_samples=0)
    with pytest.raises(ParameterError):
        mhe_fit(t, y[:5], 0.0)


def test_mhe_paper_subsets_work_below_20_percent_outliers():
    t, y = outlier_buffer(outliers=0.1)
    fit = mhe_fit(t, y, 0.0, hypothesis_samples=0, subset_fraction=0.8, ridge_velocity=1.0, ridge_offset=0.0)
    assert fit["offset"] == pytest.approx(0.8, abs=0.05)


# ---- MHE buffers ----------------------------------------------------------------------------

def test_buffers_hold_at_most_180_samples_and_2_s():
    m = MovingHorizon(Mhe(min_fixes_to_jump=18))
    for k in range(400):
        m.add(k / 100.0, 0.5, -0.2, 0.01)
    assert len(m.buffer) == 180
    m2 = MovingHorizon(Mhe())
    for k in range(100):
        m2.add(k * 0.05, 0.0, 0.0, 0.0)
    assert m2.buffer[-1][0] - m2.buffer[0][0] <= 2.0 + 1e-9
    assert m.active and m.correction["px"].at(m.buffer[-1][0]) == pytest.approx(0.5, abs=0.01)


def test_distance_weights_trust_the_near_fixes_and_zero_turns_them_off():
    """An approach from 12 m to 2 m whose far fixes read 0.4 m off in py: weighted by distance
    the correction follows the near ones; unweighted (the paper's) it takes the mean."""
    def approach(m):
        for k in range(60):
            d = 12.0 - 10.0 * k / 59
            m.add(k * 0.02, 0.0, 0.4 if d > 7.0 else 0.0, 0.0, distance_m=d)
        return m.correction["py"].at(59 * 0.02)
    plain = approach(MovingHorizon(Mhe(min_fixes_to_jump=18, ridge_velocity=1e6, weight_distance_m=0.0)))
    weighted = approach(MovingHorizon(Mhe(min_fixes_to_jump=18, ridge_velocity=1e6, weight_distance_m=3.0)))
    assert plain == pytest.approx(0.4 * 30 / 60, abs=0.05) and abs(weighted) < 0.05
    m = MovingHorizon(Mhe(weight_distance_m=3.0))
    assert m.weight(0.0) == 1.0 and m.weight(3.0) == pytest.approx(0.25) and m.weight(float("nan")) == 1.0
    assert MovingHorizon(Mhe(weight_distance_m=0.0)).weight(10.0) == 1.0 and Mhe().weight_distance_m == 5.0


def test_no_jump_before_enough_fixes_and_reset_clears():
    m = MovingHorizon(Mhe(min_fixes_to_jump=27))
    for k in range(26):
        m.add(k * 0.02, 1.0, 1.0, 0.0)
    assert not m.active and m.correction["px"].at(1.0) == 0.0
    m.add(0.52, 1.0, 1.0, 0.0)
    assert m.active and m.correction["py"].offset == pytest.approx(1.0, abs=0.02)
    assert not m.add(0.54, float("nan"), 0.0, 0.0) and m.counts["nonfinite"] == 1
    m.reset()
    assert not m.buffer and not m.active and m.take_yaw(1.0) == 0.0


def test_after_a_passage_fewer_fixes_make_the_jump():
    """From the podium the solution waits for min_fixes_to_jump; once a gate has been passed
    (reset with passage), for min_fixes_after_passage; a plain reset changes neither."""
    m = MovingHorizon(Mhe(min_fixes_to_jump=8, min_fixes_after_passage=3))

    def fixes(n, t0):
        for k in range(n):
            m.add(t0 + k * 0.02, 2.0, -1.0, 0.0)
    fixes(7, 0.0)
    assert not m.active
    m.reset()
    fixes(7, 1.0)
    assert not m.active and m.min_fixes == 8
    m.reset(passage=True)
    fixes(2, 2.0)
    assert not m.active
    fixes(1, 2.04)
    assert m.active and m.correction["px"].at(2.04) == pytest.approx(2.0, abs=0.1) and m.correction["py"].at(2.04) == pytest.approx(-1.0, abs=0.1)
    m.reset()
    assert m.min_fixes == 3 and Mhe().min_fixes_after_passage == 4


def test_on_an_uncertain_map_the_first_fix_after_a_passage_jumps():
    """A map declared off jumps on min_fixes_after_passage_uncertain_map fixes after a passage
    (the next gate may be seen for a few frames only); an exact map still waits, and from the
    podium both wait for min_fixes_to_jump."""
    params = Mhe(min_fixes_to_jump=8, min_fixes_after_passage=4, min_fixes_after_passage_uncertain_map=1)
    for uncertain, jumps_after in ((True, 1), (False, 4)):
        m = MovingHorizon(params, uncertain_map=uncertain)
        for k in range(7):
            m.add(k * 0.02, 2.0, -1.0, 0.0)
        assert not m.active
        m.reset(passage=True)
        for k in range(jumps_after):
            assert not m.active
            m.add(1.0 + k * 0.02, -4.5, 3.0, 0.0)
        shrink = jumps_after / (jumps_after + params.ridge_offset)  # the offset's ridge, in samples
        assert m.active and m.correction["px"].at(1.0) == pytest.approx(-4.5 * shrink, abs=0.05) and m.correction["py"].at(1.0) == pytest.approx(3.0 * shrink, abs=0.05)
    assert Mhe().min_fixes_after_passage_uncertain_map == 1
    declared = StateEstimator(EstimatorParams(), np.zeros(3), 0.0, gate_position_error_m=5.0)
    assert declared.mhe.uncertain_map and not StateEstimator(EstimatorParams(), np.zeros(3), 0.0).mhe.uncertain_map
    assert StateEstimator(EstimatorParams(), np.zeros(3), 0.0, gate_yaw_error_deg=40.0).mhe.uncertain_map


# ---- attitude, odometry, altitude -----------------------------------------------------------

def test_attitude_from_accel_at_rest_and_gyro_integration():
    roll, pitch = math.radians(10), math.radians(-20)
    # specific force at rest: -g along the world's down, seen in the body
    f = -GRAVITY_MPS2 * np.array([-math.sin(pitch), math.sin(roll) * math.cos(pitch), math.cos(roll) * math.cos(pitch)])
    q = quat_from_accel(f, 0.3)
    r, p, y = euler_from_quat(q)
    assert (r, p, y) == pytest.approx((roll, pitch, 0.3), abs=1e-9)
    filt = ComplementaryFilter(Attitude(accel_gain_per_s=0.0), quat_from_accel(np.array([0, 0, -GRAVITY_MPS2]), 0.0))
    for _ in range(500):
        filt.step(0.002, (0.0, 0.0, -GRAVITY_MPS2), (0.0, 0.0, 0.5))
    assert filt.yaw_rad == pytest.approx(0.5, abs=1e-6)


def test_complementary_filter_pulls_a_wrong_tilt_back_at_rest():
    filt = ComplementaryFilter(Attitude(accel_gain_per_s=2.0), quat_from_accel(np.array([0, 0, -GRAVITY_MPS2]), 0.0))
    filt.rotate_yaw(0.0)
    filt.q = list(quat_from_accel(np.array([GRAVITY_MPS2 * math.sin(0.2), 0, -GRAVITY_MPS2 * math.cos(0.2)]), 0.0))  # 0.2 rad pitch error
    for _ in range(2000):  # 4 s at rest, level
        filt.step(0.002, (0.0, 0.0, -GRAVITY_MPS2), (0.0, 0.0, 0.0))
    _, pitch, _ = euler_from_quat(filt.quat)
    assert abs(pitch) < 0.2 * math.exp(-2.0 * 4) * 3


@pytest.mark.parametrize("model", list(OdometryModel))
def test_odometry_matches_analytic_drag_decay(model):
    # level flight in a world whose drag is exactly linear: every model is exact here
    d = 0.4
    odo = Odometry(model, d, d, 0.85, vx=6.0, vy=-2.0)
    level = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    dt, T = 1e-3, 2.0
    for _ in range(int(T / dt)):
        body_v = (odo.vx, odo.vy)
        odo.step(dt, level, (-d * body_v[0], -d * body_v[1], -GRAVITY_MPS2))
    decay = math.exp(-d * T)
    assert odo.vx == pytest.approx(6.0 * decay, rel=2e-3) and odo.vy == pytest.approx(-2.0 * decay, rel=2e-3)
    assert odo.px == pytest.approx(6.0 * (1 - decay) / d, rel=2e-3)


def test_flat_body_ignores_the_accelerometer_and_inertial_ignores_drag():
    level = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    flat = Odometry(OdometryModel.FLAT_BODY, 0.5, 0.5, 0.85, vx=4.0)
    inertial = Odometry(OdometryModel.INERTIAL, 0.5, 0.5, 0.85, vx=4.0)
    alpha = Odometry(OdometryModel.ALPHA, 0.5, 0.5, 0.85, vx=4.0)
    for o in (flat, inertial, alpha):
        ax, ay, az = o.step(0.01, level, (1.0, 0.0, -GRAVITY_MPS2))  # accelerometer says +1 forward
    assert ax == pytest.approx(0.85 * -2.0 + 0.15 * 1.0)  # the last one, alpha
    assert flat.vx == pytest.approx(4.0 - 0.02) and inertial.vx == pytest.approx(4.0 + 0.01)



def _pitched(theta_rad):
    """Rows of R_W_B for a body pitched by theta about its y axis."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]


def test_a_leaning_quad_whose_drag_acts_in_the_rotor_plane_holds_its_speed_only_in_the_rotor_plane_model():
    # steady level flight leaning 35 deg, the rotor drag -d v_B in the body x-y plane balancing
    # the thrust's horizontal part: the accelerometer reads f_B = R^T (0, 0, -g)
    d, theta = 0.5, math.radians(-35.0)
    r = _pitched(theta)
    v = -GRAVITY_MPS2 * math.tan(theta) / d  # -d (cos(theta) v) = g sin(theta): 13.7 m/s
    accel = (GRAVITY_MPS2 * math.sin(theta), 0.0, -GRAVITY_MPS2 * math.cos(theta))
    assert -d * (r[0][0] * v) == pytest.approx(accel[0])
    rotor = Odometry(OdometryModel.ROTOR_PLANE, d, d, 0.85, vx=v)
    flat = Odometry(OdometryModel.ALPHA, d, d, 0.85, vx=v)
    for _ in range(500):  # 1 s
        rotor.step(0.002, r, accel)
        flat.step(0.002, r, accel)
    assert rotor.vx == pytest.approx(v, abs=1e-9) and rotor.vy == pytest.approx(0.0, abs=1e-12)
    # the flat-body frame's drag is the level body's, too strong by 1/cos^2 at this lean: the
    # estimate loses 1.6 m/s in a second that the drone does not
    assert v - flat.vx > 1.0


def test_the_rotor_plane_model_turns_a_climb_into_the_body_frame():
    # pitched up with a vertical velocity: the body x velocity, and so the drag, holds vz's part
    r = _pitched(math.radians(20.0))
    o = Odometry(OdometryModel.ROTOR_PLANE, 0.5, 0.5, 1.0, vx=5.0)
    ax_level, _, _ = o.step(1e-9, r, (0.0, 0.0, -GRAVITY_MPS2), vz_ned_mps=0.0)
    ax_climb, _, _ = o.step(1e-9, r, (0.0, 0.0, -GRAVITY_MPS2), vz_ned_mps=-3.0)
    vbx = lambda vz: r[0][0] * 5.0 + r[2][0] * vz  # noqa: E731
    assert ax_climb - ax_level == pytest.approx(r[0][0] * -0.5 * (vbx(-3.0) - vbx(0.0)), rel=1e-6)


def test_log_integration_and_the_onboard_odometry_agree_for_every_model():
    from racer.estimation.analysis import FlightData, Lanes, integrate

    rng = np.random.default_rng(3)
    n, dt = 400, 1 / 430
    t = np.arange(n) * dt
    imu = np.column_stack([t, rng.normal(0, 2.0, (n, 2)), rng.normal(-GRAVITY_MPS2, 1.0, n), np.zeros((n, 3))])
    rot = np.array([_pitched(math.radians(-30.0 + 10.0 * math.sin(k / 50))) for k in range(n)])
    data = FlightData("synthetic", None, imu, None, None, None, None, [], np.zeros(3), 0.0)
    v0 = np.array([6.0, -1.0, 0.0])
    for model in OdometryModel:
        lanes = Lanes.of(model, 0.45, 0.55, 0.85)
        logged = integrate(data, rot, lanes, 0.0, np.zeros(3), v0, np.array([t[-1] + dt]))[0, 0]
        o = Odometry(model, 0.45, 0.55, 0.85, vx=6.0, vy=-1.0)
        for k in range(1, n):
            o.step(t[k] - t[k - 1], rot[k].tolist(), imu[k, 1:4].tolist())
        assert logged == pytest.approx([o.px, o.py], abs=1e-9), model


def test_log_attitude_is_calibrated_at_rest_before_the_logged_take_off():
    from racer.estimation.analysis import FlightData, attitude_track

    n_rest, n, dt, bias = 430, 430 * 6, 1 / 430, 0.01
    t = np.arange(n) * dt
    imu = np.column_stack([t, np.zeros((n, 2)), np.full(n, -GRAVITY_MPS2), np.full(n, bias), np.zeros(n), np.zeros(n)])  # level, still, a biased gyro
    params = EstimatorParams.load()
    flight = lambda takeoff: FlightData("synthetic", None, imu, None, None, None, None, [], np.zeros(3), 0.3, takeoff)  # noqa: E731
    tilt = lambda rot: math.degrees(math.acos(min(1.0, rot[-1][2, 2])))  # noqa: E731
    calibrated, uncalibrated = attitude_track(flight(t[n_rest]), params), attitude_track(flight(None), params)
    assert tilt(calibrated) < 1e-6 and tilt(uncalibrated) > 1.0  # the bias rolls the uncalibrated one by degrees in 5 s
    assert math.atan2(calibrated[-1][1, 0], calibrated[-1][0, 0]) == pytest.approx(0.3)

def test_altitude_filter_tracks_range_and_handles_invalid_and_boot_delay():
    alt = AltitudeFilter(Altitude(), height_m=1.0)
    t, dt = 0.0, 1 / 430
    true_h, climb = 1.0, 0.5
    rng = np.random.default_rng(0)
    next_range = 0.0
    for _ in range(int(3.0 / dt)):
        t += dt
        true_h += climb * dt
        alt.predict(dt, rng.normal(0, 0.3))
        if t >= next_range:
            next_range += 1 / 120
            booting = t < 1.5
            alt.update_range(t, true_h + rng.normal(0, 0.025) if not booting else float("nan"), not booting, 1.0)
    assert alt.invalid == pytest.approx(1.5 * 120, abs=2)
    assert alt.updates > 150
    assert alt.h == pytest.approx(true_h, abs=0.05) and alt.v == pytest.approx(climb, abs=0.15)
    # a tilted reading is corrected by the attitude; a reading far off is rejected
    h_before = alt.h
    alt.update_range(t + 0.01, true_h / 0.8, True, 0.8)
    assert alt.h == pytest.approx(h_before, abs=0.05)
    alt.update_range(t + 0.02, true_h + 5.0, True, 1.0)
    assert alt.rejected == 1


# ---- the estimator -------------------------------------------------------------------------

def hover_imu(t0, t1, rate=430.0):
    t = np.arange(t0, t1, 1 / rate)
    rows = np.zeros((t.size, 7))
    rows[:, 0] = t
    rows[:, 3] = -GRAVITY_MPS2
    return rows


def test_estimator_corrects_a_start_offset_from_fixes():
    params = EstimatorParams.load()
    est = StateEstimator(params, np.array([0.0, 0.0, -1.5]), 0.0)
    true_pos = np.array([1.0, -0.6, -1.5])  # the podium is not where the map says
    est.on_sensors(hover_imu(0.0, 0.05), np.zeros((0, 3)))
    g = np.random.default_rng(1)
    t = 0.05
    for k in range(60):
        est.on_sensors(hover_imu(t, t + 1 / 60), np.array([[t, 1.5, 1.0]]))
        t += 1 / 60
        p = true_pos + g.normal(0, 0.05, 3)
        if k % 4 == 0:
            p = p + 4.0  # a wrong gate now and then
        est.on_gate_measurement(GateMeasurement(t - 0.03, 0, p, 0.1, 0.1, 8, 2.0, None), t)
    s = est.state()
    assert s.position_ned_m[:2] == pytest.approx(true_pos[:2], abs=0.1)
    assert est.mhe.active and est.counts["fixes_in"] == 60
    # the yaw seen by vision (0.1 rad) is applied once, at the gate
    est.on_gate_passed(t)
    assert est.state().euler_rad[2] == pytest.approx(0.1, abs=0.02)
    assert not est.mhe.buffer and est.state().position_ned_m[:2] == pytest.approx(true_pos[:2], abs=0.1)
    # fixes of frames before the passage are stale now
    assert not est.on_gate_measurement(GateMeasurement(t - 0.1, 0, true_pos, 0.1, 0.1, 8, 2.0, None), t)


def _passage_after_a_jump(gate_position_error_m, offset=(3.0, -2.0), seconds=1.0, gate_before=False):
    """At rest at the map's origin while fixes of a gate say the drone is `offset` away (the
    believed gate that far off); the corrected position before and after the passage.
    `gate_before`: a passage at the start (before the first one every map bounds its fixes
    by the podium's placement)."""
    params = EstimatorParams.load()
    est = StateEstimator(params, np.array([0.0, 0.0, -1.5]), 0.0, gate_position_error_m=gate_position_error_m)
    est.on_sensors(hover_imu(0.0, 0.05), np.zeros((0, 3)))
    if gate_before:
        est.on_gate_passed(0.05)
    t, seen = 0.05, np.array([offset[0], offset[1], -1.5])
    for _ in range(int(seconds * 60)):
        est.on_sensors(hover_imu(t, t + 1 / 60), np.array([[t, 1.5, 1.0]]))
        t += 1 / 60
        est.on_gate_measurement(GateMeasurement(t - 0.02, 0, seen, 0.0, 0.0, 8, 1.0, None, distance_m=4.0), t)
    before = est.state().position_ned_m[:2].copy()
    est.on_gate_passed(t)
    return params, t, before, est.state().position_ned_m[:2].copy()


def test_a_passage_keeps_of_the_correction_what_the_maps_declared_error_leaves_to_drift():
    """A map declared exact: the passage keeps the whole correction (the paper). Gates declared
    up to 3 m off: it keeps the share a Kalman gain gives the odometry's drift since take-off
    against the map's error (uniform: variance 3^2 / 3), so the next gate is not believed off
    by this one's error too."""
    _, _, before, after = _passage_after_a_jump(0.0, gate_before=True)
    assert before == pytest.approx([3.0, -2.0], abs=0.05) and after == pytest.approx(before, abs=1e-9)
    params, t, before, after = _passage_after_a_jump(3.0)
    assert before == pytest.approx([3.0, -2.0], abs=0.05)
    var = params.mhe.podium_placement_m ** 2 + params.mhe.odometry_drift_m2_per_s * t  # drifting since the first IMU sample, at 0
    k = var / (var + 3.0)
    assert 0.02 < k < 0.2 and after == pytest.approx(k * before, abs=0.01)
    assert passage_gain(0.5, 0.0) == 1.0 and passage_gain(0.5, 3.0) == pytest.approx(0.5 / 3.5)


def test_a_declared_map_error_bounds_where_a_fix_may_put_the_drone():
    """Gates declared up to 3 m off: a fix 8 m from the prediction is another gate seen where
    this one was expected, and is not buffered; 3 m is the map's error. A map declared exact
    (0) bounds its fixes by the podium's placement and the drift alone before the first
    passage, and after it nothing (its corrections are the drift's; the MHE's RANSAC judges)."""
    for declared, passed, near_taken, far_taken in ((3.0, False, True, False), (3.0, True, True, False), (0.0, False, False, False), (0.0, True, True, True)):
        est = StateEstimator(EstimatorParams.load(), np.array([0.0, 0.0, -1.5]), 0.0, gate_position_error_m=declared)
        est.on_sensors(hover_imu(0.0, 0.2), np.zeros((0, 3)))
        if passed:
            est.on_gate_passed(0.2)
            est.on_sensors(hover_imu(0.2, 0.4), np.zeros((0, 3)))
        t = 0.3 if passed else 0.1
        near = GateMeasurement(t, 0, np.array([3.0, -2.9, -1.5]), 0.0, 0.0, 8, 1.0, None, distance_m=12.0)
        far = GateMeasurement(t + 0.02, 0, np.array([-8.0, -0.5, -1.5]), 0.0, 0.0, 8, 1.0, None, distance_m=22.0)
        assert est.on_gate_measurement(near, t + 0.05) is near_taken, (declared, passed)
        assert est.on_gate_measurement(far, t + 0.05) is far_taken, (declared, passed)
        assert est.counts["fixes_implausible"] == (not near_taken) + (not far_taken)


def test_a_declared_gate_yaw_error_bounds_fixes_by_the_turn_about_the_gate():
    """Gates declared turned up to 20 deg: a gate 12 m ahead so turned moves its fixes up to
    2 x 12 x sin(10 deg) = 4.2 m about it; a fix 4 m aside is taken, one 7 m aside (a far gate
    seen where this one was expected) is not. The bound grows with the distance to the gate.
    An exact map, before its first passage, bounds by the podium's placement alone."""
    centre = np.array([12.0, 0.0, -1.5])
    for declared, aside_m, taken in ((20.0, 4.0, True), (20.0, 7.0, False), (40.0, 7.0, True), (0.0, 7.0, False), (0.0, 1.0, True)):
        est = StateEstimator(EstimatorParams.load(), np.array([0.0, 0.0, -1.5]), 0.0, gate_yaw_error_deg=declared)
        est.on_sensors(hover_imu(0.0, 0.2), np.zeros((0, 3)))
        m = GateMeasurement(0.1, 0, np.array([0.0, aside_m, -1.5]), 0.0, 0.0, 8, 1.0, None, distance_m=12.0)
        assert est.on_gate_measurement(m, 0.15, centre) is taken, (declared, aside_m)
        assert est.counts["fixes_implausible"] == (0 if taken else 1)


def _fly_fixes_of_a_turned_gate(params, yaw_rad, seconds=1.0, speed_mps=3.0):
    """Hover at speed along x while fixes at 60 Hz say the heading is `yaw_rad` (a believed
    gate turned against the true one); the heading and the velocity's bearing each IMU batch."""
    est = StateEstimator(params, np.zeros(3), 0.0)
    est.on_sensors(hover_imu(0.0, 0.05), np.zeros((0, 3)))
    est.odometry.vx = speed_mps
    t, seen = 0.05, []
    for _ in range(int(seconds * 60)):
        est.on_sensors(hover_imu(t, t + 1 / 60), np.zeros((0, 3)))
        t += 1 / 60
        s = est.state()
        est.on_gate_measurement(GateMeasurement(t - 0.02, 0, s.position_ned_m.copy(), yaw_rad, yaw_rad, 8, 1.0, None, distance_m=4.0), t)
        seen.append((est.state().euler_rad[2], math.atan2(est.odometry.vy, est.odometry.vx)))
    return est, t, np.array(seen)


def test_the_heading_turns_towards_the_fixes_between_gates_at_a_bounded_rate():
    """A believed gate turned 0.3 rad: the heading follows its fixes before the gate, at most
    `yaw_rate_max_dps`, the velocity turning with it; the passage then adds only what is left,
    never the whole correction again. With the gain at 0 it all waits for the passage (the paper)."""
    base = EstimatorParams.load()
    assert base.mhe.yaw_gain_per_s > 0  # the default turns in flight
    est, t, seen = _fly_fixes_of_a_turned_gate(base, 0.3)
    assert seen[-1, 0] == pytest.approx(0.3, abs=0.02)
    assert seen[-1, 1] == pytest.approx(seen[-1, 0], abs=0.02)  # the velocity turned with the heading
    est.on_gate_passed(t)
    assert est.state().euler_rad[2] == pytest.approx(0.3, abs=0.01)
    assert abs(est.last_yaw_correction_rad) < 0.02 and est.internals()["yaw_applied_rad"] == 0.0
    # a gate with no fixes at all: its passage turns nothing back
    est.on_sensors(hover_imu(t, t + 0.5), np.zeros((0, 3)))
    est.on_gate_passed(t + 0.5)
    assert est.state().euler_rad[2] == pytest.approx(0.3, abs=0.01) and est.last_yaw_correction_rad == 0.0
    # on the podium the heading may turn before take-off; the calibration starts it again
    est, _, _ = _fly_fixes_of_a_turned_gate(base, 0.3, seconds=0.5)
    assert est.internals()["yaw_applied_rad"] > 0.1
    est.calibrate_at_rest(hover_imu(0.0, 0.5))
    assert est.internals()["yaw_applied_rad"] == 0.0 and est.state().euler_rad[2] == pytest.approx(0.0, abs=1e-9)
    slow = base.model_copy(update={"mhe": base.mhe.model_copy(update={"yaw_rate_max_dps": 6.0})})
    _, _, seen = _fly_fixes_of_a_turned_gate(slow, 0.3)
    steps = np.diff(seen[:, 0])
    assert steps.max() <= math.radians(6.0) / 60 * 1.05 + 1e-9  # per 1/60 s batch, at most the limit
    assert seen[-1, 0] == pytest.approx(math.radians(6.0) * (1.0 - 8 / 60), abs=0.02)  # limited from the jump on
    paper = base.model_copy(update={"mhe": base.mhe.model_copy(update={"yaw_gain_per_s": 0.0})})
    est, t, seen = _fly_fixes_of_a_turned_gate(paper, 0.3)
    assert np.abs(seen[:, 0]).max() < 1e-6
    est.on_gate_passed(t)
    assert est.state().euler_rad[2] == pytest.approx(0.3, abs=0.01)


def test_poor_fixes_are_not_buffered():
    est = StateEstimator(EstimatorParams.load(), np.zeros(3), 0.0)
    est.on_sensors(hover_imu(0.0, 0.2), np.zeros((0, 3)))
    assert not est.on_gate_measurement(GateMeasurement(0.1, 0, np.zeros(3), 0.0, 0.0, 4, 500.0, None), 0.15)
    assert est.counts["fixes_poor"] == 1
    # a corner left out does not rescue a fix: it is judged by every corner's residual
    left_out = GateMeasurement(0.12, 0, np.zeros(3), 0.0, 0.0, 6, 3.0, None, dropped_corner=2, residual_all_px=25.0)
    assert not est.on_gate_measurement(left_out, 0.17) and est.counts["fixes_poor"] == 2
    assert est.on_gate_measurement(replace(left_out, residual_all_px=12.0), 0.17) and est.counts["fixes_poor"] == 2
    assert not est.on_gate_measurement(GateMeasurement(5.0, 0, np.zeros(3), 0.0, 0.0, 4, 1.0, None), 5.0)  # no prediction then


def test_calibration_at_rest_takes_the_gyro_bias_and_the_tilt():
    est = StateEstimator(EstimatorParams.load(), np.array([1.0, 2.0, -0.5]), 0.7)
    g = np.random.default_rng(3)
    rows = hover_imu(0.0, 1.0)
    roll = math.radians(2.0)
    rows[:, 1:4] = -GRAVITY_MPS2 * np.array([0.0, math.sin(roll), math.cos(roll)]) + g.normal(0, 0.025, (len(rows), 3))
    rows[:, 4:7] = np.array([0.004, -0.006, 0.002]) + g.normal(0, 0.0036, (len(rows), 3))
    out = est.calibrate_at_rest(rows)
    assert out["calibrated"] and out["gyro_bias_radps"] == pytest.approx([0.004, -0.006, 0.002], abs=5e-4)
    r, p, y = est.state().euler_rad
    assert r == pytest.approx(roll, abs=0.005) and p == pytest.approx(0.0, abs=0.005) and y == pytest.approx(0.7)
    # integrating the biased gyroscope at rest for 5 s now keeps the attitude
    later = hover_imu(1.0, 6.0)
    later[:, 1:4] = rows[0, 1:4]
    later[:, 4:7] = np.array([0.004, -0.006, 0.002])
    est.on_sensors(later, np.zeros((0, 3)))
    assert est.state().euler_rad[2] == pytest.approx(0.7, abs=1e-3)
    assert not est.calibrate_at_rest(rows[:5])["calibrated"]


def test_the_podium_heading_comes_from_fixes_turned_about_their_gate():
    """A distant gate's PnP trades yaw for a turn of the drone about the gate: fixes from the
    podium that are 1.5 m aside with their yaw 8.6 deg off give back the true heading, which
    take-off then uses; too few fixes, or a heading past the limit, keep the map's yaw."""
    from racer.estimation.estimator import podium_heading

    gate = np.array([10.0, 0.0, -1.75])
    true_yaw = math.radians(-3.0)
    fixes = []
    for turn_deg in (8.0, 9.0, 8.6, 7.5):  # each fix turned about the gate by some angle, yaw with it
        a = math.radians(turn_deg)
        c, s_ = math.cos(a), math.sin(a)
        rel = np.array([-10.0, 0.0])
        pos = gate[:2] + np.array([c * rel[0] - s_ * rel[1], s_ * rel[0] + c * rel[1]])
        fixes.append((0.1 * len(fixes), np.array([pos[0], pos[1], -0.1]), true_yaw + a, gate, 10.0))
    assert abs(fixes[0][1][1]) > 1.3  # far aside
    assert podium_heading(np.zeros(2), 0.0, fixes, 10.0) == pytest.approx(true_yaw, abs=1e-9)
    assert podium_heading(np.zeros(2), 0.0, fixes[:2], 10.0) is None  # too few
    assert podium_heading(np.zeros(2), math.radians(20.0), fixes, 10.0) is None  # 23 deg from the map's: not trusted
    est = StateEstimator(EstimatorParams.load(), np.array([0.0, 0.0, -0.1]), 0.0)
    rows = hover_imu(0.0, 1.0)
    rows[:, 1:4] = np.array([0.0, 0.0, -GRAVITY_MPS2])
    rows[:, 4:7] = 0.0
    est.watch_podium()
    est.on_sensors(rows, np.zeros((0, 3)))
    for t, pos, yaw, centre, dist in fixes:  # the fixes reach it on the podium, as the flight delivers them
        assert est.on_gate_measurement(GateMeasurement(0.5 + t, 0, pos, yaw, 0.0, 8, 1.0, None, distance_m=dist), 0.52 + t, centre)
    out = est.calibrate_at_rest(rows)
    assert out["yaw_from_fixes"] and est.state().euler_rad[2] == pytest.approx(true_yaw, abs=1e-6)
    assert np.allclose(est.state().position_ned_m[:2], 0.0)  # the position stays the podium's
    assert len(est.mhe.buffer) == 4 and all(abs(b[2]) < 1e-9 and abs(b[3]) < 1e-9 for b in est.mhe.buffer)  # the fixes, turned, agree with it


def test_far_fixes_are_not_buffered():
    est = StateEstimator(EstimatorParams.load(), np.zeros(3), 0.0)
    est.on_sensors(hover_imu(0.0, 0.2), np.zeros((0, 3)))
    far = GateMeasurement(0.1, 0, np.zeros(3), 0.0, 0.0, 8, 1.0, None, distance_m=45.0)
    near = GateMeasurement(0.1, 0, np.zeros(3), 0.0, 0.0, 8, 1.0, None, distance_m=6.0)
    assert not est.on_gate_measurement(far, 0.15) and est.counts["fixes_far"] == 1
    assert est.on_gate_measurement(near, 0.15)


def test_the_estimator_flies_the_model_its_file_names_with_that_model_drag():
    paper, rotor = EstimatorParams.load(), EstimatorParams.load("racer_ai_rotor_plane")
    a = StateEstimator(paper, np.zeros(3), 0.0).odometry
    b = StateEstimator(rotor, np.zeros(3), 0.0).odometry
    assert a.model is OdometryModel.ALPHA and (a.drag_x_per_s, a.drag_y_per_s) == (paper.odometry.drag_x_per_s, paper.odometry.drag_y_per_s)
    assert b.model is OdometryModel.ROTOR_PLANE and (b.drag_x_per_s, b.drag_y_per_s) == (rotor.odometry.rotor_drag_x_per_s, rotor.odometry.rotor_drag_y_per_s)
    assert rotor.odometry.model_dump(exclude={"model"}) == paper.odometry.model_dump(exclude={"model"})  # the same fitted drags
    assert rotor.model_dump(exclude={"name", "odometry"}) == paper.model_dump(exclude={"name", "odometry"})  # the rest is racer_ai's
