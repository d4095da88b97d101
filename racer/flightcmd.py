"""`racer fly`: options resolved in a fixed order (flag, file, default) into one flight, the log
opened with the run's files attached, Ctrl-C and SIGTERM turned into a clean stop.

A stopped or failing flight still closes its log: the summary says how it ended.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from racer.bound import lap_over_bound
from racer.config import resolve
from racer.errors import ConfigError, RacerError


@dataclass(frozen=True)
class FlyOptions:
    track: str = "demo"
    map_track: str | None = None
    seed: int = 0
    tuning: str = "s5"
    vehicle: str = "racer_ai"
    state: str = "vision"
    estimator: str = "racer_ai"
    calibration: str = "racer_ai"
    believed_calibration: str | None = None
    environment: str | None = None
    look: str = "flat"
    model: str | None = None
    vision_latency: str = "0.020"
    realtime: bool = False
    faults: tuple[str, ...] = ()
    log_path: Path | None = None
    no_log: bool = False
    log_frame_scale: float = 1.0


def _latency(text: str) -> float | None:
    if text == "measured":
        return None
    try:
        latency = float(text)
    except ValueError:
        latency = -1.0
    if not 0.0 <= latency <= 1.0:
        raise ConfigError("--vision-latency", "", f"expected seconds in [0, 1] or 'measured', got {text!r}")
    return latency


def default_log_path(track_name: str, seed: int) -> Path:
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in track_name)[:64] or "track"
    path = Path("racer-logs") / f"{safe}-seed{seed}-{stamp}.mcap"
    k = 1
    while path.exists():
        path = path.with_name(f"{safe}-seed{seed}-{stamp}-{k}.mcap")
        k += 1
    return path


stop_signal = [0]  # the signal that stopped the last flight (0: none); the CLI exits 128 + it


def fly_command(o: FlyOptions, say: Callable[[str], None], argv: Sequence[str] = ()) -> dict:
    from racer.camera import load_camera_set
    from racer.control.tuning import load_tuning
    from racer.estimation.params import EstimatorParams
    from racer.flight.faults import TRUTH_FAULTS, FaultPlan, parse_fault
    from racer.flight.log import McapFlightLog
    from racer.sim.scenery import ENVIRONMENTS, environment
    from racer.atmosphere import isa_air_density_kgpm3
    from racer.sim.vehicle import MIN_THRUST_TO_WEIGHT, load_vehicle
    from racer.simflight import fly_sim
    from racer.track import load_track

    stop_signal[0] = 0
    trk = load_track(o.track)
    if o.no_log and o.log_path is not None:
        raise ConfigError("--log", "", "given with --no-log; choose one")
    believed = load_track(o.map_track) if o.map_track is not None else trk
    if len(believed.gates) != len(trk.gates):  # a legitimate experiment (a gate left off the map), but never by accident
        say(f"warning: the map {believed.source} has {len(believed.gates)} gates, the track {len(trk.gates)}: the drone flies the map's, the referee judges the track's")
    veh, tun = load_vehicle(o.vehicle), load_tuning(o.tuning)
    cams = load_camera_set(o.calibration)
    believed_cams = load_camera_set(o.believed_calibration) if o.believed_calibration is not None else cams
    true_px = [(c.width_px, c.height_px) for c in cams.cameras]
    if [(c.width_px, c.height_px) for c in believed_cams.cameras] != true_px:
        raise ConfigError(believed_cams.source, "cameras", f"image sizes {[(c.width_px, c.height_px) for c in believed_cams.cameras]} differ from the true calibration's {true_px}: the drone's own images cannot change size")
    if o.state == "vision":  # the camera the controller will open must be in both calibrations, before anything flies
        from racer.control.planner import choose_camera_sign

        side = "right" if choose_camera_sign(believed, tun.heading.camera) > 0 else "left"
        for cs in (cams, believed_cams):
            if f"{side}_centre" not in [c.name for c in cs.cameras]:
                raise ConfigError(cs.source, "cameras", f"has no {side}_centre camera, which track {believed.name} flies with (have: {', '.join(c.name for c in cs.cameras)})")
    density = isa_air_density_kgpm3(trk.density_altitude_m)
    if veh.hover_throttle_frac(density) > 1 / MIN_THRUST_TO_WEIGHT:
        raise ConfigError(trk.source, "density_altitude_m", f"at {trk.density_altitude_m:.0f} m the air is too thin for {veh.name} to hover with a margin "
                          f"(hover {100 * veh.hover_throttle_frac(density):.0f} % throttle; at most {100 / MIN_THRUST_TO_WEIGHT:.0f} %)")
    params = EstimatorParams.load(o.estimator)
    plan = FaultPlan(tuple(parse_fault(s) for s in o.faults))
    for spec, f in zip(o.faults, plan.faults):
        if f.t_s >= trk.time_limit_s:  # flight-clock seconds, like the time limit: it would never happen
            raise ConfigError("--fault", "", f"{spec[:60]}: at {f.t_s:g} s, not before the track's time limit of {trk.time_limit_s:g} s")
    latency = _latency(o.vision_latency)
    if o.realtime and o.vision_latency != FlyOptions.vision_latency:  # real time has the latency it has
        raise ConfigError("--vision-latency", "", "is for lockstep; in real time the vision's latency is what the machine takes (drop --realtime or the option)")
    if o.state == "truth":
        unused = [name for name, given in (("--environment", o.environment is not None), ("--look", o.look != FlyOptions.look),
                                           ("--believed-calibration", o.believed_calibration is not None),
                                           ("--vision-latency", o.vision_latency != FlyOptions.vision_latency)) if given]
        if unused:
            say(f"warning: {', '.join(unused)} does nothing with --state truth (no camera in the loop)")
        idle = sorted({f.kind for f in plan.faults if f.kind not in TRUTH_FAULTS})
        if idle:  # accepted (a script may fly both states), never silently
            say(f"warning: --fault {', '.join(idle)} does nothing with --state truth (the drone flies on ground truth: no IMU, camera or GateNet in the loop)")
    env = runtime = None
    names = [e.name for e in ENVIRONMENTS]
    if o.environment is not None and o.environment not in names:  # checked on truth too: a typo is never ignored
        raise ConfigError("--environment", "", f"expected one of {', '.join(names)}, got {o.environment[:80]!r}")
    if o.state == "vision":
        from racer.sim.scenery import track_hall
        from racer.vision.runtime import GateNetRuntime

        env_name = o.environment or track_hall(trk.name)
        env = replace(environment(env_name), look=o.look)
        runtime = GateNetRuntime(o.model, yield_cpu=o.realtime)
    elif o.model is not None:  # flying on truth uses no model, but a bad --model is still an error, never ignored
        from racer.vision.runtime import GateNetRuntime

        GateNetRuntime(o.model, threads=1)
    log = None
    if not o.no_log:
        log_path = o.log_path or default_log_path(trk.name, o.seed)
        log = McapFlightLog(log_path, threaded=o.realtime, block_images=not o.realtime, frame_scale=o.log_frame_scale)
        _describe_run(log, o, argv, trk, believed, cams, believed_cams, veh, runtime)

    stopped = threading.Event()
    previous = {}

    def on_signal(signum: int, _frame) -> None:  # noqa: ANN001
        # only a flag: both runners look at it once a tick, so no write is cut half-way
        stopped.set()
        stop_signal[0] = signum

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, on_signal)

    def progress(t_s: float, gates: int) -> None:
        sys.stderr.write(f"\r  t = {t_s:5.1f} s   gates {gates}/{len(trk.gates)}")

    mode = "in real time" if o.realtime else "in lockstep"
    say(f"flying {trk.name} ({len(trk.gates)} gates, {trk.length_m:.0f} m) with {tun.name}, seed {o.seed}, state from {o.state}, {mode}"
        + (f", map {believed.source}" if believed is not trk else ""))
    # which file each name became (racer.config.is_path's rule), so a user sees what flew
    say(f"files: track {trk.source}, tuning {resolve(o.tuning, 'tuning')}, vehicle {veh.source}, estimator {resolve(o.estimator, 'estimators')}, calibration {cams.source}"
        + (f", GateNet {runtime.path} on {runtime.backend}" if runtime is not None else ""))
    summary: dict | None = None
    try:
        result = fly_sim(trk, veh, tun, o.seed, state=o.state, believed_track=believed, cameras=cams, believed_cameras=believed_cams,
                         params=params, environment=env, runtime=runtime, vision_latency_s=latency, faults=plan, log=log,
                         realtime=o.realtime, progress=None if o.realtime else progress, stop=stopped.is_set)
        result.log = str(log.path) if log is not None else None
        summary = result.summary()
        summary["lap_over_bound"] = lap_over_bound(summary["lap_time_s"], trk, veh)  # the physical bound of the true track (racer bound)
        if runtime is not None:  # which GateNet file flew, on what (racer's default differs by backend)
            summary["gatenet"] = {"model": str(runtime.path), "backend": runtime.backend, "threads": runtime.threads}
        if stopped.is_set():
            summary["end"], summary["end_detail"] = "stopped", f"stopped by {signal.Signals(stop_signal[0]).name} before the end of the race"
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if log is not None:
            log.close(summary if summary is not None else {"finished": False, "end": "error"})
    say("")
    return summary


def _describe_run(log, o: FlyOptions, argv: Sequence[str], trk, believed, cams, believed_cams, veh, runtime) -> None:  # noqa: ANN001
    """The run's files as attachments and its settings as metadata: enough to fly it again."""
    files = {"track.yaml": trk.source, "vehicle.yaml": veh.source, "calibration.yaml": cams.source,
             "tuning.yaml": str(resolve(o.tuning, "tuning")), "estimator.yaml": str(resolve(o.estimator, "estimators"))}
    if believed is not trk:
        files["map.yaml"] = believed.source
    if believed_cams is not cams:
        files["believed-calibration.yaml"] = believed_cams.source
    for name, path in files.items():
        try:
            log.attach(name, "application/yaml", Path(path).read_bytes())
        except OSError:
            pass
    meta = {"command": " ".join(argv), "seed": str(o.seed), "state": o.state, "mode": "realtime" if o.realtime else "lockstep",
            "faults": json.dumps(list(o.faults)), "vision_latency": o.vision_latency}
    if runtime is not None:
        meta |= {"model": str(runtime.path), "model_sha256": hashlib.sha256(Path(runtime.path).read_bytes()).hexdigest(), "backend": runtime.backend}
    log.metadata("racer.run", meta)
    log.scene(believed.gates, trk.gates if believed is not trk else None)
