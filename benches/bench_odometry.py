"""The estimator's IMU path per odometry model: StateEstimator.on_sensors over 1 s of IMU at
430 Hz (attitude filter, odometry, altitude prediction, prediction history), one core. The
paper's alpha model against ours in the rotor plane (racer/estimation/odometry.py). A table,
not a timed test.

    .venv/bin/python benches/bench_odometry.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from racer.estimation.estimator import StateEstimator
from racer.estimation.odometry import OdometryModel
from racer.geometry import GRAVITY_MPS2
from racer.estimation.params import EstimatorParams

RATE_HZ = 430.0


def imu_second(seed: int) -> np.ndarray:
    """1 s of IMU rows (t, accel xyz, gyro xyz) of a quad leaning and turning."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(RATE_HZ)) / RATE_HZ
    accel = np.column_stack([rng.normal(-3.0, 1.0, t.size), rng.normal(0.0, 1.0, t.size), rng.normal(-1.3 * GRAVITY_MPS2, 1.0, t.size)])
    gyro = np.column_stack([0.5 * np.sin(3 * t), 0.3 * np.cos(2 * t), np.full(t.size, 0.4)])
    return np.column_stack([t, accel, gyro])


def per_sample_us(model: OdometryModel, imu: np.ndarray, repeats: int) -> float:
    params = EstimatorParams.load()
    params = params.model_copy(update={"odometry": params.odometry.model_copy(update={"model": model})})
    times = []
    for _ in range(repeats):
        est = StateEstimator(params, np.zeros(3), 0.0)
        t0 = time.perf_counter()
        est.on_sensors(imu, np.empty((0, 3)))
        times.append((time.perf_counter() - t0) / len(imu) * 1e6)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    imu = imu_second(0)
    print(f"| odometry | IMU sample, median us ({args.repeats} x {len(imu)} samples) | per second at {RATE_HZ:.0f} Hz, ms |")
    print("|---|---|---|")
    for model in (OdometryModel.ALPHA, OdometryModel.ROTOR_PLANE):
        us = per_sample_us(model, imu, args.repeats)
        print(f"| {model.value} | {us:.2f} | {us * RATE_HZ / 1e3:.2f} |")


if __name__ == "__main__":
    main()
