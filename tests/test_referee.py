"""The referee: passages through the opening only, in order; collisions end the run."""

import numpy as np

from racer.sim.referee import Referee, RunEnd, distance_to_gate_frame
from racer.track import load_track


def fly_line(track, start, end, n=200, t0=1.0):
    ref = Referee(track)
    ref.airborne = True
    t = np.linspace(t0, t0 + 1.0, n)
    p = np.linspace(start, end, n)
    v = np.tile((np.array(end) - np.array(start)), (n, 1))
    ref.judge(t, p, v)
    return ref


def test_straight_through_the_centre_counts_a_passage():
    tr = load_track("demo")
    ref = fly_line(tr, [8.0, 0.0, -1.75], [16.0, 0.0, -1.75])
    assert [p.gate_name for p in ref.passages] == ["g1"]
    assert ref.passages[0].t_s == 1.5  # crossing at x = 12, halfway
    assert ref.end is None


def test_passing_beside_the_gate_is_a_miss():
    ref = fly_line(load_track("demo"), [8.0, 4.0, -1.75], [16.0, 4.0, -1.75])
    assert ref.end is RunEnd.MISSED_GATE and not ref.passages


def test_hitting_the_frame_is_a_crash():
    ref = fly_line(load_track("demo"), [8.0, 1.4, -1.75], [16.0, 1.4, -1.75])
    assert ref.end is RunEnd.CRASHED_GATE


def test_wrong_direction_is_not_a_passage():
    ref = fly_line(load_track("demo"), [16.0, 0.0, -1.75], [8.0, 0.0, -1.75])
    assert not ref.passages


def test_floor_contact_after_take_off_is_a_crash():
    ref = fly_line(load_track("demo"), [0.0, 0.0, -1.0], [3.0, 0.0, -0.02])
    assert ref.end is RunEnd.CRASHED_FLOOR


def test_frame_distance_is_zero_on_the_bar_and_positive_in_the_opening():
    g = load_track("demo").gates[0]
    inner, outer = g.inner_size_m, g.outer_size_m
    on_bar = g.center_ned_m + np.array([0.0, (inner + outer) / 4, 0.0])
    assert distance_to_gate_frame(g, on_bar[None])[0] == 0.0
    assert abs(distance_to_gate_frame(g, g.center_ned_m[None])[0] - inner / 2) < 1e-9


def _screen_numpy(ref, p, airborne, last_x):
    """The referee's screen as numpy writes it (what rust/referee replaced): the oracle."""
    g, prm = ref._gates, ref.params
    q = g.to_gates(p)
    h = -p[:, 2]
    with np.errstate(invalid="ignore"):
        air = airborne | np.maximum.accumulate(h > ref._podium_height_m + prm.airborne_height_m)
        odd = ~np.isfinite(p).all(axis=1)
        odd |= (air & (h < prm.floor_clearance_m)) | (h < ref._podium_height_m - 0.05)
        odd |= (h > prm.ceiling_m) | (p[:, :2] < ref._lo).any(axis=1) | (p[:, :2] > ref._hi).any(axis=1)
        x = q[:, :, 0]
        near = (np.abs(x) < g.reach_x_m + prm.collision_radius_m).any(axis=1)
        if near.any():
            odd[near] |= g.frame_distance(q[near]).min(axis=1) < prm.collision_radius_m
        x_prev = np.vstack([last_x if last_x is not None else np.full(len(g.centres), np.nan), x[:-1]])
        odd |= ((x_prev < 0.0) & (x >= 0.0)).any(axis=1)
    return q, air, odd


def test_the_native_screen_agrees_with_numpy_on_random_batches_around_every_gate():
    tr = load_track("austin")
    ref = Referee(tr)
    rng = np.random.default_rng(7)
    centres = np.array([gt.center_ned_m for gt in tr.gates])
    odd_seen = 0
    for trial in range(300):
        g = centres[rng.integers(len(centres))]
        n = int(rng.integers(1, 9))
        p = g + rng.normal(0.0, [1.5, 1.5, 1.0], (n, 3)) * rng.choice([0.3, 1.0, 6.0])
        p[rng.random(n) < 0.03] = np.nan
        airborne = bool(rng.random() < 0.7)
        last_x = None if rng.random() < 0.2 else rng.normal(0.0, 0.5, len(centres))
        q, air, odd = ref._screen.screen(np.ascontiguousarray(p), airborne, last_x)
        q0, air0, odd0 = _screen_numpy(ref, p, airborne, last_x)
        np.testing.assert_allclose(q, q0, rtol=0, atol=1e-12)
        assert air.tolist() == air0.tolist() and odd.tolist() == odd0.tolist(), trial
        odd_seen += int(odd.sum())
    assert 100 < odd_seen < 1500  # both kinds of sample were screened


def test_the_native_screen_refuses_a_wrong_shape_with_racer_s_error():
    import pytest

    from racer.errors import RacerError

    ref = Referee(load_track("demo"))
    with pytest.raises(RacerError, match="positions_ned_m must be"):
        ref._screen.screen(np.zeros((3, 2)), True, None)
    with pytest.raises(RacerError, match="last_x_m must have one value a gate"):
        ref._screen.screen(np.zeros((3, 3)), True, np.zeros(9))
