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


@main.group()
def dataset() -> None:
    """Render GateNet data sets in the simulator."""


@dataset.command("make")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--n", "n", type=click.IntRange(min=1), required=True, help="Number of samples (train 80 %, val 10 %, test 10 %).")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of poses, environments and noise.")
@click.option("--calibration", default="racer_ai", show_default=True, help="Camera calibration in calib/ or a YAML path.")
@_fails_cleanly
def dataset_make(out: Path, n: int, seed: int, calibration: str) -> None:
    """Render N samples (image, exact mask, corner labels) into OUT; resumes an interrupted run."""
    from racer.training.dataset import make_dataset

    with click.progressbar(length=n, label=f"rendering into {out}", file=sys.stderr) as bar:
        counts = make_dataset(out, n, seed, calibration, progress=bar.update)
    click.echo(f"{out}: {counts['made']} rendered, {counts['skipped']} already there, {counts['n']} in all")


@main.command()
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True, help="Data set folder made by `racer dataset make`.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Folder for checkpoints (last.pt, best.pt) and history.json.")
@click.option("--config", default="lite", show_default=True, type=click.Choice(["lite", "paper"]), help="GateNet configuration.")
@click.option("--epochs", default=20, show_default=True, type=click.IntRange(min=1))
@click.option("--batch-size", default=16, show_default=True, type=click.IntRange(min=1))
@click.option("--lr", "learning_rate", default=2e-3, show_default=True, type=click.FloatRange(min=0, min_open=True))
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--threads", default=2, show_default=True, type=click.IntRange(min=1), help="torch CPU threads.")
@click.option("--max-train", type=click.IntRange(min=1), default=None, help="Use only the first N training samples.")
@click.option("--resume", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Continue from a checkpoint (last.pt).")
@click.option("--init", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Fine-tune from a checkpoint's weights.")
@_fails_cleanly
def train(data: Path, out: Path, config: str, epochs: int, batch_size: int, learning_rate: float, seed: int, threads: int,
          max_train: int | None, resume: Path | None, init: Path | None) -> None:
    """Train GateNet on a rendered data set.

    Weighted BCE + soft-Dice, the paper's augmentation, a checkpoint per epoch, resumable."""
    try:
        from racer.training import train as training
    except ImportError as exc:
        raise RacerError(f"training needs torch ({exc}); `scripts/dev test` installs it, or pip install 'racer[train]'") from None
    opts = training.TrainOptions(config=config, epochs=epochs, batch_size=batch_size, learning_rate=learning_rate, seed=seed,
                                 threads=threads, max_train=max_train)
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

    steps = max(1, min(len(list_pairs(data, "train")), max_train or 10**9) // batch_size)
    result = training.train(data, out, opts, resume=resume, init=init, report=report, batch_progress=batch_progress)
    click.echo(f"best validation IoU {result['best_val_iou']:.3f}; checkpoint {result['checkpoint']}")


@main.command("export")
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Checkpoint from `racer train` (best.pt).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("models/gatenet-lite.onnx"), show_default=True, help="ONNX file to write.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Also write the bare torch weights here.")
@_fails_cleanly
def export_cmd(checkpoint: Path, out: Path, weights: Path | None) -> None:
    """Export a GateNet checkpoint to ONNX, checked against torch.

    The ONNX file has a static input shape, passes the ONNX checker and matches torch to 1e-4."""
    try:
        from racer.training.export import export_checkpoint
    except ImportError as exc:
        raise RacerError(f"export needs torch ({exc}); `scripts/dev test` installs it, or pip install 'racer[train]'") from None
    result = export_checkpoint(checkpoint, out, weights)
    click.echo(f"{result.onnx_path}: {result.input_size_px}x{result.input_size_px} input, onnxruntime vs torch max |diff| {result.max_abs_diff:.1e}")


@main.group("eval")
def eval_group() -> None:
    """Measure racer's parts on data sets."""


@eval_group.command("gatenet")
@click.option("--data", type=click.Path(file_okay=False, path_type=Path), required=True, help="A racer data set or a folder with images/ and masks/.")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: models/gatenet-lite.onnx).")
@click.option("--split", default="test", show_default=True, type=click.Choice(["train", "val", "test"]), help="Split of a racer data set.")
@click.option("--backend", default="auto", show_default=True, type=click.Choice(["auto", "tensorrt", "onnxruntime-cuda", "onnxruntime-cpu"]))
@click.option("--json", "as_json", is_flag=True, help="One JSON object: mean_iou, n_images, per_image.")
@_fails_cleanly
def eval_gatenet(data: Path, model: Path | None, split: str, backend: str, as_json: bool) -> None:
    """Mean IoU of GateNet's masks on a data set."""
    from racer.training.evaluate import evaluate
    from racer.vision.runtime import DEFAULT_MODEL, GateNetRuntime

    runtime = GateNetRuntime(model or DEFAULT_MODEL, backend=backend)
    result = evaluate(runtime, data, split)
    if as_json:
        click.echo(json.dumps(result.to_dict()))
        return
    click.echo(f"{result.data}: mean IoU {result.mean_iou:.3f} over {result.n_images} images ({Path(result.model).name} on {result.backend})")


@main.group("bench")
def bench_group() -> None:
    """Benchmarks that print tables."""


@bench_group.command("latency")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="ONNX model (default: models/gatenet-lite.onnx).")
@click.option("--frames", default=200, show_default=True, type=click.IntRange(min=1), help="Rendered frames to run.")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--threads", default=2, show_default=True, type=click.IntRange(min=1), help="onnxruntime CPU threads.")
@click.option("--json", "as_json", is_flag=True, help="One JSON object: stages, rate_hz, pixels_read_pct, backend, baseline.")
@_fails_cleanly
def bench_latency(model: Path | None, frames: int, seed: int, threads: int, as_json: bool) -> None:
    """Time the perception pipeline stage by stage on rendered frames."""
    from racer.bench import latency, print_table

    if not as_json:
        click.echo(f"rendering {frames} frames ...", err=True)
    result = latency(str(model) if model else None, frames, seed, threads)
    if as_json:
        click.echo(json.dumps(result))
    else:
        print_table(result, click.echo)
