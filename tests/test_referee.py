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
