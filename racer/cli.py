"""The `racer` command. Each command only hands over to library code; every RacerError ends
as one line on stderr and exit code 2."""

from __future__ import annotations

import datetime as dt
import json
import sys
from functools import wraps
from pathlib import Path

import click

from racer.errors import RacerError


def _fails_cleanly(fn):  # noqa: ANN001, ANN202
    @wraps(fn)
    def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        try:
            return fn(*args, **kwargs)
        except RacerError as exc:
            click.echo(f"racer: error: {exc}", err=True)
            sys.exit(2)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="racer")
def main() -> None:
    """racer: the autonomous drone-racing AI of the AIRR 2019 winner, with its own simulator."""


@main.command()
@click.option("--track", default="demo", show_default=True, help="Shipped track name (see `racer tracks`) or a track YAML path.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of sensor noise, gusts and the podium placement.")
@click.option("--tuning", default="s5", show_default=True, help="Controller tuning: s1 … s5 (the paper's S.1–S.5) or a YAML path.")
@click.option("--vehicle", default="racer_ai", show_default=True, help="Vehicle file: shipped name or YAML path.")
@click.option("--state", "state_source", type=click.Choice(["truth"]), default="truth", show_default=True, help="State the controller flies on (vision-based estimation comes later).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="MCAP log to write (default: racer-logs/<track>-seed<N>-<time>.mcap). Never overwritten.")
@click.option("--no-log", is_flag=True, help="Fly without writing a log.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object on stdout.")
@_fails_cleanly
def fly(track: str, seed: int, tuning: str, vehicle: str, state_source: str, log_path: Path | None, no_log: bool, as_json: bool) -> None:
    """Fly a track in the embedded simulator and print the result."""
    from racer.control.tuning import load_tuning
    from racer.flight.lockstep import fly_lockstep
    from racer.flight.log import McapFlightLog
    from racer.sim.vehicle import load_vehicle
    from racer.track import load_track

    trk, veh, tun = load_track(track), load_vehicle(vehicle), load_tuning(tuning)
    recorder = None
    if not no_log:
        if log_path is None:
            stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
            log_path = Path("racer-logs") / f"{trk.name}-seed{seed}-{stamp}.mcap"
            k = 1
            while log_path.exists():
                log_path = log_path.with_name(f"{trk.name}-seed{seed}-{stamp}-{k}.mcap")
                k += 1
        recorder = McapFlightLog(log_path)

    def progress(t_s: float, gates: int) -> None:
        click.echo(f"\r  t = {t_s:5.1f} s   gates {gates}/{len(trk.gates)}", nl=False, err=True)

    click.echo(f"flying {trk.name} ({len(trk.gates)} gates, {trk.length_m:.0f} m) with {tun.name}, seed {seed}, state from {state_source}", err=True)
    try:
        result = fly_lockstep(trk, veh, tun, seed, recorder=recorder, progress=progress)
    except BaseException:
        if recorder is not None:
            recorder.close(None)  # keep what was recorded up to the failure
        raise
    click.echo("", err=True)
    result.log = str(log_path) if recorder is not None else None
    summary = result.summary()
    if recorder is not None:
        recorder.close(summary)
    if as_json:
        click.echo(json.dumps(summary))
        return
    lap = f"{summary['lap_time_s']:.2f} s" if summary["lap_time_s"] is not None else "-"
    click.echo(f"end:          {summary['end']} ({summary['end_detail']})")
    click.echo(f"gates:        {summary['gates_passed']}/{summary['gates_total']}")
    click.echo(f"lap time:     {lap}")
    click.echo(f"mean speed:   {summary['mean_speed_mps']:.2f} m/s   top {summary['top_speed_mps']:.2f} m/s")
    click.echo(f"camera:       {summary['active_camera']}-centre")
    click.echo(f"simulated:    {summary['sim_time_s']:.2f} s in {summary['wall_time_s']:.2f} s wall")
    click.echo(f"log:          {summary['log'] or '(none)'}")


@main.command()
@_fails_cleanly
def tracks() -> None:
    """List the shipped tracks."""
    from racer.track import load_track, shipped_tracks

    for name in shipped_tracks():
        t = load_track(name)
        click.echo(f"{name:12s} {len(t.gates)} gates  {t.length_m:5.1f} m  {t.description}")


@main.group()
def log() -> None:
    """Inspect flight logs."""


@log.command("info")
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print as one JSON object.")
@_fails_cleanly
def log_info_cmd(path: Path, as_json: bool) -> None:
    """Topics, message counts and duration of a flight log."""
    from racer.flight.log import log_info

    info = log_info(path)
    if as_json:
        click.echo(json.dumps(info.to_dict()))
        return
    click.echo(f"{info.path}: {info.messages} messages over {info.duration_s:.2f} s")
    for topic, n in info.topics.items():
        click.echo(f"  {topic:24s} {n:7d}")
