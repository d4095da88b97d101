"""Lockstep simulator speed: simulated seconds per wall-clock second.

Rows: the simulator alone (rust/quadsim: 2 kHz physics, 1 kHz rate loop, 430 Hz IMU, 120 Hz
range finder, 200 Hz truth samples, commands at 50 Hz from Python); a closed-loop flight on
ground-truth state (controller and referee in Python) with and without the MCAP log; the same
on vision (render, GateNet, estimator) with and without the log. A table, not a timed test.

    .venv/bin/python benches/bench_sim.py [--repeats N] [--one-core]

`--one-core` pins the process, and every thread it starts, to one CPU: run both ways to see
what the second CPU gives. On a 2-vCPU cloud machine that varies with the host; where the
two vCPUs share a core's vector units, lockstep vision runs no faster on both than on one,
and its speed is bound by its total work.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from racer._native import QuadSimulator
from racer.control.tuning import load_tuning
from racer.simflight import fly_sim
from racer.flight.log import McapFlightLog
from racer.sim.scenery import environment
from racer.sim.vehicle import load_vehicle, native_params
from racer.vision.runtime import GateNetRuntime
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


def bench_flight(vehicle, track, tuning, log: bool, vision: dict | None = None) -> float:
    """Simulated over wall seconds of one lockstep flight; the log's close (index, summary)
    counts, as it is part of the flight."""
    recorder = None
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        if log:
            recorder = McapFlightLog(Path(d) / "bench.mcap")
        if vision is None:
            r = fly_sim(track, vehicle, tuning, seed=0, log=recorder)
        else:
            r = fly_sim(track, vehicle, tuning, seed=0, state="vision", log=recorder, **vision)
        if recorder is not None:
            recorder.close(r.summary())
        wall = time.perf_counter() - t0
    return r.sim_time_s / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-vision", action="store_true", help="Skip the flights on vision (seconds each).")
    ap.add_argument("--one-core", action="store_true", help="Pin the process, and so every thread it starts, to one CPU.")
    args = ap.parse_args()
    if args.one_core:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # before any thread starts: they inherit it
    vehicle, track, tuning = load_vehicle(), load_track("austin"), load_tuning("s5")
    rows = []
    sim = [bench_simulator(vehicle) for _ in range(args.repeats)]
    rows.append(("simulator alone (physics 2 kHz, sensors, rate loop)", [s for s, _ in sim]))
    rows.append(("austin flight, controller + referee, no log", [bench_flight(vehicle, track, tuning, False) for _ in range(args.repeats)]))
    rows.append(("austin flight, controller + referee, MCAP log", [bench_flight(vehicle, track, tuning, True) for _ in range(args.repeats)]))
    if not args.no_vision:
        vision = {"environment": environment("austin_center"), "runtime": GateNetRuntime()}
        rows.append(("austin on vision (render, GateNet, estimator), no log", [bench_flight(vehicle, track, tuning, False, vision) for _ in range(args.repeats)]))
        rows.append(("austin on vision, full MCAP log (frames as JPEG)", [bench_flight(vehicle, track, tuning, True, vision) for _ in range(args.repeats)]))
    cpus = "one CPU" if args.one_core else f"{len(os.sched_getaffinity(0))} CPUs"
    print(f"lockstep simulator speed on {cpus}, {args.repeats} runs each (targets with the log: 50x on truth, 2x on vision)")
    print(f"{'what':55s} {'median':>9s} {'min':>9s} {'max':>9s}")
    for name, xs in rows:
        print(f"{name:55s} {statistics.median(xs):8.1f}x {min(xs):8.1f}x {max(xs):8.1f}x")
    print(f"physics steps per simulated second: {sim[0][1] / 20.0:.0f}")


if __name__ == "__main__":
    main()
