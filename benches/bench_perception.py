"""Perception's accuracy in flight: rendered lockstep flights on vision, every frame that gave a
fix scored against the simulator's truth at its exposure. Corners the gate-prior accepted as
snake-gate found them, against the exact near face's and the frame's silhouette's (outer and
inner apart); the fixes' position error by the gate's distance; and each fix solved again
from the same corners at the true attitude with every corner and with one wrong corner left
out (racer.vision.pnp OUTLIER_ABOVE_PX), the PnP's part alone. What to decide a perception
change on: thousands of frames, where a flight campaign's finishes move by chance. A table,
not a timed test.

    .venv/bin/python benches/bench_perception.py [--flights austin:0-3,climb:3000-3003,random:3000-3003] [--tuning racer]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from racer._native import frame_silhouette_px
from racer.camera import load_camera_set
from racer.control.tuning import load_tuning
from racer.errors import GeometryError
from racer.estimation.params import EstimatorParams
from racer.flight.onboard import OnboardRecorder
from racer.geometry import euler_from_matrix, matrix_from_quat
from racer.messages import POS, QUAT, T
from racer.sim.scenery import environment, track_hall
from racer.sim.vehicle import load_vehicle
from racer.simflight import fly_sim
from racer.track import load_track, track_from_text
from racer.trackgen import KINDS, generate
from racer.vision.pipeline import PerceptionPipeline
from racer.vision.pnp import solve
from racer.vision.runtime import GateNetRuntime

BANDS_M = ((0, 4), (4, 6), (6, 8), (8, 11), (11, 15), (15, math.inf))


class Collect(OnboardRecorder):
    """Keeps the truth and, of each frame that gave a fix, what perception made of it."""

    def __init__(self) -> None:
        self.truth_rows: list[np.ndarray] = []
        self.frames: list[tuple] = []
        self.results: list = []  # the PerceptionResult of each frame that gave a fix

    def truth(self, samples) -> None:  # noqa: ANN001 - TruthSamples
        self.truth_rows.append(np.array(samples.rows, copy=True))

    def record(self, topic: str, t_s: float, rec: dict) -> None:
        pass

    def vision(self, frame, result) -> None:  # noqa: ANN001 - CameraFrame, PerceptionResult
        m = result.measurement
        if m is not None:
            self.frames.append((frame.camera, frame.t_exposure_s, np.array(result.corners_px), result.accepted_bits, m.gate_index,
                                np.array(m.position_ned_m), m.distance_m))
            self.results.append(result)


def truth_at(rows: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and attitude (world from body) at t_s, between the 200 Hz samples."""
    k = int(np.clip(np.searchsorted(rows[:, T], t_s), 1, len(rows) - 1))
    a, b = rows[k - 1], rows[k]
    w = float(np.clip((t_s - a[T]) / max(b[T] - a[T], 1e-9), 0.0, 1.0))
    qa, qb = a[QUAT], b[QUAT] * (1.0 if np.dot(a[QUAT], b[QUAT]) >= 0 else -1.0)
    q = (1 - w) * qa + w * qb
    return (1 - w) * a[POS] + w * b[POS], matrix_from_quat(q / np.linalg.norm(q))


def fly(spec: str, seed: int, tuning: str, cameras, runtime) -> tuple[Collect, object, str]:  # noqa: ANN001
    track = load_track(spec) if spec not in KINDS else track_from_text(generate(spec, 8, seed), f"generated {spec}")
    rec = Collect()
    r = fly_sim(track, load_vehicle(), load_tuning(tuning if spec in KINDS else "s5"), seed, state="vision", params=EstimatorParams.load(),
                cameras=cameras, environment=environment(track_hall(track.name)), runtime=runtime, log=rec)
    return rec, track, r.summary()["end"]


def score(rec: Collect, track, cameras) -> dict[str, list]:  # noqa: ANN001 - Track, CameraSet
    rows = np.concatenate(rec.truth_rows)
    out: dict[str, list] = {"outer near": [], "outer silhouette": [], "inner near": [], "inner silhouette": [], "fix": []}
    for name, t, corners, accepted_bits, gate_index, position, distance in rec.frames:
        cam, gate = cameras.camera(name), track.gates[gate_index]
        pos, wfb = truth_at(rows, t)
        wfc, cam_pos = cam.world_from_camera(wfb, pos)
        near_c, far_c = (np.asarray(gate.near_corners_ned_m) - cam_pos) @ wfc, (np.asarray(gate.far_corners_ned_m) - cam_pos) @ wfc
        out["fix"].append((distance, float(np.linalg.norm(position[:2] - pos[:2]))))
        if (near_c[:, 2] < 0.3).any() or (far_c[:, 2] < 0.3).any():
            continue
        near, _ = cam.project(near_c)
        far, _ = cam.project(far_c)
        silhouette = frame_silhouette_px(np.ascontiguousarray(near), np.ascontiguousarray(far))
        seen = np.array([(accepted_bits >> i) & 1 for i in range(8)], dtype=bool)  # as snake-gate found them
        for i in np.flatnonzero(seen):
            part = "outer" if i < 4 else "inner"
            out[f"{part} near"].append(float(np.linalg.norm(corners[i] - near[i])))
            out[f"{part} silhouette"].append(float(np.linalg.norm(corners[i] - silhouette[i])))
    return out


def resolve(rec: Collect, track, cameras, runtime) -> list[tuple]:  # noqa: ANN001 - Track, CameraSet, GateNetRuntime
    """Each fix's corners solved again as the pipeline solved them (which corners, the yaw held
    or free), from the true attitude and position, with every corner and with one wrong corner
    left out: (distance, error with all, error left out, whether one was left out)."""
    rows = np.concatenate(rec.truth_rows)
    ref = PerceptionPipeline.for_map(runtime, cameras.cameras[0], track)  # the flight's settings
    out = []
    for (name, t, *_), result in zip(rec.frames, rec.results):
        pos, wfb = truth_at(rows, t)
        roll, pitch, yaw = euler_from_matrix(wfb)
        usable, hold_yaw = ref.pnp_corners(result.usable, result.accepted_bits, result.corrected_bits)
        gate = track.gates[result.measurement.gate_index]
        try:
            m = [solve(t, gate, cameras.camera(name), result.corners_px, usable, roll, pitch, pos, yaw, ref.mask_shows, ref.silhouette_corners,
                       hold_yaw=hold_yaw, drop_outlier=drop) for drop in (False, True)]
        except GeometryError:
            continue
        out.append((m[1].distance_m, *(float(np.linalg.norm(f.position_ned_m[:2] - pos[:2])) for f in m), m[1].dropped_corner is not None))
    return out


def parse_flights(text: str) -> list[tuple[str, int]]:
    flights = []
    for part in text.split(","):
        spec, _, seeds = part.partition(":")
        lo, _, hi = seeds.partition("-")
        flights += [(spec, s) for s in range(int(lo), int(hi or lo) + 1)]
    return flights


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", default="austin:0-3,climb:3000-3003,random:3000-3003", help="TRACK_OR_KIND:SEED-SEED, comma-separated")
    ap.add_argument("--tuning", default="racer", help="for the generated tracks (austin flies S.5)")
    args = ap.parse_args()
    cameras, runtime = load_camera_set(), GateNetRuntime(None, threads=1)
    total: dict[str, list] = {}
    ends, resolved = [], []
    for spec, seed in parse_flights(args.flights):
        rec, track, end = fly(spec, seed, args.tuning, cameras, runtime)
        ends.append(end)
        for k, v in score(rec, track, cameras).items():
            total.setdefault(k, []).extend(v)
        resolved += resolve(rec, track, cameras, runtime)
    n_frames = len(total["fix"])
    print(f"perception in flight: {len(ends)} flights ({sum(e == 'finished' for e in ends)} finished), {n_frames} frames with a fix")
    print(f"{'corners as found (full-frame px)':34s} {'n':>7s} {'median':>7s} {'p75':>7s} {'p90':>7s} {'<5 px':>7s} {'>15 px':>7s}")
    for k in ("outer near", "outer silhouette", "inner near", "inner silhouette"):
        e = np.asarray(total[k])
        print(f"{k:34s} {len(e):7d} {np.median(e):7.2f} {np.percentile(e, 75):7.2f} {np.percentile(e, 90):7.2f} {np.mean(e < 5):7.1%} {np.mean(e > 15):7.1%}")
    fix = np.asarray(total["fix"])
    print(f"{'fix position error (m), by distance':34s} {'n':>7s} {'median':>7s} {'p75':>7s} {'p90':>7s} {'>1 m':>7s}")
    for lo, hi in BANDS_M:
        e = fix[(fix[:, 0] >= lo) & (fix[:, 0] < hi), 1]
        if len(e):
            print(f"{f'  {lo}-{hi} m':34s} {len(e):7d} {np.median(e):7.2f} {np.percentile(e, 75):7.2f} {np.percentile(e, 90):7.2f} {np.mean(e > 1):7.1%}")
    r = np.asarray(resolved, dtype=float).reshape(-1, 4)
    print(f"the same corners solved again at the true attitude (m): every corner | one wrong corner left out ({np.mean(r[:, 3]):.1%} of fixes lose one)")
    print(f"{'  by distance':34s} {'n':>7s} {'median':>7s} {'p90':>7s} {'>0.4 m':>7s} | {'median':>7s} {'p90':>7s} {'>0.4 m':>7s}")
    for lo, hi in BANDS_M:
        e = r[(r[:, 0] >= lo) & (r[:, 0] < hi)]
        if len(e):
            cols = " | ".join(f"{np.median(x):7.2f} {np.percentile(x, 90):7.2f} {np.mean(x > 0.4):7.1%}" for x in (e[:, 1], e[:, 2]))
            print(f"{f'  {lo}-{hi} m':34s} {len(e):7d} {cols}")


if __name__ == "__main__":
    main()
