"""Flying a campaign: every (setting, run) a lockstep flight in a worker process, one JSON
line per run appended as it ends, and a table of the settings with intervals.

- Runs are seeded (run k flies seed `seed + k` in every setting; a perturbed map or camera is
  drawn from that seed too), so a campaign is reproducible run for run.
- `runs.jsonl` grows a line per finished run and is flushed at once: a killed campaign loses
  only the runs in flight, and `resume` flies only the runs that have no line. A run that
  raises, or whose worker dies, is a recorded failure (`end: "error"`), never an aborted
  campaign.
- `campaign.json` holds what was asked; resuming needs the same.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import socket
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from racer.campaigns.definitions import CAMPAIGNS, Campaign, Setting
from racer.campaigns.stats import bootstrap_mean, wilson
from racer.errors import ConfigError
from racer.outputs import OutputError, new_file

RUNS_FILE = "runs.jsonl"
SPEC_FILE = "campaign.json"
LOCK_FILE = ".lock"
TABLE_FILE = "table.md"
PLOT_FILE = "plot.png"


def replace_output(path: Path, write: Callable[[Path], None]) -> None:
    """A campaign's own output written anew (a resume rewrites its table and plot): never
    through a link, and atomically (written beside it, then moved over it)."""
    if path.is_symlink():
        raise OutputError(f"{path}: is a symbolic link; racer campaign writes only its own files")
    tmp = path.with_name(path.name + ".part")
    write(tmp)
    os.replace(tmp, path)


@dataclass(frozen=True)
class CampaignSpec:
    campaign: str
    runs: int
    track: str
    state: str
    seed: int = 0
    model: str | None = None
    tuning: str = "s5"  # where a setting does not name its own

    def to_dict(self) -> dict:
        return {"campaign": self.campaign, "runs": self.runs, "track": self.track, "state": self.state, "seed": self.seed, "model": self.model,
                "tuning": self.tuning}


def run_key(record: dict) -> tuple[str, int]:
    return str(record["setting"]), int(record["run"])


# ---- one run (in a worker process) -------------------------------------------------------
_CACHE: dict = {}


def _runtime(model: str | None):  # noqa: ANN202 - a GateNetRuntime, one per worker process
    key = ("runtime", model)
    if key not in _CACHE:
        from racer.vision.runtime import GateNetRuntime

        _CACHE[key] = GateNetRuntime(model, threads=1)  # one thread: the workers share the cores
    return _CACHE[key]


def perturbed_track(track, rng: np.random.Generator, position_m: float = 0.0, yaw_deg: float = 0.0, podium_m: float = 0.0):  # noqa: ANN001, ANN201 - Track
    """The believed map: each gate moved by up to `position_m` in x and y and turned by up to
    `yaw_deg` (uniform), the podium `podium_m` off in a random direction (paper Fig. 5). It
    declares its gates' position and yaw errors, as a user whose map is that good would."""
    from racer.geometry import rot_z

    gates = []
    for g in track.gates:
        center = g.center_ned_m + np.array([rng.uniform(-position_m, position_m), rng.uniform(-position_m, position_m), 0.0])
        turn = rot_z(math.radians(rng.uniform(-yaw_deg, yaw_deg)))
        gates.append(replace(g, center_ned_m=center, world_from_gate=turn @ g.world_from_gate))
    bearing = rng.uniform(-math.pi, math.pi)
    podium = track.podium_ned_m + podium_m * np.array([math.cos(bearing), math.sin(bearing), 0.0])
    return replace(track, gates=tuple(gates), podium_ned_m=podium, gate_position_error_m=max(track.gate_position_error_m, position_m),
                   gate_yaw_error_deg=max(track.gate_yaw_error_deg, yaw_deg))


def perturbed_cameras(cameras, focal_scale: float = 1.0, yaw_deg: float = 0.0):  # noqa: ANN001, ANN201 - CameraSet
    """The believed calibration: focal lengths scaled, every camera turned by `yaw_deg` about
    the body's z axis (paper Fig. S2)."""
    from racer.geometry import rot_z

    turn = rot_z(math.radians(yaw_deg))
    return replace(cameras, cameras=tuple(replace(c, fx_px=c.fx_px * focal_scale, fy_px=c.fy_px * focal_scale, body_from_camera=turn @ c.body_from_camera)
                                          for c in cameras.cameras))


def fly_run(spec: dict, setting: dict, run: int) -> dict:
    """One flight of a campaign; the record of its line in runs.jsonl. Never raises: an error
    is a failed run with its reason."""
    seed = int(spec["seed"]) + run
    record = {"setting": setting["name"], "run": run, "seed": seed}
    t0 = time.perf_counter()
    try:
        record |= _fly(spec, setting["overrides"], seed, setting["name"])
    except Exception as exc:  # noqa: BLE001 - a run that cannot fly is a recorded failure
        record |= {"finished": False, "end": "error", "end_detail": f"{type(exc).__name__}: {str(exc)[:300]}"}
    record["wall_s"] = round(time.perf_counter() - t0, 3)
    return record


def _fly(spec: dict, overrides: dict, seed: int, setting_name: str) -> dict:
    from racer.camera import load_camera_set
    from racer.control.tuning import load_tuning
    from racer.estimation.params import EstimatorParams
    from racer.sim.scenery import environment, track_hall
    from racer.sim.vehicle import load_vehicle
    from racer.simflight import fly_sim
    from racer.track import load_track

    gen = overrides.get("generated")
    if gen:  # the tracks campaign: run k flies the track generated from its seed
        from racer.track import track_from_text
        from racer.trackgen import generate

        track = track_from_text(generate(gen["kind"], int(gen["gates"]), seed), f"generated {gen['kind']}")
    else:
        track = load_track(spec["track"])
    perturb = overrides.get("map", {})
    believed = perturbed_track(track, np.random.default_rng([seed, 1]), **perturb) if perturb else None
    on_vision = spec["state"] == "vision"
    kwargs: dict = {}
    if on_vision:
        cameras = load_camera_set()
        cal = overrides.get("calibration", {})
        env = environment(track_hall(track.name))
        kwargs = {"cameras": cameras, "believed_cameras": perturbed_cameras(cameras, **cal) if cal else None, "environment": env,
                  "runtime": _runtime(spec.get("model")), "vision_latency_s": overrides.get("vision_latency_s", 0.02),
                  "mask_px": int(overrides.get("mask_px", 0))}
    vehicle = load_vehicle()
    log = None
    if overrides.get("log"):  # the odometry study: IMU, truth and estimates, no frames
        from racer.flight.log import McapFlightLog

        path = log_path(Path(spec["out"]), setting_name, seed)
        path.unlink(missing_ok=True)  # a run killed mid-flight left it, and has no line: flown again, the same by its seed
        log = McapFlightLog(path, images=False)
    summary = None
    try:
        r = fly_sim(track, vehicle, load_tuning(overrides.get("tuning", spec.get("tuning", "s5"))), seed, state=spec["state"], believed_track=believed,
                    params=EstimatorParams.load(), log=log, **kwargs)
        summary = r.summary()
    finally:
        if log is not None:
            log.close(summary)
    from racer.bound import lap_over_bound

    s = r.summary()
    s["lap_over_bound"] = lap_over_bound(s["lap_time_s"], track, vehicle)
    keep = ("lap_over_bound", "track", "finished", "end", "end_detail", "gates_passed", "gates_total", "lap_time_s", "mean_speed_mps", "top_speed_mps", "sim_time_s")
    out = {k: s[k] for k in keep}
    if on_vision:  # which GateNet file flew: racer's default is the float file on a GPU, the int8 one on the CPU
        out["gatenet"] = Path(kwargs["runtime"].path).name
    return out


def progress_bar(done: int, total: int, failed: int, eta_s: float, width: int = 30) -> str:
    """One line: a bar of the runs done, then done/total, the failures and the time left."""
    filled = int(round(width * done / total)) if total else width
    eta = f"{eta_s / 60:.1f} min left" if done < total else "done"
    return f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs · {failed} failed · {eta}"


def log_path(out_dir: Path, setting: str, seed: int) -> Path:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in setting)
    return out_dir / "logs" / f"{safe}-seed{seed}.mcap"


# ---- the campaign ------------------------------------------------------------------------
def read_runs(path: Path) -> list[dict]:
    """The complete lines of a runs file (a line cut by a kill is not a run)."""
    out = []
    if not path.exists():
        return out
    for line in path.read_text(errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict) and "setting" in rec and "run" in rec:
            out.append(rec)
    return out


def _track_digest(spec: CampaignSpec) -> str | None:
    """SHA-256 of the campaign's track file (None for generated tracks, drawn from the seeds)."""
    if CAMPAIGNS[spec.campaign].generated:
        return None
    from racer.config import resolve

    try:
        return hashlib.sha256(resolve(spec.track, "tracks").read_bytes()).hexdigest()
    except OSError as exc:
        raise ConfigError(spec.track, "", f"cannot read the track file ({exc.strerror})") from None


def _open_runs(out_dir: Path, spec: CampaignSpec, resume: bool) -> tuple[list[dict], Path]:
    spec_path, runs_path = out_dir / SPEC_FILE, out_dir / RUNS_FILE
    if spec_path.exists() or runs_path.exists():
        if not resume:
            raise ConfigError(str(out_dir), "--out", "holds a campaign already: pass --resume to go on with it, or choose another folder")
        try:
            old = json.loads(spec_path.read_text())
        except (OSError, ValueError):
            raise ConfigError(str(spec_path), "", "unreadable; it says what the campaign in this folder was") from None
        digest = old.pop("track_sha256", None) if isinstance(old, dict) else None
        if old != spec.to_dict():
            diff = ", ".join(f"{k} {old.get(k)!r} there, {v!r} asked" for k, v in spec.to_dict().items() if old.get(k) != v)
            raise ConfigError(str(spec_path), "", f"resuming needs the same campaign ({diff})")
        if digest is not None and digest != _track_digest(spec):
            raise ConfigError(str(spec_path), "track", f"the track file {spec.track} changed since this campaign began: its runs flew the old one; "
                              "start a new campaign in another folder")
        done = read_runs(runs_path)
        size = runs_path.stat().st_size
        if size:
            with open(runs_path, "rb") as f:
                f.seek(size - 1)
                ended = f.read(1) == b"\n"
            if not ended:  # a line cut by a kill (or a whole one without its newline): end it, so the next run starts its own
                with open(runs_path, "ab") as f:
                    f.write(b"\n")
        return done, runs_path
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in (TABLE_FILE, PLOT_FILE):  # what the campaign writes at its end: never over a file of someone else's
        new_file(out_dir / name, command="racer campaign")
    new_file(spec_path, command="racer campaign")
    digest = _track_digest(spec)
    spec_path.write_text(json.dumps(spec.to_dict() | ({"track_sha256": digest} if digest else {}), indent=1) + "\n")
    new_file(runs_path, command="racer campaign")
    runs_path.touch()
    return [], runs_path


BACKENDS = ("process", "ray")


def run_campaign(spec: CampaignSpec, out_dir: Path, workers: int, resume: bool = False,
                 progress: Callable[[dict, int, int, int, float], None] | None = None, backend: str = "process",
                 address: str | None = None) -> list[dict]:
    """Flies what `runs.jsonl` in `out_dir` lacks of the campaign; returns every run's record
    (those of earlier sessions too). `progress(record, done, total, failed, eta_s)` after each.
    `backend` "process": a local process pool of `workers`; "ray": the same runs as Ray tasks
    on the cluster at `address` (or RAY_ADDRESS), else on a local Ray of `workers` CPUs."""
    if backend not in BACKENDS:
        raise ConfigError("--backend", "", f"expected one of {', '.join(BACKENDS)}, got {backend!r}")
    campaign = CAMPAIGNS[spec.campaign]
    ray, started = _ray_start(workers, address) if backend == "ray" else (None, False)
    try:
        with _folder_lock(Path(out_dir)):
            return _run(campaign, spec, Path(out_dir), workers, resume, progress, ray)
    finally:
        if started:
            ray.shutdown()


@contextlib.contextmanager
def _folder_lock(out_dir: Path):  # noqa: ANN202 - a context manager
    """One campaign at a time writes into a folder: a second `--resume` there is refused
    (an advisory lock on .lock in the folder, released when the process ends, however)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / LOCK_FILE, "a") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(str(out_dir), "--out", "another racer campaign is writing into this folder; wait for it, or choose another") from None
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _run(campaign: Campaign, spec: CampaignSpec, out_dir: Path, workers: int, resume: bool,
         progress: Callable[[dict, int, int, int, float], None] | None, ray) -> list[dict]:  # noqa: ANN001 - the ray module or None
    done, runs_path = _open_runs(out_dir, spec, resume)
    have = {run_key(r) for r in done}
    todo = [(s, k) for s in campaign.settings for k in range(spec.runs) if (s.name, k) not in have]
    records = list(done)
    total = len(todo) + len(have & {(s.name, k) for s in campaign.settings for k in range(spec.runs)})
    failed = sum(not r.get("finished") for r in records)
    t0 = time.perf_counter()
    n_new = 0
    sdict = spec.to_dict() | {"out": str(out_dir.resolve())}  # absolute: a worker (or a Ray node) may start elsewhere
    with open(runs_path, "a", encoding="utf-8") as out:
        def record(rec: dict) -> None:
            nonlocal failed, n_new
            out.write(json.dumps(_finite(rec), allow_nan=False) + "\n")
            out.flush()
            records.append(rec)
            failed += not rec.get("finished")
            n_new += 1
            if progress is not None:
                left = len(todo) - n_new
                progress(rec, total - left, total, failed, (time.perf_counter() - t0) / n_new * left)

        if ray is not None:
            _ray_runs(ray, todo, sdict, record)
        else:
            _pool_runs(todo, sdict, workers, record)
    return records


def _failure(setting: str, run: int, seed: int, why: str) -> dict:
    return {"setting": setting, "run": run, "seed": seed, "finished": False, "end": "error", "end_detail": why}


def _pool_runs(todo: list[tuple[Setting, int]], sdict: dict, workers: int, record: Callable[[dict], None],
               fn: Callable[[dict, dict, int], dict] = None) -> None:  # type: ignore[assignment]
    """The runs on a pool of `workers` processes (spawned: a fresh interpreter each, nothing
    inherited from this one's threads). A worker that dies breaks the whole pool and every run
    in flight with it: those are flown again one at a time, each alone in a pool, and only a
    run that kills its worker alone is recorded as failed."""
    workers, fn = max(1, workers), fn or fly_run  # fn: what a worker runs (tests give one that dies)
    queue, suspects = list(todo), []
    while queue or suspects:
        if suspects:
            s, k = suspects.pop(0)
            with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
                try:
                    rec = pool.submit(fn, sdict, {"name": s.name, "overrides": s.overrides}, k).result()
                except BrokenProcessPool:
                    rec = _failure(s.name, k, int(sdict["seed"]) + k, "the worker process died during this run (flown alone)")
            record(rec)
            continue
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            running: dict[Future, tuple[Setting, int]] = {}
            try:
                while queue or running:
                    while queue and len(running) < workers:
                        s, k = queue.pop(0)
                        try:
                            running[pool.submit(fn, sdict, {"name": s.name, "overrides": s.overrides}, k)] = (s, k)
                        except BrokenProcessPool:
                            queue.insert(0, (s, k))
                            raise
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        rec = fut.result()  # BrokenProcessPool: this run and the others in flight become suspects
                        running.pop(fut)
                        record(rec)
            except BrokenProcessPool:
                suspects.extend(running.values())


def _ray_start(workers: int, address: str | None):  # noqa: ANN202 - (the ray module, whether this call started it)
    """Connect to Ray (`address`, else RAY_ADDRESS, else a local Ray of `workers` CPUs) before
    anything is written, so that a bad address leaves no half-made campaign folder."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend", "", "ray is not installed (pip install 'racer[ray]')") from None
    address = address or os.environ.get("RAY_ADDRESS")
    started = not ray.is_initialized()
    if started and address:
        _probe_ray_address(address)
    if started:
        # a cluster's nodes need racer installed, as the local workers have it
        try:
            ray.init(address=address, num_cpus=None if address else max(1, workers), include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConfigError("--address", str(address or ""), f"no Ray cluster there ({type(exc).__name__}: {str(exc)[:200]})") from None
    return ray, started


def _probe_ray_address(address: str) -> None:
    """A TCP connection to the cluster's head first: Ray itself retries a dead address for
    minutes (ray 2.61: a GCS client waiting with no deadline), where a user wants an answer."""
    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError("--address", address, "expected host:port (or ray://host:port, auto)")
    try:
        socket.create_connection((host, int(port)), timeout=3.0).close()
    except OSError as exc:
        raise ConfigError("--address", address, f"no Ray cluster there (nothing answers at {hostport}: {exc.strerror or type(exc).__name__})") from None


def _ray_runs(ray, todo: list[tuple[Setting, int]], sdict: dict, record: Callable[[dict], None]) -> None:  # noqa: ANN001 - the ray module
    """The runs as Ray tasks of one CPU each, gathered as they end (in any order, as the pool's)."""
    task = ray.remote(num_cpus=1)(fly_run)
    pending = {task.remote(sdict, {"name": s.name, "overrides": s.overrides}, k): (s, k) for s, k in todo}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            s, k = pending.pop(ref)
            try:
                rec = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a task or its worker lost: a recorded failure
                rec = _failure(s.name, k, int(sdict["seed"]) + k, f"ray: {type(exc).__name__}: {str(exc)[:200]}")
            record(rec)


def _finite(rec: dict) -> dict:
    """Strict JSON: a number that is not finite is null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}


# ---- the table -----------------------------------------------------------------------------
def summarize(campaign: Campaign, records: list[dict], runs: int) -> list[dict]:
    """Per setting: runs, finishes with their 95 % Wilson interval, and over the finished
    runs the mean speed and lap time with 95 % bootstrap intervals."""
    rows = []
    latest = {run_key(r): r for r in records}  # a run recorded twice (two resumes at once) counts once: its last line
    for s in campaign.settings:
        rs = [r for key, r in latest.items() if key[0] == s.name and key[1] < runs]
        k = sum(bool(r.get("finished")) for r in rs)
        lo, hi = wilson(k, len(rs))
        fin = [r for r in rs if r.get("finished")]
        rows.append({"setting": s.name, "runs": len(rs), "finished": k, "finished_ci95": [lo, hi],
                     "mean_speed_mps": bootstrap_mean([r.get("mean_speed_mps") for r in fin]),
                     "lap_time_s": bootstrap_mean([r.get("lap_time_s") for r in fin]),
                     "lap_over_bound": bootstrap_mean([r.get("lap_over_bound") for r in fin]),
                     "errors": sum(r.get("end") == "error" for r in rs), "paper": s.paper})
    return rows


def markdown(campaign: Campaign, spec: CampaignSpec, rows: list[dict]) -> str:
    def ci(v: tuple[float, float, float] | None, unit: str) -> str:
        return "—" if v is None else f"{v[0]:.2f} {unit} [{v[1]:.2f}, {v[2]:.2f}]"

    lines = [f"# Campaign `{campaign.name}`: {campaign.description}", "",
             f"{'generated tracks, a new one each run' if campaign.generated else spec.track}, on {spec.state}, tuning {spec.tuning} where a setting names none, "
             f"{spec.runs} runs a setting (seeds {spec.seed}-{spec.seed + spec.runs - 1}, the same in every setting). "
             "Intervals: 95 %, Wilson for the finishes, bootstrap for the means over the finished runs.", "",
             "| setting | finished | 95 % interval | mean speed | lap time | lap / bound | errors | paper |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["finished_ci95"]
        lines.append(f"| {r['setting']} | {r['finished']}/{r['runs']} | {lo:.2f}-{hi:.2f} | {ci(r['mean_speed_mps'], 'm/s')} | {ci(r['lap_time_s'], 's')} | {ci(r['lap_over_bound'], 'x')} "
                     f"| {r['errors']} | {r['paper'] or '—'} |")
    return "\n".join(lines) + "\n"


def odometry_table(out_dir: Path, records: list[dict]) -> tuple[dict, str]:
    """The odometry study over the logs of the campaign's runs (racer odometry's comparison)."""
    from racer.estimation.analysis import MODELS, compare_odometry, read_flight
    from racer.estimation.params import EstimatorParams

    paths = sorted({log_path(Path(out_dir), str(r["setting"]), int(r["seed"])) for r in records if r.get("end") != "error"})
    paths = [p for p in paths if p.exists()]
    report = compare_odometry([read_flight(p) for p in paths], EstimatorParams.load())
    lines = ["", f"## Odometry over the {report['flights']} logs (after {report['window_s']} s of prediction before each gate; podium to each gate)", "",
             "| model | after the window, mean m | median m | podium to gate, mean m | median m |", "|---|---|---|---|---|"]
    for m in (m.value for m in MODELS):
        w, a = report["window_error"][m], report["accumulated_error"][m]
        f = lambda x: "—" if x is None else f"{x:.2f}"  # noqa: E731
        lines.append(f"| {m} | {f(w['mean_m'])} | {f(w['median_m'])} | {f(a['mean_m'])} | {f(a['median_m'])} |")
    return report, "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, title: str) -> Path:
    """OUT/plot.png: finishes with their 95 % intervals, and the finished runs' mean speed with
    its interval, per setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["setting"] for r in rows]
    y = np.arange(len(rows))
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.45 * len(rows) + 1.5), sharey=True)
    frac = np.array([r["finished"] / max(r["runs"], 1) for r in rows])
    ci = np.array([r["finished_ci95"] for r in rows]).reshape(-1, 2)
    axes[0].barh(y, frac, color="tab:blue", alpha=0.6)
    axes[0].errorbar(frac, y, xerr=np.maximum([frac - ci[:, 0], ci[:, 1] - frac], 0.0), fmt="none", ecolor="k", capsize=3)
    axes[0].set_xlim(0, 1)
    axes[0].set_xlabel("finished (95 % Wilson)")
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()  # the first setting on top, as in the table
    for k, r in enumerate(rows):
        m = r["mean_speed_mps"]
        if m is not None:
            axes[1].errorbar([m[0]], [k], xerr=np.maximum([[m[0] - m[1]], [m[2] - m[0]]], 0.0), fmt="o", color="tab:green", capsize=3)
    axes[1].set_xlabel("mean speed of the finished runs, m/s (95 % bootstrap)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    replace_output(path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    plt.close(fig)
    return path
