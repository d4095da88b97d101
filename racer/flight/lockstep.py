"""Lockstep flight: the simulator's clock drives the controller at its rate, reproducible from
a seed and as fast as the CPU allows. The controller flies on ground truth or, with an
`OnboardEstimation`, on the drone's own estimate from its IMU, range finder and camera.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from racer.control.controller import RaceController
from racer.control.tuning import Tuning
from racer.flight.messages import RateCommand, StateSample

PREFLIGHT_S = 1.0  # ours: seconds on the podium before take-off when the drone estimates its own state
from racer.sim.drone import POS, SimulatedRacer, T, VEL, state_from_row
from racer.sim.referee import GatePassage, Referee, RunEnd
from racer.sim.vehicle import Vehicle

if TYPE_CHECKING:
    from racer.flight.onboard import OnboardEstimation
from racer.track import Track


@dataclass
class FlightResult:
    track: str
    seed: int
    tuning: str
    end: RunEnd
    end_detail: str
    passages: list[GatePassage]
    gates_total: int
    sim_time_s: float
    wall_time_s: float
    mean_speed_mps: float
    top_speed_mps: float
    path_length_m: float
    state_source: str = "truth"
    takeoff_t_s: float = 0.0
    active_camera: str = "right"
    log: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        return self.end is RunEnd.FINISHED

    @property
    def lap_time_s(self) -> float | None:
        return self.passages[-1].t_s - self.takeoff_t_s if self.finished else None

    def summary(self) -> dict:
        return {
            "track": self.track,
            "seed": self.seed,
            "tuning": self.tuning,
            "finished": self.finished,
            "end": self.end.value,
            "end_detail": self.end_detail,
            "gates_passed": len(self.passages),
            "gates_total": self.gates_total,
            "lap_time_s": self.lap_time_s,
            "mean_speed_mps": self.mean_speed_mps,
            "top_speed_mps": self.top_speed_mps,
            "path_length_m": self.path_length_m,
            "state_source": self.state_source,
            "active_camera": self.active_camera,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "takeoff_t_s": self.takeoff_t_s,
            "gate_times_s": [p.t_s - self.takeoff_t_s for p in self.passages],
            "log": self.log,
            **self.extra,
        }


class FlightRecorder:
    """What the lockstep loop hands to the log; the default records nothing."""

    def sensors(self, imu: np.ndarray, rng: np.ndarray, truth: np.ndarray) -> None: ...
    def control(self, state: StateSample, command, internals) -> None: ...  # noqa: ANN001
    def passage(self, passage: GatePassage) -> None: ...
    def estimate(self, t_s: float, internals: Callable[[], dict]) -> None:
        """`internals()` builds the estimator's record; a recorder that keeps none never calls it."""


def fly_lockstep(
    track: Track,
    vehicle: Vehicle,
    tuning: Tuning,
    seed: int,
    recorder: FlightRecorder | None = None,
    progress: Callable[[float, int], None] | None = None,
    onboard: Callable[[SimulatedRacer, RaceController], OnboardEstimation] | None = None,
    preflight_s: float | None = None,
) -> FlightResult:
    """`onboard(drone, controller)` builds the drone's own estimation; without it the
    controller flies on ground truth. `preflight_s`: how long the drone stands on its podium,
    motors idle, before take-off (the onboard estimation calibrates its gyroscope then; default
    PREFLIGHT_S with onboard estimation, 0 on truth). Lap and gate times count from take-off."""
    recorder = recorder or FlightRecorder()
    wall0 = time.perf_counter()
    drone = SimulatedRacer(vehicle, track, seed)
    controller = RaceController(track, tuning)
    referee = Referee(track)
    dt = controller.dt_s
    tick = 0
    top_speed = 0.0
    path = 0.0
    last_pos = drone.start_ned_m.copy()
    speeds_sum, speeds_n = 0.0, 0
    est = onboard(drone, controller) if onboard is not None else None
    if preflight_s is None:
        preflight_s = 0.0 if est is None else PREFLIGHT_S
    takeoff_tick = int(round(preflight_s / dt))
    takeoff_t_s = takeoff_tick * dt
    if est is not None and takeoff_tick > 0:
        est.begin_rest()
    while tick < takeoff_tick:
        drone.send(RateCommand(tick * dt, 0.0, 0.0, 0.0, 0.0))
        tick += 1
        batch = drone.advance_to(tick * dt)
        recorder.sensors(batch.imu, batch.range, batch.truth)
        if est is not None:
            est.feed(batch, tick * dt, 0)
    if est is not None:
        est.take_off()
    last_pos = drone.truth().position_ned_m.copy()
    state = drone.truth() if est is None else est.state()
    passage_errors: list[float] = []
    end: RunEnd | None = None
    while end is None:
        gate_before = controller.gates.index
        command = controller.step(state)
        if est is not None and controller.gates.index != gate_before:
            est.gate_passed(state.t_s)
        drone.send(command)
        recorder.control(state, command, controller.internals)
        tick += 1
        batch = drone.advance_to(tick * dt)
        recorder.sensors(batch.imu, batch.range, batch.truth)
        if est is not None:
            est.feed(batch, tick * dt, controller.gates.index)
        tr = batch.truth
        n_before = len(referee.passages)
        end = referee.judge(tr[:, T], tr[:, POS], tr[:, VEL])
        for p in referee.passages[n_before:]:
            recorder.passage(p)
        # Speeds over the lap only (up to the last gate or the end of the run).
        lap_end = referee.end_t_s if end is not None else math.inf
        in_lap = tr[:, T] <= lap_end
        if np.any(in_lap):
            sp = np.linalg.norm(tr[in_lap][:, VEL], axis=1)
            top_speed = max(top_speed, float(sp.max()))
            speeds_sum += float(sp.sum())
            speeds_n += int(sp.size)
            pts = np.vstack([last_pos, tr[in_lap][:, POS]])
            path += float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            last_pos = pts[-1]
        if end is None:
            end = referee.timeout(tick * dt - takeoff_t_s)
        truth_now = state_from_row(tr[-1]) if len(tr) else drone.truth()
        state = truth_now if est is None else est.state()
        if est is not None:
            recorder.estimate(tick * dt, est.estimator.internals)
        if est is not None and len(referee.passages) > n_before:
            passage_errors.append(float(np.linalg.norm(state.position_ned_m - truth_now.position_ned_m)))
        if progress is not None and tick % 25 == 0:
            progress(tick * dt, referee.next_gate)
    return FlightResult(
        track=track.name,
        seed=seed,
        tuning=tuning.name,
        end=end,
        end_detail=referee.end_detail,
        passages=list(referee.passages),
        gates_total=len(track.gates),
        sim_time_s=tick * dt,
        takeoff_t_s=takeoff_t_s,
        wall_time_s=time.perf_counter() - wall0,
        mean_speed_mps=speeds_sum / speeds_n if speeds_n else 0.0,
        top_speed_mps=top_speed,
        path_length_m=path,
        active_camera=controller.active_camera,
        state_source="truth" if est is None else "vision",
        extra={} if est is None else {
            "estimate_error_at_gates_m": passage_errors,
            "estimate_error_at_gates_median_m": float(np.median(passage_errors)) if passage_errors else None,
            "vision": est.stats.to_dict(),
            "estimator": est.estimator.internals()["counts"],
            "calibration": est.calibration,
        },
    )
