"""A flight in the embedded simulator: the world built from the **true** track, vehicle and
calibration, the onboard program from the **believed** ones (by default the same), wired
through the ports, run in lockstep or in real time, and judged by the referee.

This is the one place that knows both sides; `racer fly` and the tests call `fly_sim`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from racer.camera import CameraSet, load_camera_set
from racer.control.tuning import Tuning
from racer.estimation.params import EstimatorParams
from racer.flight.failsafe import FailsafeParams
from racer.flight.faults import FaultPlan, FaultyRuntime, wrap_ports
from racer.flight.lockstep import DEFAULT_VISION_LATENCY_S, run_lockstep
from racer.flight.onboard import OnboardProgram, OnboardRecorder
from racer.sim.referee import GatePassage, RunEnd
from racer.sim.scenery import Environment
from racer.sim.vehicle import Vehicle
from racer.sim.process import SimProcess, WorldSpec
from racer.sim.world import SimWorld
from racer.track import Track
from racer.vision.pipeline import PerceptionPipeline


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
    mode: str = "lockstep"
    log: str | None = None
    failsafes: list[dict] = field(default_factory=list)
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
            "mode": self.mode,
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
            "failsafes": self.failsafes,
            "log": self.log,
            **self.extra,
        }


def fly_sim(track: Track, vehicle: Vehicle, tuning: Tuning, seed: int, *, state: str = "truth", believed_track: Track | None = None,
            cameras: CameraSet | None = None, believed_cameras: CameraSet | None = None, params: EstimatorParams | None = None,
            environment: Environment | None = None, runtime=None, vision_latency_s: float | None = DEFAULT_VISION_LATENCY_S,  # noqa: ANN001 - a GateNetRuntime
            faults: FaultPlan | None = None, failsafe: FailsafeParams | None = None, log=None, realtime: bool = False,  # noqa: ANN001 - a FlightLog
            progress: Callable[[float, int], None] | None = None, preflight_s: float | None = None,
            stop: Callable[[], bool] | None = None, mask_px: int = 0) -> FlightResult:
    """Fly `track` (the true one) with the onboard program built from `believed_track`
    (default: the same). `state` 'vision' flies on the onboard estimator with the camera
    pipeline (needs `environment` and `runtime`); 'truth' on the simulator's ground truth.
    `log`: a FlightLog (racer/flight/log.py) or None. `stop()` True ends a real-time flight
    early (Ctrl-C, SIGTERM). `mask_px` erodes (< 0) or dilates GateNet's masks by that many
    pixels (the calibration campaign's study of the paper's Fig. S2)."""
    wall0 = time.perf_counter()
    faults = faults or FaultPlan()
    believed_track = believed_track or track
    on_vision = state == "vision"
    cameras = cameras or (load_camera_set() if on_vision else None)  # a file read and validated: only when a camera flies
    believed_cameras = believed_cameras or cameras
    params = params or _default_params()
    if on_vision and (environment is None or runtime is None):
        raise ValueError("flying on vision needs an environment to render and a GateNet runtime")
    recorder: OnboardRecorder | None = log
    # the program first: it decides which camera to open and when it takes off
    program = OnboardProgram(believed_track, tuning, params, None, None, seed, failsafe, preflight_s,
                             truth_state=None if on_vision else (lambda: world.truth()), recorder=recorder)
    env = environment if on_vision else None
    if realtime:
        world = SimProcess(WorldSpec(track, vehicle, cameras, env, seed, program.takeoff_t_s, (program.camera_name,) if on_vision else ()))
    else:
        world = SimWorld(track, vehicle, cameras, env, seed, takeoff_t_s=program.takeoff_t_s)
    try:
        return _fly(world, program, track, tuning, seed, state, believed_cameras, runtime, faults, log, realtime, vision_latency_s,
                    progress, stop, wall0, mask_px)
    finally:
        world.truth_sink = world.passage_sink = None
        world.close()


def _fly(world, program: OnboardProgram, track: Track, tuning: Tuning, seed: int, state: str, believed_cameras: CameraSet, runtime,  # noqa: ANN001, C901
         faults: FaultPlan, log, realtime: bool, vision_latency_s: float | None, progress, stop, wall0: float, mask_px: int = 0) -> FlightResult:
    on_vision = state == "vision"
    camera_port = None
    if on_vision:
        believed_camera = believed_cameras.camera(program.camera_name)
        rt = FaultyRuntime(runtime, faults) if faults.has("gatenet-nan") else runtime
        program.camera = believed_camera
        program.pipeline = PerceptionPipeline.for_map(rt, believed_camera, program.track, mask_px=mask_px)
        program.monitor.watch_camera = True
        camera_port = world.camera(program.camera_name)
    sensors, camera, link = wrap_ports(world.sensors, camera_port, world.autopilot, faults)

    passage_errors: list[float] = []
    seen = [0]

    def passage(p: GatePassage | dict) -> None:
        if log is not None:
            rec = p if isinstance(p, dict) else p.to_record()
            log.record("/race/gate_passage", rec["t_s"], rec)

    world.passage_sink = passage
    if log is not None:
        world.truth_sink = log.truth

    def passed() -> int:
        return len(world.passages) if realtime else len(world.referee.passages)

    def after_tick(t_s: float) -> None:
        n = passed()
        if on_vision and n > seen[0]:
            est, tru = program.state(), world.truth()
            passage_errors.append(float(np.linalg.norm(est.position_ned_m - tru.position_ned_m)))
        seen[0] = n
        if progress is not None and round(t_s / program.dt_s) % 25 == 0:
            progress(t_s, n)

    sim_t, threads = _run(world, program, sensors, camera, link, log, after_tick, stop, faults, realtime, vision_latency_s)
    if realtime:
        end_value, detail, info = world.end_info or ("stopped", "stopped before the end of the race", {})
        end = RunEnd(end_value) if end_value in RunEnd._value2member_map_ else RunEnd.TIMEOUT
        if end_value not in RunEnd._value2member_map_:
            detail = f"{end_value}: {detail}"
        passages = [GatePassage.from_record(p) for p in (info.get("passages") or world.passages)]
        metrics = (info.get("mean_speed_mps", 0.0), info.get("top_speed_mps", 0.0), info.get("path_length_m", 0.0))
        autopilot_failsafe_s = info.get("autopilot_failsafe_s", 0.0)
    else:
        end, detail = world.end()
        passages = list(world.referee.passages)
        metrics = (world.mean_speed_mps, world.top_speed_mps, world.path_length_m)
        autopilot_failsafe_s = world.autopilot.failsafe_s
    if end is None:
        end, detail = RunEnd.TIMEOUT, "stopped before the end of the race"
    extra: dict = {"faults": [f.to_dict() for f in faults.faults]} if faults else {}
    extra["autopilot_failsafe_s"] = autopilot_failsafe_s
    if realtime:
        extra["threads"] = threads
    if on_vision:
        extra |= {
            "estimate_error_at_gates_m": passage_errors,
            "estimate_error_at_gates_median_m": float(np.median(passage_errors)) if passage_errors else None,
            "vision": program.stats.to_dict(),
            "gate_prior": program.pipeline.prior.counts.to_dict() if program.pipeline is not None else None,
            "estimator": program.estimator.internals()["counts"],
            "calibration": program.calibration,
        }
    return FlightResult(
        track=track.name, seed=seed, tuning=tuning.name, end=end, end_detail=detail, passages=passages,
        gates_total=len(track.gates), sim_time_s=sim_t, wall_time_s=time.perf_counter() - wall0,
        mean_speed_mps=metrics[0], top_speed_mps=metrics[1], path_length_m=metrics[2],
        state_source=state, takeoff_t_s=program.takeoff_t_s, active_camera=program.controller.active_camera,
        mode="realtime" if realtime else "lockstep", failsafes=program.failsafe_summary(), extra=extra,
    )


@cache
def _default_params() -> EstimatorParams:
    return EstimatorParams.load()


def _run(world, program: OnboardProgram, sensors, camera, link, log, after_tick, stop, faults: FaultPlan, realtime: bool,  # noqa: ANN001
         vision_latency_s: float | None) -> tuple[float, dict]:
    if realtime:
        from racer.flight.realtime import run_realtime

        return run_realtime(world, program, sensors, camera, link, log=log, after_tick=after_tick, stop=stop, faults=faults)
    return run_lockstep(world, program, sensors, camera, link, vision_latency_s, faults, after_tick, stop), {}


