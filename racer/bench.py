"""`racer bench latency`: the perception pipeline on rendered frames, stage by stage.

Frames are rendered first (not timed) from approach poses on austin in a test environment; the
pipeline then runs on each with the true attitude and a predicted position 0.3 m off (what an
estimator gives). Beside snake-gate it times the corner finder a user would reach for instead,
OpenCV contours (findContours + approxPolyDP), on the same masks, and scores both against the
rendered silhouette corners of the nearest whole gate (360x360 pixels).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from racer._native import snake_gate
from racer.camera import load_camera_set
from racer.geometry import euler_from_matrix
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import build_scene, environment
from racer.track import load_track
from racer.training.dataset import sample_pose
from racer.vision.contour_baseline import contour_corners
from racer.vision.pipeline import MASK_PX, STAGES, PerceptionPipeline, camera_roll_in_image
from racer.vision.runtime import GateNetRuntime

# The paper's figures on the Jetson Xavier (ms), beside each stage.
PAPER_MS = {"preprocess": None, "gatenet": 13.18, "derotation": 1.32, "snake_gate": 0.23, "gate_prior": 0.14, "pnp": 1.12, "total": 17.07}


@dataclass(frozen=True)
class RenderedCase:
    frame_rgb: np.ndarray
    attitude_rad: tuple[float, float, float]
    position_ned_m: np.ndarray
    predicted_ned_m: np.ndarray
    world_from_camera: np.ndarray
    gate_index: int
    silhouette_mask_px: np.ndarray | None  # (8, 2) at 360 of the nearest whole gate, if any


def render_cases(n: int, seed: int = 0, environment_name: str = "sunlit_atrium") -> list[RenderedCase]:
    cams = load_camera_set()
    cam = cams.active("right")
    track = load_track("austin")
    renderer = Renderer(cam, build_scene(track, environment(environment_name), seed=seed), seed=seed)
    rng = np.random.default_rng(seed)
    from racer.vision.pipeline import CropMap

    crop = CropMap.for_camera(cam)
    cases = []
    while len(cases) < n:
        rot_b, pos_b, vel, rates, target = sample_pose(rng, track, cam, renderer.scene.hall.x_m, renderer.scene.hall.y_m)
        if target < 0:
            continue
        rot_c, pos_c = cam.world_from_camera(rot_b, pos_b)
        frame = renderer.render(CameraPose(rot_c, pos_c, vel, cam.body_from_camera.T @ rates), Effects(exposure=1.1, exposure_s=cams.timing.exposure_s))
        truth = None
        best = None
        for g in track.gates:
            if frame.corners_visible[g.index].all():
                uv = crop.to_mask(frame.silhouette_px[g.index])
                if (uv >= 0).all() and (uv < MASK_PX).all():
                    d = float(np.linalg.norm(g.center_ned_m - pos_c))
                    if best is None or d < best[0]:
                        best, truth = (d, g.index), uv
        gate_index = best[1] if best else target
        cases.append(RenderedCase(frame.image, euler_from_matrix(rot_b), pos_b, pos_b + rng.normal(0, 0.3, 3), rot_c, gate_index, truth))
    return cases


def _stats(xs: list[float]) -> dict:
    if not xs:
        return {"median_ms": None, "p99_ms": None, "mean_ms": None, "n": 0}
    a = np.asarray(xs, dtype=float)
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "mean_ms": float(np.mean(a)), "n": len(xs)}


def corner_errors(corners: np.ndarray, valid: np.ndarray, truth: np.ndarray | None) -> list[float]:
    if truth is None:
        return []
    e = np.linalg.norm(corners - truth, axis=1)
    return [float(x) for x in e[valid & np.isfinite(e)]]


def latency(model: str | None = None, frames: int = 200, seed: int = 0, threads: int | None = None) -> dict:
    runtime = GateNetRuntime(model, threads=threads)
    cam = load_camera_set().active("right")
    track = load_track("austin")
    pipeline = PerceptionPipeline(runtime, cam)
    cases = render_cases(frames, seed)
    timings = {s: [] for s in STAGES}
    reads = []
    snake_err, contour_err = [], []
    snake_ms: dict[str, list[float]] = {"after_gatenet": [], "warm": []}
    contour_ms: dict[str, list[float]] = {"after_gatenet": [], "warm": []}
    measured = 0
    reasons: dict[str, int] = {}
    for case in cases[: min(10, len(cases))]:  # warm-up
        pipeline.process(case.frame_rgb, 0.0, track.gates[case.gate_index], case.attitude_rad, case.predicted_ned_m)
    for k, case in enumerate(cases):
        gate = track.gates[case.gate_index]
        pipeline.prior.reset(k * 1.0)
        res = pipeline.process(case.frame_rgb, k * 1.0, gate, case.attitude_rad, case.predicted_ned_m)
        for s in STAGES:
            if s in res.timings_ms:  # a stage that did not run (no gate, too few corners) has no time
                timings[s].append(res.timings_ms[s])
        reads.append(100.0 * res.pixels_read / res.mask_pixels)
        measured += res.measurement is not None
        reasons[res.reason.split(":")[0]] = reasons.get(res.reason.split(":")[0], 0) + 1
        # Corner accuracy and time of snake-gate and of the contour baseline on the same GateNet
        # mask. Each is timed twice: as the first call after a GateNet inference (as in the
        # pipeline, where the network has just pushed the caller's code and data out of the
        # caches) and right after, warm (the algorithm alone).
        roll = camera_roll_in_image(case.world_from_camera)
        mask, _, _ = pipeline.gate_mask(case.frame_rgb)
        t0 = time.perf_counter()
        det = snake_gate(mask, roll_rad=roll)
        t1 = time.perf_counter()
        snake_gate(mask, roll_rad=roll)
        snake_ms["after_gatenet"].append((t1 - t0) * 1e3)
        snake_ms["warm"].append((time.perf_counter() - t1) * 1e3)
        if det.found:
            snake_err += corner_errors(det.corners, np.asarray(det.valid), case.silhouette_mask_px)
        mask, _, _ = pipeline.gate_mask(case.frame_rgb)
        t0 = time.perf_counter()
        corners, valid = contour_corners(mask, roll)
        t1 = time.perf_counter()
        contour_corners(mask, roll)
        contour_ms["after_gatenet"].append((t1 - t0) * 1e3)
        contour_ms["warm"].append((time.perf_counter() - t1) * 1e3)
        contour_err += corner_errors(corners, valid, case.silhouette_mask_px)
    total = _stats(timings["total"])
    return {
        "frames": len(cases),
        "backend": runtime.backend,
        "model": str(runtime.path),
        "threads": runtime.threads,
        "stages": {s: _stats(timings[s]) for s in STAGES},
        "rate_hz": 1000.0 / total["mean_ms"],
        "pixels_read_pct": float(np.median(reads)),
        "measurements": measured,
        "reasons": reasons,
        "snake_gate_corner_error_px": {"median": float(np.median(snake_err)) if snake_err else None, "n": len(snake_err)},
        "snake_gate_ms": {k: _stats(v) for k, v in snake_ms.items()},
        "baseline": {
            "name": "OpenCV findContours + approxPolyDP",
            "median_ms": float(np.median(contour_ms["after_gatenet"])),
            "p99_ms": float(np.percentile(contour_ms["after_gatenet"], 99)),
            "warm_median_ms": float(np.median(contour_ms["warm"])),
            "corner_error_px": {"median": float(np.median(contour_err)) if contour_err else None, "n": len(contour_err)},
        },
        "paper_ms": PAPER_MS,
    }


def print_table(r: dict, echo=print) -> None:  # noqa: ANN001
    threads = f", {r['threads']} thread{'s' if r['threads'] != 1 else ''}" if r.get("threads") else ""
    echo(f"perception pipeline on {r['frames']} rendered frames, GateNet on {r['backend']}{threads} ({r['model']})")
    echo(f"{'stage':12s} {'median ms':>10s} {'p99 ms':>8s} {'mean ms':>8s} {'frames':>7s} {'paper (Xavier)':>15s}")
    for s in STAGES:
        st = r["stages"][s]
        paper = r["paper_ms"].get(s)
        note = f"{paper:.2f}" if paper is not None else "-"
        if s == "snake_gate":
            note += f" (+{r['paper_ms']['derotation']:.2f} de-rotation)"
        if st["n"] == 0:
            echo(f"{s:12s} {'-':>10s} {'-':>8s} {'-':>8s} {0:7d} {note:>15s}")
            continue
        echo(f"{s:12s} {st['median_ms']:10.3f} {st['p99_ms']:8.3f} {st['mean_ms']:8.3f} {st['n']:7d} {note:>15s}")
    echo(f"pipeline rate {r['rate_hz']:.0f} Hz; snake-gate read {r['pixels_read_pct']:.2f} % of the mask's pixels; {r['measurements']} of {r['frames']} frames gave a measurement")
    echo("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(r["reasons"].items(), key=lambda kv: -kv[1])))
    b = r["baseline"]
    se, be = r["snake_gate_corner_error_px"], b["corner_error_px"]
    fmt = lambda e: "-" if e["median"] is None else f"{e['median']:.2f} px (n={e['n']})"  # noqa: E731
    sm = r["snake_gate_ms"]
    echo(f"corners, median error: snake-gate {fmt(se)}; {b['name']} {fmt(be)}")
    echo(f"corners, median time right after GateNet: snake-gate {sm['after_gatenet']['median_ms']:.3f} ms, {b['name']} {b['median_ms']:.3f} ms "
         f"({b['median_ms'] / sm['after_gatenet']['median_ms']:.1f}x); warm: {sm['warm']['median_ms']:.3f} ms vs {b['warm_median_ms']:.3f} ms "
         f"({b['warm_median_ms'] / sm['warm']['median_ms']:.1f}x)")
