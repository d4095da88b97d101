"""Rendering speed: milliseconds per 1200x720 frame of the active camera, on one core.

Poses are drawn as for the data sets (approaches to austin's gates at 1-20 m, banked, moving);
three environments from sparse to cluttered; the flat look and the textured "real" look (AIRR
artwork, textured floor and walls); with all camera effects (exposure, motion blur, vignetting,
noise) and with none. A table, not a timed test.

    .venv/bin/python benches/bench_render.py [--frames N]
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from racer.camera import load_camera_set
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import build_scene, environment
from racer.track import load_track
from racer.training.dataset import sample_pose


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cv2.setNumThreads(1)
    cam = load_camera_set().active("right")
    track = load_track("austin")
    print(f"rendering 1200x720 frames on one core, {args.frames} poses each (target: 10 ms or less)")
    print(f"{'environment':18s} {'look':5s} {'effects':8s} {'median ms':>10s} {'p90 ms':>8s} {'max ms':>8s} {'quads':>6s}")
    for name, look in [(n, k) for n in ("littleton_dome", "washington_hall", "night_expo") for k in ("flat", "real")]:
        scene = build_scene(track, environment(name), seed=1, look=look)
        r = Renderer(cam, scene, seed=2)
        rng = np.random.default_rng(0)
        poses = []
        for _ in range(args.frames):
            rot_b, pos_b, vel, rates, _g = sample_pose(rng, track, cam, scene.hall.x_m, scene.hall.y_m)
            rot_c, pos_c = cam.world_from_camera(rot_b, pos_b)
            poses.append(CameraPose(rot_c, pos_c, vel, cam.body_from_camera.T @ rates))
        for label, eff in (("all", Effects(exposure=1.2)), ("none", Effects(blur=False, noise=False, vignette=False))):
            r.render(poses[0], eff)
            ts = []
            for p in poses:
                t0 = time.perf_counter()
                r.render(p, eff)
                ts.append((time.perf_counter() - t0) * 1e3)
            print(f"{name:18s} {look:5s} {label:8s} {np.median(ts):10.2f} {np.percentile(ts, 90):8.2f} {max(ts):8.2f} {len(r._verts):6d}")


if __name__ == "__main__":
    main()
