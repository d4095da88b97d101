"""The `racer` command. Each command only hands over to library code; every RacerError ends
as one line on stderr and exit code 2.

Exit codes: 0 done (a flight: finished the track), 2 bad input (a file, a field, an option),
3 a flight that did not finish (crashed, missed a gate, timed out, left the hall), 128 + N a
flight stopped by signal N (its log closed)."""

from __future__ import annotations

import math
import os
import sys
from functools import wraps
from pathlib import Path

import click

from racer.errors import RacerError
from racer.vision.config import CONFIGS

EXIT_BAD_INPUT = 2
EXIT_NOT_FINISHED = 3


def flight_track(log: Path, name: str | None):  # noqa: ANN201 - a Track or None
    """The track a log was flown on: its attached track.yaml, else the shipped track it names."""
    from racer.flight.logread import attachment
    from racer.track import load_track, shipped_tracks, track_from_text

    data = attachment(log, "track.yaml")
    if data is not None:
        return track_from_text(data.decode("utf-8", "replace"), f"{log} (its track.yaml)")
    return load_track(name) if name in shipped_tracks() else None


def _exit_for(exc: BaseException) -> None:
    """Racer's one line and exit code for a bad input or a Ctrl-C (the command's own errors
    and click's), never a traceback."""
    if isinstance(exc, (KeyboardInterrupt, click.exceptions.Abort)):
        click.echo("racer: stopped (Ctrl-C)", err=True)
        sys.exit(128 + 2)
    text = " ".join(exc.format_message().split())[:400] if isinstance(exc, click.ClickException) else str(exc)  # racer's own are bounded where made
    click.echo(f"racer: error: {text}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def _fails_cleanly(fn):  # noqa: ANN001, ANN202
    @wraps(fn)
    def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        try:
            return fn(*args, **kwargs)
        except (RacerError, KeyboardInterrupt) as exc:  # Ctrl-C before a flight's own handler is in place (it answers 128 + N itself)
            _exit_for(exc)
        except OSError as exc:  # a file that cannot be read or written (permissions, a full disk, /dev/full, a closed pipe)
            what = f"{exc.filename}: cannot read or write it" if exc.filename else "cannot write the output"
            try:
                click.echo(f"racer: error: {str(what)[:300]} ({exc.strerror or exc.__class__.__name__})", err=True)
            except OSError:
                pass
            sys.exit(EXIT_BAD_INPUT)

    return wrapper


class _OneLineErrors(click.Group):
    """Click's own usage errors (an unknown option, a value out of its range, an unreadable
    path) as racer's one line and exit code 2, like every other bad input."""

    def main(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        kwargs["standalone_mode"] = False
        try:
            code = super().main(*args, **kwargs)
        except (click.exceptions.Abort, click.ClickException, RacerError) as exc:  # RacerError: an option's own check, before a command's handler
            _exit_for(exc)
        sys.exit(code if isinstance(code, int) else 0)


class _FiniteFloat(click.FloatRange):
    """A FloatRange that also refuses nan and inf (nan passes every comparison)."""

    def convert(self, value, param, ctx):  # noqa: ANN001, ANN201
        v = super().convert(value, param, ctx)
        if not math.isfinite(v):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return v


@click.group(cls=_OneLineErrors, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="racer")
def main() -> None:
    """racer: the autonomous drone-racing AI of the AIRR 2019 winner, with its own simulator."""


@main.command()
@click.option("--track", default="demo", show_default=True, help="Shipped track name (see `racer tracks`) or a track YAML path: the true track the simulator builds.")
@click.option("--map", "map_track", default=None, help="The track the drone believes (a name or YAML path; default: the true track).")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**32 - 1), help="Seed of sensor noise, gusts and the podium placement.")
@click.option("--tuning", default="s5", show_default=True, help="Controller tuning: s1 … s5 (the paper's S.1–S.5), s5-heights, s5-lookahead, racer (ours: a path through every gate, for generated tracks) or a YAML path.")
@click.option("--vehicle", default="racer_ai", show_default=True, help="Vehicle file: shipped name or YAML path.")
@click.option("--state", "state_source", type=click.Choice(["vision", "truth"]), default="vision", show_default=True, help="State the controller flies on: the onboard estimator with the camera pipeline, or ground truth.")
@click.option("--estimator", default="racer_ai", show_default=True, help="Estimator parameters: shipped name or YAML path (see `racer fit-drag`).")
@click.option("--calibration", default="racer_ai", show_default=True, help="True camera calibration (calib/ name or YAML path).")
@click.option("--believed-calibration", default=None, help="The calibration the drone believes (default: the true one).")
@click.option("--environment", "environment_name", default=None, help="Rendered hall for the camera (default: the track's own hall, else warehouse).")
@click.option("--look", default="flat", show_default=True, type=click.Choice(["flat", "real"]),
              help="How the hall is drawn: flat colours, or the real look (AIRR artwork, textures; about 7 ms more a frame).")
@click.option("--model", default=None, help="GateNet ONNX model (default: version 9, models/gatenet-lite-effnet-int8.onnx on the CPU, the float gatenet-lite-effnet.onnx on a GPU; version 4: models/gatenet-lite.onnx).")
@click.option("--vision-latency", default="0.020", show_default=True, help="Lockstep: seconds from frame arrival to the fix reaching the estimator, or 'measured' (wall time; not reproducible).")
@click.option("--realtime", is_flag=True, help="Run the onboard program as threads on the wall clock, the simulator beside it.")
@click.option("--fault", "fault_specs", multiple=True, metavar="KIND@T[+DURATION]", help="Inject a fault at T s for DURATION s (default: to the end); repeatable. Kinds: imu-nan, imu-silent, imu-stuck, camera-freeze, camera-lost, link-loss, vision-stall, gatenet-nan.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="MCAP log to write (default: racer-logs/<track>-seed<N>-<time>.mcap). Never overwritten.")
@click.option("--no-log", is_flag=True, help="Fly without writing a log.")
@click.option("--log-frame-scale", default=1.0, show_default=True, type=_FiniteFloat(0.1, 1.0), help="Log camera frames at this fraction of their size (JPEG work falls with its square).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object on stdout.")
@_fails_cleanly
def fly(track: str, map_track: str | None, seed: int, tuning: str, vehicle: str, state_source: str, estimator: str, calibration: str,
        believed_calibration: str | None, environment_name: str | None, look: str, model: str | None, vision_latency: str, realtime: bool,
        fault_specs: tuple[str, ...], log_path: Path | None, no_log: bool, log_frame_scale: float, as_json: bool) -> None:
    """Fly a track in the embedded simulator and print the result. Exit code 0 when the
    drone finished, 3 when it did not, 2 for bad input, 128 + N when stopped by signal N."""
    from racer.flightcmd import FlyOptions, fly_command, stop_signal

    opts = FlyOptions(track=track, map_track=map_track, seed=seed, tuning=tuning, vehicle=vehicle, state=state_source, estimator=estimator,
                      calibration=calibration, believed_calibration=believed_calibration, environment=environment_name, look=look, model=model,
                      vision_latency=vision_latency, realtime=realtime, faults=fault_specs, log_path=log_path, no_log=no_log,
                      log_frame_scale=log_frame_scale)
    summary = fly_command(opts, lambda line: click.echo(line, err=True), sys.argv)
    if summary.get("end") == "stopped":
        click.echo(f"racer: {summary['end_detail']}; log {summary.get('log') or '(none)'} closed", err=True)
        if as_json:
            echo_json(summary)
        sys.exit(128 + (stop_signal[0] or 15))
    if as_json:
        echo_json(summary)
    else:
        _print_flight(summary)
    if not summary.get("finished"):
        sys.exit(EXIT_NOT_FINISHED)


def echo_json(record: object) -> None:
    from racer.outputs import json_text

    click.echo(json_text(record))


def _print_flight(summary: dict) -> None:
    lap = f"{summary['lap_time_s']:.2f} s" if summary["lap_time_s"] is not None else "-"
    click.echo(f"end:          {summary['end']} ({summary['end_detail']})")
    click.echo(f"gates:        {summary['gates_passed']}/{summary['gates_total']}")
    click.echo(f"lap time:     {lap}")
    click.echo(f"mean speed:   {summary['mean_speed_mps']:.2f} m/s   top {summary['top_speed_mps']:.2f} m/s")
    click.echo(f"camera:       {summary['active_camera']}-centre")
    if summary["state_source"] == "vision":
        errs = summary["estimate_error_at_gates_m"]
        med = summary["estimate_error_at_gates_median_m"]
        click.echo(f"estimate:     position error at the gates median {med:.2f} m ({', '.join(f'{e:.2f}' for e in errs)})" if errs else "estimate:     no gate passed")
        v = summary["vision"]
        click.echo(f"vision:       {v['frames_taken']} frames processed, {v['measurements']} gave a fix, {v['fixes_buffered']} into the MHE; pipeline {v['compute_median_ms']:.1f} ms median")
        if v.get("stage_median_ms"):
            click.echo("              stage medians: " + ", ".join(f"{k} {ms:.3f} ms" for k, ms in v["stage_median_ms"].items()))
    for f in summary["failsafes"]:
        cleared = f"cleared at {f['t_cleared_s']:.2f} s" if f["t_cleared_s"] is not None else "not cleared"
        click.echo(f"failsafe:     {f['kind']} from {f['t_fault_s']:.2f} s, detected at {f['t_detected_s']:.2f} s -> {f['action']} ({f['reason']}; {cleared})")
    for name, t in summary.get("threads", {}).items():
        if name == "end_to_end":
            if t["exposure_to_command_ms_p50"] is not None:
                click.echo(f"latency:      exposure to command {t['exposure_to_command_ms_p50']:.1f} ms median, p99 {t['exposure_to_command_ms_p99']:.1f} ms ({t['fixes']} fixes)")
            continue
        if name == "errors":
            continue
        f = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
        click.echo(f"thread:       {name:10s} {t['rate_hz']:6.1f} Hz, period p50 {f(t['period_ms_p50'])} p99 {f(t['period_ms_p99'])} ms, "
                   f"processing p50 {f(t['processing_ms_p50'])} p99 {f(t['processing_ms_p99'])} ms, dropped {t['dropped']}"
                   + (f", priority {t['priority']}" if t.get("priority") else ""))
    click.echo(f"simulated:    {summary['sim_time_s']:.2f} s in {summary['wall_time_s']:.2f} s wall ({summary['mode']})")
    click.echo(f"log:          {summary['log'] or '(none)'}")


@main.command("fit-drag")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path), callback=lambda c, p, v: _distinct(v))
@click.option("--objective", type=click.Choice(["gates", "truth"]), default="gates", show_default=True, help="Match the integrated path to the gate positions at each passage (as the paper did), or to ground truth over 1.8 s windows.")
@click.option("--track", default=None, help="Track of the logs, when they do not name a shipped one.")
@click.option("--estimator", default="racer_ai", show_default=True, help="Estimator parameters to start from (shipped name or YAML path).")
@click.option("--model", "model_name", type=click.Choice(["rotor_plane", "alpha"]), default=None,
              help="The odometry whose drag to fit: ours in the rotor plane, or the paper's flat-body one (default: the one the estimator flies on).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Write the estimator parameters with the fitted drag here (never overwritten).")
@click.option("--json", "as_json", is_flag=True, help="Print the fit as one JSON object.")
@_fails_cleanly
def fit_drag_cmd(logs: tuple[Path, ...], objective: str, track: str | None, estimator: str, model_name: str | None, out: Path | None, as_json: bool) -> None:
    """Fit the linear drag d_x, d_y of the odometry from flight logs."""
    import yaml

    from racer.errors import ConfigError
    from racer.estimation.analysis import fit_drag, read_flight
    from racer.estimation.odometry import OdometryModel
    from racer.estimation.params import EstimatorParams
    from racer.outputs import new_file
    from racer.track import load_track, same_gates

    params = EstimatorParams.load(estimator)
    flights = [read_flight(p) for p in logs]
    tracks = {}
    given = load_track(track) if track else None
    for p, f in zip(logs, flights):
        trk = given or flight_track(p, f.track_name)
        if given is not None and (own := flight_track(p, None)) is not None and not same_gates(given, own):
            raise ConfigError(str(p), "", f"was flown on track {own.name} ({len(own.gates)} gates), not the --track given ({given.name}, {len(given.gates)} gates)")
        if trk is not None:
            f.track_name = f"{trk.name}@{p}"
            tracks[f.track_name] = trk
    model = OdometryModel(model_name) if model_name else params.odometry.model
    if model is OdometryModel.INERTIAL:
        raise RacerError(f"{estimator}: odometry.model is inertial, which has no drag to fit; give --model rotor_plane or --model alpha")
    fit = fit_drag(flights, params, tracks, objective, model=model)
    result = fit.to_dict() | {"logs": [str(p) for p in logs]}
    if out is not None:
        new_file(out, command="fit-drag")
        fields = ("rotor_drag_x_per_s", "rotor_drag_y_per_s") if model is OdometryModel.ROTOR_PLANE else ("drag_x_per_s", "drag_y_per_s")
        new = params.model_copy(update={"odometry": params.odometry.model_copy(update={fields[0]: round(fit.drag_x_per_s, 4), fields[1]: round(fit.drag_y_per_s, 4)})})
        body = new.model_dump(mode="json")
        out.write_text(f"# racer fit-drag ({objective}) on {len(logs)} log(s): {', '.join(p.name for p in logs)}\n" + yaml.safe_dump(body, sort_keys=False))
        result["out"] = str(out)
    if as_json:
        echo_json(result)
        return
    click.echo(f"{model.value}: d_x = {fit.drag_x_per_s:.3f} 1/s, d_y = {fit.drag_y_per_s:.3f} 1/s  (objective {objective}, rms error {fit.rms_error_m:.2f} m over {fit.samples} passages)")
    if out is not None:
        click.echo(f"wrote {out}")


@main.command("odometry")
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path), callback=lambda c, p, v: _distinct(v))
@click.option("--estimator", default="racer_ai", show_default=True, help="Estimator parameters (drag, alpha): shipped name or YAML path.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Write the comparison as a PNG here.")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as one JSON object.")
@_fails_cleanly
def odometry_cmd(logs: tuple[Path, ...], estimator: str, plot: Path | None, as_json: bool) -> None:
    """Compare inertial, flat-body, alpha and rotor-plane odometry on flight logs (the paper's Fig. 3)."""
    from racer.estimation.analysis import MODELS, compare_odometry, plot_odometry, read_flight
    from racer.estimation.params import EstimatorParams

    report = compare_odometry([read_flight(p) for p in logs], EstimatorParams.load(estimator))
    if plot is not None:
        from racer.outputs import new_file

        if plot.suffix.lower() != ".png":
            raise RacerError(f"{plot}: --plot writes a PNG; give a path ending in .png")
        plot_odometry(report, new_file(plot, command="odometry"))
        report["plot"] = str(plot)
    if as_json:
        echo_json(report)
        return
    click.echo(f"odometry on {report['flights']} flight(s): flat-body drag d_x {report['drag_x_per_s']:.3f}, d_y {report['drag_y_per_s']:.3f} 1/s; rotor-plane drag "
               f"d_x {report['rotor_drag_x_per_s']:.3f}, d_y {report['rotor_drag_y_per_s']:.3f} 1/s; alpha {report['alpha']:.2f}")
    click.echo(f"{'model':11s} {'after ' + str(report['window_s']) + ' s (m)':>22s} {'podium to gate (m)':>22s}")
    click.echo(f"{'':11s} {'mean':>8s} {'median':>7s} {'max':>6s} {'mean':>8s} {'median':>7s} {'max':>6s}")
    for m in (m.value for m in MODELS):
        w, a = report["window_error"][m], report["accumulated_error"][m]
        f = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
        click.echo(f"{m:11s} {f(w['mean_m']):>8s} {f(w['median_m']):>7s} {f(w['max_m']):>6s} {f(a['mean_m']):>8s} {f(a['median_m']):>7s} {f(a['max_m']):>6s}")
    lo, la = report["alpha_longitudinal"], report["alpha_lateral"]
    if lo["n"]:
        click.echo(f"alpha after {report['window_s']} s: longitudinal {lo['mean_m']:.2f} m, lateral {la['mean_m']:.2f} m (mean of {lo['n']} windows)")
    if plot is not None:
        click.echo(f"plot: {plot}")


@main.command()
@_fails_cleanly
def tracks() -> None:
    """List the shipped tracks."""
    from racer.track import load_track, shipped_tracks

    for name in shipped_tracks():
        t = load_track(name)
        click.echo(f"{name:12s} {len(t.gates)} gates  {t.length_m:5.1f} m  {t.description}")


@main.group("track")
def track_group() -> None:
    """Make race tracks."""


@track_group.command("generate")
@click.option("--kind", required=True, type=click.Choice(["slalom", "hairpin", "s-curve", "climb", "random"]), help="What the track is like.")
@click.option("--gates", default=8, show_default=True, type=click.IntRange(min=2, max=40), help="Number of gates.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**32 - 1), help="The same seed gives the same track.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Track YAML to write (never overwritten; default: stdout).")
@_fails_cleanly
def track_generate(kind: str, gates: int, seed: int, out_path: Path | None) -> None:
    """Write a generated track: gates 6-15 m apart, up to 120 deg between consecutive gates,
    each next gate in view through the last, heights within 1.5 m of the one before."""
    from racer.outputs import new_file
    from racer.track import track_from_text
    from racer.trackgen import generate

    text = generate(kind, gates, seed)
    trk = track_from_text(text, f"generated {kind}")  # checked as any track file is
    if out_path is None:
        click.echo(text, nl=False)
        return
    new_file(out_path, command="racer track generate")
    with open(out_path, "x", encoding="utf-8") as f:
        f.write(text)
    click.echo(f"{out_path}: {trk.name}, {len(trk.gates)} gates, {trk.length_m:.1f} m", err=True)


@main.command("report")
@click.argument("log_path", metavar="LOG", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None, help="Folder for index.html and its plots (default: LOG's name with -report).")
@_fails_cleanly
def report(log_path: Path, out_dir: Path | None) -> None:
    """A flight's report from its log: an HTML page with plots (top view, speed, states,
    threads, perception, failsafes); a crashed or killed flight's too."""
    from racer.report import make_report

    if not log_path.exists():
        raise RacerError(f"{log_path}: no such log")
    page = make_report(log_path, out_dir or log_path.with_name(log_path.stem + "-report"))
    click.echo(str(page))


@main.command("bound")
@click.option("--track", default="austin", show_default=True, help="Shipped track name or a track YAML path.")
@click.option("--vehicle", default="racer_ai", show_default=True, help="Vehicle file: shipped name or YAML path.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: lap_s, path_m, top_speed_mps, crossings_ned_m, floor_s, floor_path_m, accel_horizontal_mps2.")
@_fails_cleanly
def bound(track: str, vehicle: str, as_json: bool) -> None:
    """A reference lap for the vehicle's physical limits: a point mass at the motors' full
    thrust with the least drag, along the fastest smooth path found through the openings,
    turning charged (lap_s, what `racer fly` divides lap_over_bound by); and below it the
    shortest polyline, turning free (floor_s). racer/bound.py says what they assume."""
    from racer.bound import lap_bound
    from racer.outputs import json_text
    from racer.sim.vehicle import load_vehicle
    from racer.track import load_track

    trk, veh = load_track(track), load_vehicle(vehicle)
    b = lap_bound(trk, veh)
    if as_json:
        click.echo(json_text({"track": trk.name, "vehicle": veh.name, **b.to_dict()}))
    else:
        click.echo(f"{trk.name} with {veh.name}: bound {b.lap_s:.2f} s (a {b.path_m:.1f} m path, top speed {b.top_speed_mps:.1f} m/s); "
                   f"floor {b.floor_s:.2f} s (the shortest path, {b.floor_path_m:.1f} m, turning free; {b.accel_horizontal_mps2:.1f} m/s^2 level)")


@main.group()
def log() -> None:
    """Inspect flight logs."""


@log.command("info")
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print as one JSON object.")
@_fails_cleanly
def log_info_cmd(path: Path, as_json: bool) -> None:
    """Topics, message counts and duration of a flight log."""
    from racer.flight.logread import log_info

    info = log_info(path)
    if as_json:
        echo_json(info.to_dict())
        return
    cut = " (cut off or damaged: only what reads back whole is counted; `racer log recover` writes a complete copy of it)" if info.truncated else ""
    click.echo(f"{info.path}: {info.messages} messages over {info.duration_s:.2f} s{cut}")
    for topic, n in info.topics.items():
        click.echo(f"  {topic:24s} {n:7d}")
    if info.attachments:
        click.echo(f"  attachments: {', '.join(info.attachments)}")


@log.command("recover")
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None, help="The complete copy to write (default: PATH with -recovered before .mcap). Never overwritten.")
@click.option("--json", "as_json", is_flag=True, help="Print what was recovered as one JSON object.")
@_fails_cleanly
def log_recover_cmd(path: Path, out: Path | None, as_json: bool) -> None:
    """Write a complete, indexed copy of what a cut-off flight log still holds."""
    from racer.flight.logread import recover

    out = out or path.with_name(path.stem + "-recovered.mcap")
    info = recover(path, out)  # never overwrites, never through a link
    if as_json:
        echo_json(info.to_dict())
        return
    click.echo(f"{out}: {info.messages} messages over {info.duration_s:.2f} s recovered from {path}")


@main.group()
def dataset() -> None:
    """Render GateNet data sets in the simulator."""


@dataset.command("make")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--n", "n", type=click.IntRange(min=1, max=10_000_000), required=True, help="Number of samples (train 80 %, val 10 %, test 10 %); at most 10 million.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**32 - 1), help="Seed of poses, environments and noise.")
@click.option("--calibration", default="racer_ai", show_default=True, help="Camera calibration in calib/ or a YAML path.")
@click.option("--format", "data_format", default=6, show_default=True, type=click.Choice(["3", "4", "5", "6", "7"]),
              help="Data-set format: 7 is 6 with now and then a board without its print, as the flat look draws gates (tried, no gain); 6 the real "
                   "look with the real boards' navy, grey halls, coloured light on the walls and a white balance per sample (what "
                   "versions 7 and 8 learnt), 5 the real look with the real gates' truss sides (masks of the face's band) and floor markers "
                   "(version 6), 4 the real look GateNet version 5 was trained on (masks of the frame's silhouette), 3 the flat "
                   "look of versions 3 and 4.")
@_fails_cleanly
def dataset_make(out: Path, n: int, seed: int, calibration: str, data_format: str) -> None:
    """Render N samples (image, exact mask, corner labels) into OUT; resumes an interrupted run."""
    from racer.training.dataset import make_dataset

    with click.progressbar(length=n, label=f"rendering into {out}", file=sys.stderr) as bar:
        counts = make_dataset(out, n, seed, calibration, progress=bar.update, data_format=int(data_format))
    click.echo(f"{out}: {counts['made']} rendered, {counts['skipped']} already there, {counts['n']} in all")


def _distinct(logs: tuple[Path, ...]) -> tuple[Path, ...]:
    """The logs a command averages over, each once: the same file twice would count double."""
    seen: dict = {}
    for p in logs:
        key = p.resolve()
        if key in seen:
            raise click.BadParameter(f"{p} given twice (as {seen[key]}); each log counts once", param_hint="LOGS")
        seen[key] = p
    return logs


def _four_ints(value: str | None, option: str) -> tuple[int, int, int, int] | None:
    if value is None:
        return None
    try:
        counts = tuple(int(v) for v in value.split(","))
    except ValueError:
        counts = ()
    low = 4 if option == "--filters" else 1  # GateNet builds at least 4 channels a level (racer/vision/config.py)
    if len(counts) != 4 or min(counts) < low or max(counts) > 1024:
        raise click.BadParameter(f"expected four integers from {low} to 1024 like 8,16,48,64, got {value[:60]!r}", param_hint=option)
    return counts  # type: ignore[return-value]


@main.command()
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True, help="Data set folder made by `racer dataset make`.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Folder for checkpoints (last.pt, best.pt) and history.json.")
@click.option("--config", default="lite", show_default=True, type=click.Choice(sorted(CONFIGS)), help="GateNet configuration.")
@click.option("--epochs", default=20, show_default=True, type=click.IntRange(min=1))
@click.option("--batch-size", default=16, show_default=True, type=click.IntRange(min=1))
@click.option("--lr", "learning_rate", default=2e-3, show_default=True, type=_FiniteFloat(min=0, min_open=True))
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**32 - 1))
@click.option("--threads", default=2, show_default=True, type=click.IntRange(min=1, max=256), help="torch CPU threads.")
@click.option("--max-train", type=click.IntRange(min=1), default=None, help="Use only the first N training samples.")
@click.option("--resume", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Continue from a checkpoint (last.pt).")
@click.option("--init", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Fine-tune from a checkpoint's weights (of this config, or a smaller one to grow from).")
@click.option("--positive-weight", default=1.0, show_default=True, type=_FiniteFloat(min=0, min_open=True),
              help="Weight of a gate pixel against a background pixel in the cross-entropy.")
@click.option("--filters", default=None, metavar="A,B,C,D", callback=lambda c, p, v: _four_ints(v, "--filters"),
              help="Override the config's filters: four counts, full resolution first, taken as they are.")
@click.option("--convs", default=None, metavar="A,B,C,D", callback=lambda c, p, v: _four_ints(v, "--convs"),
              help="Override the config's convolutions per level: four counts, full resolution first.")
@_fails_cleanly
def train(data: Path, out: Path, config: str, epochs: int, batch_size: int, learning_rate: float, seed: int, threads: int,
          max_train: int | None, resume: Path | None, init: Path | None, positive_weight: float,
          filters: tuple[int, int, int, int] | None, convs: tuple[int, int, int, int] | None) -> None:
    """Train GateNet on a rendered data set.

    Weighted BCE + soft-Dice, the paper's augmentation, a checkpoint per epoch, resumable."""
    try:
        from racer.training import train as training
    except ImportError as exc:
        raise RacerError(f"training needs torch ({exc}); `scripts/dev test` installs it, or from this checkout: pip install -e '.[train]'") from None
    opts = training.TrainOptions(config=config, epochs=epochs, batch_size=batch_size, learning_rate=learning_rate, seed=seed,
                                 threads=threads, max_train=max_train, positive_weight=positive_weight, filters=filters,
                                 convs_per_level=convs)
    state = {"bar": None}

    def report(line: str) -> None:
        if state["bar"] is not None:
            state["bar"].render_finish()
        click.echo(line, err=True)

    def batch_progress(n: int, loss: float) -> None:
        bar = state["bar"]
        if bar is None or bar.pos >= bar.length:
            if bar is not None:
                bar.render_finish()
            bar = click.progressbar(length=steps, label="training", file=sys.stderr, show_eta=True)
            bar.render_progress()
            state["bar"] = bar
        bar.label = f"loss {loss:.4f}"
        bar.update(n)

    from racer.training.dataset import list_pairs

    training.check_run_folder(out, resume)
    steps = max(1, min(len(list_pairs(data, "train")), max_train or 10**9) // batch_size)
    result = training.train(data, out, opts, resume=resume, init=init, report=report, batch_progress=batch_progress)
    click.echo(f"best validation IoU {result['best_val_iou']:.3f}; checkpoint {result['checkpoint']}")


@main.command("export")
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Checkpoint from `racer train` (best.pt).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="ONNX file to write (a file in models/ replaces a shipped model, with --force).")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Also write the bare torch weights here.")
@click.option("--force", is_flag=True, help="Overwrite --out and --weights when they are there.")
@_fails_cleanly
def export_cmd(checkpoint: Path, out: Path, weights: Path | None, force: bool) -> None:
    """Export a GateNet checkpoint to ONNX, checked against torch.

    The ONNX file has a static input shape, passes the ONNX checker and matches torch to 1e-4."""
    try:
        from racer.training.export import export_checkpoint
    except ImportError as exc:
        raise RacerError(f"export needs torch ({exc}); `scripts/dev test` installs it, or from this checkout: pip install -e '.[train]'") from None
    from racer.outputs import new_file

    paths = [Path(checkpoint).resolve(), Path(out).resolve()] + ([Path(weights).resolve()] if weights is not None else [])
    linked = any(a.exists() and b.exists() and os.path.samefile(a, b) for i, a in enumerate(paths) for b in paths[i + 1:])  # a hard link too
    if len(set(paths)) < len(paths) or linked:
        raise RacerError("export: --checkpoint, --out and --weights must be three different files (one would overwrite another)")
    out = new_file(out, force, "export", has_force=True)
    weights = new_file(weights, force, "export", has_force=True) if weights is not None else None
    result = export_checkpoint(checkpoint, out, weights)
    click.echo(f"{result.onnx_path}: {result.input_size_px}x{result.input_size_px} input, onnxruntime vs torch max |diff| {result.max_abs_diff:.1e}")


@main.command("quantize")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Float GateNet ONNX model (from `racer export`).")
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True, help="Rendered data set (`racer dataset make`): frames of its training split calibrate the int8 ranges.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="int8 ONNX file to write (models/gatenet-lite-effnet-int8.onnx flies on the CPU, with --force).")
@click.option("--frames", default=256, show_default=True, type=click.IntRange(min=1, max=100000), help="Calibration frames, spread evenly over the training split.")
@click.option("--reduce-range", is_flag=True, help="Weights in 7 bits, which x86 CPUs without VNNI multiply without saturating.")
@click.option("--force", is_flag=True, help="Overwrite --out when it is there.")
@_fails_cleanly
def quantize_cmd(model: Path, data: Path, out: Path, frames: int, reduce_range: bool, force: bool) -> None:
    """Quantise a GateNet model to int8 for the CPU (onnxruntime, static, per channel).

    Decide on the rendered validation split (`racer eval gatenet --split val`), never on the
    real images."""
    from racer.outputs import new_file
    from racer.training.quantize import quantize_model

    if Path(model).resolve() == Path(out).resolve():
        raise RacerError("quantize: --model and --out must be different files")
    out = new_file(out, force, "quantize", has_force=True)
    r = quantize_model(model, data, out, frames, reduce_range)
    click.echo(f"{r.out_path}: int8{' (7-bit weights)' if reduce_range else ''}, calibrated on {r.frames} frames; {r.bytes_in / 1e6:.2f} MB -> {r.bytes_out / 1e6:.2f} MB")


@main.group("eval")
def eval_group() -> None:
    """Measure racer's parts on data sets."""


@eval_group.command("gatenet")
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True, help="A racer data set or a folder with images/ and masks/.")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: racer's, models/gatenet-lite-effnet-int8.onnx on the CPU, the float gatenet-lite-effnet.onnx on a GPU).")
@click.option("--split", default="test", show_default=True, type=click.Choice(["train", "val", "test"]), help="Split of a racer data set.")
@click.option("--backend", default="auto", show_default=True, type=click.Choice(["auto", "tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"]))
@click.option("--by", "by", type=click.Choice(["scale"]), default=None, help="Also the mean IoU by the largest gate's height in the 360 px frame.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: mean_iou, n_images, by_scale, per_image.")
@_fails_cleanly
def eval_gatenet(data: Path, model: Path | None, split: str, backend: str, by: str | None, as_json: bool) -> None:
    """Mean IoU of GateNet's masks on a data set."""
    from racer.training.evaluate import by_scale, evaluate
    from racer.vision.runtime import GateNetRuntime

    runtime = GateNetRuntime(model, backend=backend)
    result = evaluate(runtime, data, split)
    if as_json:
        echo_json(result.to_dict())
        return
    click.echo(f"{result.data}: mean IoU {result.mean_iou:.3f} over {result.n_images} images ({Path(result.model).name} on {result.backend})")
    if by == "scale":
        click.echo(f"{'largest gate':>14}  {'images':>6}  {'mean IoU':>8}")
        for row in by_scale(result.per_image):
            click.echo(f"{row['scale']:>14}  {row['n_images']:>6}  {row['mean_iou']:>8.3f}")


@eval_group.command("pipeline")
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="A real-gate folder: images/img_N.png, masks/mask_N.png and corners.csv (inner corners).")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: racer's, models/gatenet-lite-effnet-int8.onnx on the CPU, the float gatenet-lite-effnet.onnx on a GPU).")
@click.option("--backend", default="auto", show_default=True, type=click.Choice(["auto", "tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"]))
@click.option("--json", "as_json", is_flag=True, help="One JSON object: the figures on GateNet's masks (gatenet) and on the hand-made ones (hand_masks).")
@_fails_cleanly
def eval_pipeline(data: Path, model: Path | None, backend: str, as_json: bool) -> None:
    """GateNet then snake-gate on every labelled image, inner corners scored against corners.csv."""
    from racer.vision.real_corners import evaluate_pipeline
    from racer.vision.runtime import GateNetRuntime

    runtime = GateNetRuntime(model, backend=backend)
    result = evaluate_pipeline(data, runtime)
    if as_json:
        echo_json(result)
        return
    click.echo(f"{data}: snake-gate's inner corners ({Path(result['model']).name} on {result['backend']})")
    click.echo(f"{'masks':>10}  {'images':>6}  {'found':>5}  {'matched':>7}  {'valid %':>7}  {'median px':>9}  {'<=5 px %':>8}")
    for name in ("gatenet", "hand_masks"):
        r = result[name]
        fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
        click.echo(f"{name:>10}  {r['images']:>6}  {r['found']:>5}  {r['matched']:>7}  {fmt(r['corners_valid_pct'], '.1f'):>7}  "
                   f"{fmt(r['median_px'], '.1f'):>9}  {fmt(r['within_5px_pct'], '.1f'):>8}")


@eval_group.command("features")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: racer's, models/gatenet-lite-effnet-int8.onnx on the CPU, the float gatenet-lite-effnet.onnx on a GPU).")
@click.option("--per-cell", default=8, show_default=True, type=click.IntRange(min=1, max=1000), help="Rendered views per setting.")
@click.option("--backend", default="auto", show_default=True, type=click.Choice(["auto", "tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"]))
@click.option("--json", "as_json", is_flag=True, help="One JSON object: IoU by scale and transparency, and by print variant and scale.")
@_fails_cleanly
def eval_features(model: Path | None, per_cell: int, backend: str, as_json: bool) -> None:
    """The paper's feature study (Fig. S1): IoU of one rendered gate by scale, print transparency and print variant."""
    from racer.training.features import study
    from racer.vision.runtime import GateNetRuntime

    result = study(GateNetRuntime(model, backend=backend), per_cell)
    if as_json:
        echo_json(result)
        return
    click.echo(f"GateNet feature study ({Path(result['model']).name}, {per_cell} views a setting, halls {', '.join(result['halls'])})")
    click.echo("mean IoU of the gate by its scale (rows) and the checkers' and logos' transparency (columns)")
    click.echo(f"{'scale':>12}  " + "  ".join(f"{int(100 * t):>5d}%" for t in result["transparencies"]))
    for scale, row in zip(result["scales"], result["iou_by_scale_and_transparency"]):
        click.echo(f"{scale:>12.2f}  " + "  ".join(f"{v:>6.3f}" for v in row))
    click.echo("mean IoU by print (rows) and scale (columns)")
    click.echo(f"{'print':>12}  " + "  ".join(f"{s:>6.2f}" for s in result["scales"]))
    for name, row in result["iou_by_variant_and_scale"].items():
        click.echo(f"{name:>12}  " + "  ".join(f"{v:>6.3f}" for v in row))
    click.echo("paper (Fig. S1, qualitative): no checkers or no logos leave local gaps, swapped logos change nothing, "
               "IoU breaks down at about 80 % transparency (60 % at scale 0.1)")


@main.group("bench")
def bench_group() -> None:
    """Benchmarks that print tables."""


@bench_group.command("latency")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: racer's, models/gatenet-lite-effnet-int8.onnx on the CPU, the float gatenet-lite-effnet.onnx on a GPU).")
@click.option("--frames", default=200, show_default=True, type=click.IntRange(min=1), help="Rendered frames to run.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**32 - 1))
@click.option("--threads", default=None, type=click.IntRange(min=1, max=256), help="onnxruntime CPU threads (default: 2 for a float model, 1 for an int8 one).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: stages, rate_hz, pixels_read_pct, backend, baseline.")
@_fails_cleanly
def bench_latency(model: Path | None, frames: int, seed: int, threads: int | None, as_json: bool) -> None:
    """Time the perception pipeline stage by stage on rendered frames."""
    from racer.bench import latency, print_table

    if not as_json:
        click.echo(f"rendering {frames} frames ...", err=True)
    result = latency(str(model) if model else None, frames, seed, threads)
    if as_json:
        echo_json(result)
    else:
        print_table(result, click.echo)


@main.command("campaign")
@click.argument("name", type=click.Choice(["controller", "map", "calibration", "latency", "odometry", "tracks"]))
@click.option("--runs", default=16, show_default=True, type=click.IntRange(min=1, max=100000), help="Runs a setting (seeds SEED .. SEED+RUNS-1, the same in every setting).")
@click.option("--track", default="austin", show_default=True, help="Shipped track name or a track YAML path.")
@click.option("--state", default="vision", show_default=True, type=click.Choice(["vision", "truth"]), help="Fly on the onboard estimator with the camera, or on ground truth.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0, max=2**31), help="Seed of the first run.")
@click.option("--model", default=None, help="GateNet ONNX model (default: racer's).")
@click.option("--tuning", default="s5", show_default=True, help="Controller tuning where a setting names none (s1 … s5, s5-heights, s5-lookahead, racer, or a YAML path).")
@click.option("--workers", default=None, type=click.IntRange(min=1, max=256), help="Flights at once, each in its own process (default: the CPU count).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None, help="Folder for runs.jsonl, campaign.json and table.md (default: racer-campaigns/NAME-TRACK-STATE).")
@click.option("--backend", default="process", show_default=True, type=click.Choice(["process", "ray"]), help="A local process pool, or Ray (the extra 'ray').")
@click.option("--address", default=None, help="Ray: the cluster's address (default: RAY_ADDRESS, else a local Ray of --workers CPUs).")
@click.option("--resume", is_flag=True, help="Go on with the campaign in --out: fly only the runs it has no line for.")
@click.option("--json", "as_json", is_flag=True, help="Print the table as one JSON object on stdout.")
@_fails_cleanly
def campaign(name: str, runs: int, track: str, state: str, seed: int, model: str | None, tuning: str, workers: int | None, out_dir: Path | None,
             backend: str, address: str | None, resume: bool, as_json: bool) -> None:
    """Fly one of the paper's simulation studies, N runs a setting, and print its table with
    95 % intervals (also written to OUT/table.md; every run is a line of OUT/runs.jsonl)."""
    from racer.campaigns.definitions import CAMPAIGNS
    from racer.campaigns.runner import TABLE_FILE, CampaignSpec, markdown, run_campaign, summarize
    from racer.errors import ConfigError
    from racer.outputs import json_text
    from racer.track import load_track

    c = CAMPAIGNS[name]
    if c.vision_only and state != "vision":
        raise ConfigError("--state", "", f"campaign {name!r} studies the camera pipeline: it needs --state vision")
    trk = load_track(track)  # a bad track is one clear error here, not one failure a run
    if model is not None:
        from racer.vision.runtime import GateNetRuntime

        GateNetRuntime(model, threads=1)  # the same for a bad model
    out_dir = out_dir or Path("racer-campaigns") / f"{name}-{trk.name}-{state}"
    from racer.control.tuning import load_tuning

    load_tuning(tuning)  # a bad tuning: one clear error here
    spec = CampaignSpec(name, runs, track, state, seed, model, tuning)
    n_workers = workers or os.cpu_count() or 1
    where = "generated tracks" if c.generated else trk.name
    click.echo(f"campaign {name}: {len(c.settings)} settings x {runs} runs on {where} ({state}, tuning {tuning}), {n_workers} workers, into {out_dir}", err=True)

    from racer.campaigns.runner import progress_bar

    tty = sys.stderr.isatty()

    def progress(rec: dict, done: int, total: int, failed: int, eta_s: float) -> None:
        what = "finished" if rec.get("finished") else f"{rec.get('end')}: {str(rec.get('end_detail'))[:80]}"
        line = f"{rec['setting']} run {rec['run']}: {what}"
        if not tty:  # a log or a pipe: one line per run
            click.echo(f"[{done}/{total}] {line} · {failed} failed · about {eta_s / 60:.1f} min left", err=True)
            return
        if not rec.get("finished"):  # a failure keeps its own line above the bar
            click.echo("\r\033[K" + line, err=True)
        click.echo("\r\033[K" + progress_bar(done, total, failed, eta_s), err=True, nl=done == total)

    records = run_campaign(spec, out_dir, n_workers, resume, progress, backend=backend, address=address)
    rows = summarize(c, records, runs)
    table = markdown(c, spec, rows)
    extra = {}
    if name == "odometry":
        from racer.campaigns.runner import odometry_table

        extra["odometry"], more = odometry_table(out_dir, records)
        table += more
    from racer.campaigns.runner import PLOT_FILE, plot, replace_output

    replace_output(out_dir / TABLE_FILE, lambda tmp: tmp.write_text(table, encoding="utf-8"))
    plot(rows, out_dir / PLOT_FILE, f"racer campaign {name}: {trk.name}, {state}, {runs} runs a setting")
    if as_json:
        click.echo(json_text({"campaign": name, **spec.to_dict(), "out": str(out_dir), "settings": rows, **extra}))
    else:
        click.echo(table)
