"""`racer eval features`: the paper's GateNet feature study (Fig. S1) on rendered gates.

What the gate's print contributes to the segmentation: one gate seen head-on (small random
offsets, rolls and yaws) in the two test halls GateNet never trains in, at gate scales from
0.1 to 1 (1: the outer corners at the edges of the 360 px network frame, as the paper defines
it), with the checkers and logos faded from 0 to 100 % transparency together, and with the
checkers removed, the logos replaced by ones the network never saw, and the logos removed.
IoU is on the studied gate alone: other gates in view are left out of prediction and truth.

The paper reports (qualitatively, Fig. S1): removing checkers or logos leaves local gaps,
swapped logos change nothing, and IoU breaks down at about 80 % transparency at most scales,
at 60 % at scale 0.1.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from racer.camera import load_camera_set
from racer.geometry import matrix_from_euler
from racer.sim.artwork import GateArt
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import REAL_LOOK_VERSION, build_scene, environment
from racer.track import load_track
from racer.training.evaluate import EVAL_PX
from racer.vision.preprocess import centre_crop_square, iou
from racer.vision.runtime import GateNetRuntime

SCALES = (0.1, 0.25, 0.5, 0.75, 1.0)
TRANSPARENCIES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
HALLS = ("sunlit_atrium", "night_expo")
OWN_LOGO = "TUD"  # a logo the training never draws (racer.sim.artwork.LOGOS are)
VARIANTS = {
    "AIRR print": GateArt(),
    "no checkers": GateArt(checker_alpha=0.0),
    "own logos": GateArt(logo=OWN_LOGO),
    "no logos": GateArt(logo=""),
}
GATE = 3  # austin's gate the camera faces


def _faded(art: GateArt, transparency: float) -> GateArt:
    return replace(art, checker_alpha=art.checker_alpha * (1 - transparency), logo_alpha=art.logo_alpha * (1 - transparency))


def study(runtime: GateNetRuntime, per_cell: int = 8, seed: int = 0) -> dict:
    """Mean IoU per (scale, transparency) and per (variant, scale)."""
    cams = load_camera_set()
    cam = cams.active("right")
    track = load_track("austin")
    gate = track.gates[GATE]
    rng = np.random.default_rng(seed)
    crop_px = min(cam.width_px, cam.height_px)
    cam_yaw = math.atan2(cam.body_from_camera[1, 2], cam.body_from_camera[0, 2])
    tilt = math.atan2(-cam.body_from_camera[2, 2], math.hypot(cam.body_from_camera[0, 2], cam.body_from_camera[1, 2]))
    # a silhouette model is scored on format 4's gates, a face model on the latest real look's
    # (from look 6 on, the real boards' navy: GateNet version 6, trained on look 5's blue boards,
    # scores lower here than its card's study, which drew look 5)
    real_version = 4 if runtime.config is not None and runtime.config.mask_shows == "silhouette" else REAL_LOOK_VERSION
    poses = []
    for _ in range(per_cell):
        poses.append((rng.uniform(-0.1, 0.1, 2), math.radians(rng.uniform(-10, 10)), math.radians(rng.uniform(-8, 8)), HALLS[len(poses) % len(HALLS)],
                      int(rng.integers(1 << 30))))

    def scores(art: GateArt) -> list[float]:
        """Mean IoU at every scale for one print (each pose's hall built once)."""
        by_scale: list[list[float]] = [[] for _ in SCALES]
        for offset, roll, yaw, hall, hall_seed in poses:
            renderer = Renderer(cam, build_scene(track, replace(environment(hall), art=art), seed=hall_seed, look="real", real_version=real_version), seed=hall_seed)
            for k, scale in enumerate(SCALES):
                d = cam.fx_px * gate.outer_size_m / (scale * crop_px)  # the outer width across `scale` of the crop
                n = gate.normal_ned
                lateral = np.array([-n[1], n[0], 0.0])
                pos = gate.center_ned_m - d * n + offset[0] * d * lateral + np.array([0.0, 0.0, offset[1] * d])
                rot_b = matrix_from_euler(roll, -tilt, gate.yaw_rad - cam_yaw + yaw)  # pitched so that the camera's axis is level
                rot_c, pos_c = cam.world_from_camera(rot_b, pos)
                frame = renderer.render(CameraPose(rot_c, pos_c), Effects(exposure=1.2))
                ids = cv2.resize(centre_crop_square(frame.gate_ids), (EVAL_PX, EVAL_PX), interpolation=cv2.INTER_NEAREST)
                pred = cv2.resize(runtime.probabilities(frame.image), (EVAL_PX, EVAL_PX), interpolation=cv2.INTER_LINEAR) >= 0.5
                others = (ids > 0) & (ids != GATE + 1) & (ids != 255)
                by_scale[k].append(iou(pred & ~others, ids == GATE + 1))
        return [float(np.mean(v)) for v in by_scale]

    by_transparency = [scores(_faded(GateArt(), t)) for t in TRANSPARENCIES]
    grid = [[by_transparency[j][i] for j in range(len(TRANSPARENCIES))] for i in range(len(SCALES))]
    variants = {name: scores(art) for name, art in VARIANTS.items()}
    return {"model": str(runtime.path), "backend": runtime.backend, "per_cell": per_cell, "halls": list(HALLS), "scales": list(SCALES),
            "transparencies": list(TRANSPARENCIES), "iou_by_scale_and_transparency": grid, "iou_by_variant_and_scale": variants}
