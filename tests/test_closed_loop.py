"""Closed loop on ground-truth state: the simulated Racer AI races whole tracks."""

import statistics

import pytest

from racer.control.tuning import load_tuning
from racer.simflight import fly_sim
from racer.track import load_track


@pytest.mark.slow
def test_austin_on_truth_finishes_10_of_10_seeds(vehicle):
    track, tuning = load_track("austin"), load_tuning("s5")
    results = [fly_sim(track, vehicle, tuning, seed) for seed in range(10)]
    ends = [r.end.value for r in results]
    assert ends == ["finished"] * 10
    assert all(len(r.passages) == 7 for r in results)
    mean_speed = statistics.mean(r.mean_speed_mps for r in results)
    assert mean_speed > 6.0  # the paper's simulator: 5.4 m/s
    assert all(r.lap_time_s < 14.0 for r in results)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["demo", "washington", "baltimore", "littleton"])
def test_other_tracks_finish_on_truth(vehicle, name):
    track, tuning = load_track(name), load_tuning("s5")
    results = [fly_sim(track, vehicle, tuning, seed) for seed in range(3)]
    assert [r.end.value for r in results] == ["finished"] * 3


def test_passages_are_in_order_and_lap_time_is_the_last(vehicle, demo_track):
    r = fly_sim(demo_track, vehicle, load_tuning("s5"), seed=0)
    assert r.finished
    times = [p.t_s for p in r.passages]
    assert times == sorted(times) and r.lap_time_s == times[-1]
    # Every crossing inside the opening, 0.35 m clear of the frame.
    half = demo_track.gates[0].inner_size_m / 2 - 0.35
    assert all(abs(p.offset_gate_m[0]) < half and abs(p.offset_gate_m[1]) < half for p in r.passages)


def test_same_seed_same_flight(vehicle, demo_track):
    a = fly_sim(demo_track, vehicle, load_tuning("s5"), seed=3)
    b = fly_sim(demo_track, vehicle, load_tuning("s5"), seed=3)
    assert a.summary() | {"wall_time_s": 0} == b.summary() | {"wall_time_s": 0}
