"""Lockstep simulator speed: simulated seconds per wall-clock second, on one core.

Two rows: the simulator alone (rust/quadsim: 2 kHz physics, 1 kHz rate loop, 430 Hz IMU,
120 Hz range finder, 200 Hz truth samples, commands at 50 Hz from Python), and a whole
closed-loop flight on ground-truth state (controller and referee in Python), with and
without the MCAP log. A table, not a timed test.

    .venv/bin/python benches/bench_sim.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from racer._native import QuadSimulator
from racer.control.tuning import load_tuning
from racer.flight.lockstep import fly_lockstep
from racer.flight.log import McapFlightLog
from racer.sim.vehicle import load_vehicle, native_params
from racer.track import load_track


def bench_simulator(vehicle, sim_seconds: float = 20.0) -> tuple[float, int]:
    sim = QuadSimulator(native_params(vehicle, 1.225), [0.0, 0.0, -50.0], 0.0, 1, on_ground=False)
    hover = vehicle.hover_throttle_frac(1.225)
    t0 = time.perf_counter()
    k = 0
    while k * 0.02 < sim_seconds:
        sim.set_command(0.1, -0.1, 0.05, hover)
        k += 1
        sim.advance_to(k * 0.02)
        sim.drain_imu(), sim.drain_range(), sim.drain_truth()
    wall = time.perf_counter() - t0
    return sim_seconds / wall, sim.physics_steps


def bench_flight(vehicle, track, tuning, log: bool) -> float:
    recorder = None
    with tempfile.TemporaryDirectory() as d:
        if log:
            recorder = McapFlightLog(Path(d) / "bench.mcap")
        t0 = time.perf_counter()
        r = fly_lockstep(track, vehicle, tuning, seed=0, recorder=recorder)
        wall = time.perf_counter() - t0
        if recorder is not None:
            recorder.close(r.summary())
    return r.sim_time_s / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    vehicle, track, tuning = load_vehicle(), load_track("austin"), load_tuning("s5")
    rows = []
    sim = [bench_simulator(vehicle) for _ in range(args.repeats)]
    rows.append(("simulator alone (physics 2 kHz, sensors, rate loop)", [s for s, _ in sim]))
    rows.append(("austin flight, controller + referee, no log", [bench_flight(vehicle, track, tuning, False) for _ in range(args.repeats)]))
    rows.append(("austin flight, controller + referee, MCAP log", [bench_flight(vehicle, track, tuning, True) for _ in range(args.repeats)]))
    print(f"lockstep simulator speed, {args.repeats} runs each (target: 50x real time on one core)")
    print(f"{'what':55s} {'median':>9s} {'min':>9s} {'max':>9s}")
    for name, xs in rows:
        print(f"{name:55s} {statistics.median(xs):8.1f}x {min(xs):8.1f}x {max(xs):8.1f}x")
    print(f"physics steps per simulated second: {sim[0][1] / 20.0:.0f}")


if __name__ == "__main__":
    main()
