"""The drone's own state estimation in the lockstep loop: the simulated camera's frames go
through the perception pipeline into the estimator together with the IMU and the range finder,
and the controller flies on the estimate.

The vision thread is modelled, not run: when it is free it takes the newest frame that has
arrived (older ones are skipped, as a thread reading the latest frame does), and its result
reaches the estimator `latency_s` later: a configured constant by default, so that the same
seed gives the same flight, or the measured compute time of the pipeline (`latency_s=None`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from racer.camera import CameraSet
from racer.estimation.estimator import StateEstimator
from racer.estimation.params import EstimatorParams
from racer.flight.messages import StateSample
from racer.sim.camera_feed import SimulatedCamera, TimedFrame
from racer.sim.drone import SensorBatch, state_from_row
from racer.sim.scenery import Environment
from racer.track import Track
from racer.vision.pipeline import PerceptionPipeline, PerceptionResult
from racer.vision.runtime import GateNetRuntime

DEFAULT_VISION_LATENCY_S = 0.020  # ours: the lite pipeline's ~5 ms on 2 CPU cores, rounded up towards the paper's 17 ms on the Xavier


@dataclass
class VisionStats:
    frames_taken: int = 0
    frames_skipped: int = 0
    measurements: int = 0
    fixes_buffered: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    compute_ms: list[float] = field(default_factory=list)
    stage_ms: dict[str, list[float]] = field(default_factory=dict)  # per pipeline stage, the frames that ran it

    def to_dict(self) -> dict:
        c = np.asarray(self.compute_ms) if self.compute_ms else np.zeros(1)
        return {"frames_taken": self.frames_taken, "frames_skipped": self.frames_skipped, "measurements": self.measurements,
                "fixes_buffered": self.fixes_buffered, "reasons": dict(sorted(self.reasons.items(), key=lambda kv: -kv[1])),
                "compute_median_ms": float(np.median(c)), "compute_p99_ms": float(np.percentile(c, 99)),
                "stage_median_ms": {k: float(np.median(v)) for k, v in self.stage_ms.items()}}


class OnboardEstimation:
    def __init__(self, track: Track, cameras: CameraSet, side: str, environment: Environment, seed: int, params: EstimatorParams,
                 runtime: GateNetRuntime, latency_s: float | None = DEFAULT_VISION_LATENCY_S) -> None:
        self.track = track
        self.estimator = StateEstimator(params, track.podium_ned_m, track.podium_yaw_rad, seed=seed)
        self.camera = SimulatedCamera(cameras, side, track, environment, seed)
        self.pipeline = PerceptionPipeline(runtime, self.camera.camera)
        self.latency_s = latency_s
        self.stats = VisionStats()
        self._busy_until = -1.0
        self._in_flight: tuple[float, PerceptionResult] | None = None
        self._truth_t = np.zeros(0)
        self._truth = np.zeros((0, 22))
        self._at_rest: list[np.ndarray] | None = None
        self.calibration: dict = {"calibrated": False}

    def begin_rest(self) -> None:
        """The drone stands still on its podium from now until `take_off`."""
        self._at_rest = []

    def take_off(self) -> None:
        if self._at_rest:
            self.calibration = self.estimator.calibrate_at_rest(np.vstack(self._at_rest))
        self._at_rest = None

    def _state_at(self, t_s: float) -> StateSample:
        k = int(np.clip(np.searchsorted(self._truth_t, t_s), 0, len(self._truth_t) - 1))
        return state_from_row(self._truth[k])

    def feed(self, batch: SensorBatch, t_s: float, gate_index: int) -> None:
        """Everything that happened up to t_s: sensors, frames exposed, vision results due."""
        if self._at_rest is not None:
            self._at_rest.append(batch.imu)
        self.estimator.on_sensors(batch.imu, batch.range)
        if len(batch.truth):
            # the renderer needs the true pose at each exposure (simulator side only)
            self._truth = np.vstack([self._truth[-200:], batch.truth])
            self._truth_t = self._truth[:, 0]
            self.camera.expose(t_s, self._state_at)
        self._deliver(t_s)
        arrived = self.camera.due(t_s)
        if arrived and self._busy_until <= t_s and gate_index < len(self.track.gates):
            self.stats.frames_skipped += len(arrived) - 1
            self._start(arrived[-1], max(t_s, arrived[-1].t_arrival_s), gate_index)
            self._deliver(t_s)
        else:
            self.stats.frames_skipped += len(arrived)

    def _start(self, frame: TimedFrame, t_start_s: float, gate_index: int) -> None:
        est = self.estimator.estimate_at(frame.t_exposure_s)
        if est is None:
            s = self.estimator.state()
            est = (s.position_ned_m, s.euler_rad)
        position, attitude = est
        gate = self.track.gates[gate_index]
        image = frame.frame.image
        w0 = time.perf_counter()
        try:
            result = self.pipeline.process(image, frame.t_exposure_s, gate, attitude, position)
        except Exception as exc:  # noqa: BLE001 - the flight goes on without this frame; the reason is counted
            key = f"pipeline error ({exc.__class__.__name__})"
            self.stats.reasons[key] = self.stats.reasons.get(key, 0) + 1
            self.stats.frames_taken += 1
            self._busy_until = t_start_s + (self.latency_s or 0.0)
            return
        compute_s = time.perf_counter() - w0
        self.stats.frames_taken += 1
        self.stats.compute_ms.append(compute_s * 1e3)
        for stage, ms in result.timings_ms.items():
            self.stats.stage_ms.setdefault(stage, []).append(ms)
        key = result.reason.split(":")[0]
        self.stats.reasons[key] = self.stats.reasons.get(key, 0) + 1
        latency = compute_s if self.latency_s is None else self.latency_s
        self._busy_until = t_start_s + latency
        self._in_flight = (self._busy_until, result)

    def _deliver(self, t_s: float) -> None:
        if self._in_flight is not None and self._in_flight[0] <= t_s:
            t_done, result = self._in_flight
            self._in_flight = None
            if result.measurement is not None:
                self.stats.measurements += 1
                self.stats.fixes_buffered += self.estimator.on_gate_measurement(result.measurement, t_done)

    def gate_passed(self, t_s: float) -> None:
        self.estimator.on_gate_passed(t_s)
        self.pipeline.prior.reset(t_s)
        self._in_flight = None  # a fix of the gate just passed is of no use now

    def state(self) -> StateSample:
        return self.estimator.state()
