"""Rendered GateNet data sets: `racer dataset make OUT --n N [--seed S] [--format 3|4|5|6|7]`.

Formats: 1 had no colour randomisation, 2 no floor patches in other colours; 3 (GateNet v3 and
v4's) renders the flat look; 4 the textured "real" look (racer.sim.artwork: the AIRR print on
the gates, number signs, textured floor and walls, lattice truss, round lamps), three bright
halls more, the print randomised too, bloom, chromatic aberration and JPEG quality drawn per
sample, and each sample's sensor noise seeded by the sample itself, so that a resumed data set
is the same pixels (in format 3 the noise ran on per block: a run resumed mid-block drew other
noise). 5 is 4 with the real gates' structure: the frame's sides are aluminium truss, seen
through and not in the mask, so a gate's mask is its face's band, as the real images'
hand-made masks draw it, not the frame's silhouette (MASK_SHOWS); fiducial boards stand on the
floor beside the gates; floor glare has no darker rim. 6 (the default, GateNet versions 7 and 8's) is 5 with the
real boards' colour, a dark navy (racer.sim.scenery.NAVY, drawn per block between it and format
5's blue), halls randomised in greys rather than per channel, pools of coloured and blue light
on the walls, pillars lit in the hall's light or blue, and a white balance drawn per sample
(the real onboard frames are often cast blue). 7 is 6 with one block in about seven printed
without checkers, logo or panels, the board alone, as the flat look draws a gate (version 7
learnt that a plain blue band may be a lit wall); tried, it did not win the flat look back
(models/README.md). A format's pixels never change: older formats stay reproducible.

Layout on disk:

    OUT/dataset.json                 what was asked (n, seed, calibration) and the splits
    OUT/<split>/images/NNNNNN.jpg    1200x720 RGB frame as the camera saw it (JPEG, quality 95;
                                     format 4: 60-95, drawn per sample)
    OUT/<split>/masks/NNNNNN.png     1200x720 uint8 mask, 255 on the frame of every gate
    OUT/<split>/labels/NNNNNN.json   environment, track, camera, pose, and per gate the 8
                                     corner pixels (outer TL TR BR BL, inner TL TR BR BL) of the
                                     approach face (corners_px, the 3D model's points) and as the
                                     mask shows the frame with its depth (silhouette_px), with
                                     in_front / visible flags

<split> is train, val or test; a sample's split is fixed by its index, and each split renders
only its own environments (racer.sim.scenery.ENVIRONMENTS), so test environments never appear
in training. A sample is complete when its label exists (written last, atomically); `make` skips
complete samples, so an interrupted run resumes where it stopped and gives the same data.

Poses are those of a racing drone: approaching a gate from 1 to 20 m, off the centre line,
camera roughly towards it, banked up to 60 deg, pitched down up to 45 deg, moving up to 12 m/s
and turning (motion blur); one sample in ten is a random pose anywhere in the hall.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from racer.camera import CameraSet, FisheyeCamera, load_camera_set
from racer.errors import RacerError
from racer.inputs import imread
from racer.geometry import matrix_from_euler
from racer.outputs import json_text
from racer.sim.render import CameraPose, Effects, Renderer
from racer.sim.scenery import Environment, build_scene, environments, randomized, randomized_art
from racer.track import Track, load_track, shipped_tracks

FORMAT = 6  # what `make_dataset` renders unless asked for another
FORMATS = (3, 4, 5, 6, 7)
REAL_LOOK_OF_FORMAT = {4: 4, 5: 5, 6: 6, 7: 6}  # the real look each format renders (format 3: the flat look)


def mask_shows(data_format: int) -> str:
    """What a format's masks mark of a gate: "silhouette" (its face and sides, up to format 4)
    or "face" (its face's band, from format 5). A network learns it; the PnP must know it."""
    return "face" if data_format >= 5 else "silhouette"


def data_mask_shows(root: Path | str) -> str:
    """`mask_shows` of a data-set folder: from its dataset.json (before format 5 it has none:
    "silhouette"); a folder of images/ and masks/ (hand-made masks, which mark the face's
    band) is "face". An unreadable dataset.json is an error, never a guess."""
    root = Path(root)
    meta_path = root / "dataset.json"
    if not meta_path.exists():
        return "face" if (root / "images").is_dir() and (root / "masks").is_dir() else "silhouette"
    try:
        meta = json.loads(meta_path.read_text())
        shows = str(meta.get("mask_shows") or mask_shows(int(meta["format"])))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"{meta_path}: unreadable ({exc.__class__.__name__}); it says what the masks mark") from None
    if shows not in ("silhouette", "face"):
        raise DatasetError(f"{meta_path}: mask_shows {shows[:40]!r}: expected 'silhouette' or 'face'")
    return shows
SPLITS = ("train", "val", "test")
BLOCK = 50  # samples that share a track, environment and hall dressing (default)


class DatasetError(RacerError):
    """A data set folder is missing, incomplete or not in racer's format."""


def split_of(index: int, block: int = BLOCK) -> str:
    """80 % train, 10 % validation, 10 % test, interleaved by blocks of `block` samples."""
    k = (index // block) % 10
    return "train" if k < 8 else ("val" if k == 8 else "test")


@dataclass(frozen=True)
class Sample:
    index: int
    split: str
    image: np.ndarray
    mask: np.ndarray
    label: dict
    jpeg_quality: int = 95


def _paths(root: Path, index: int, block: int) -> tuple[Path, Path, Path]:
    split = split_of(index, block)
    name = f"{index:06d}"
    return root / split / "images" / f"{name}.jpg", root / split / "masks" / f"{name}.png", root / split / "labels" / f"{name}.json"


def sample_pose(rng: np.random.Generator, track: Track, camera: FisheyeCamera, hall_x: tuple[float, float], hall_y: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(world_from_body, body position, velocity, body rates, target gate or -1)."""
    if rng.random() < 0.1:
        pos = np.array([rng.uniform(*hall_x), rng.uniform(*hall_y), -rng.uniform(0.5, 4.0)])
        rot = matrix_from_euler(rng.uniform(-0.6, 0.6), rng.uniform(-0.8, 0.1), rng.uniform(-math.pi, math.pi))
        return rot, pos, rng.normal(0, 3.0, 3), rng.normal(0, 1.0, 3), -1
    gi = int(rng.integers(len(track.gates)))
    gate = track.gates[gi]
    d = math.exp(rng.uniform(math.log(1.0), math.log(20.0)))
    side = rng.uniform(-1, 1) * d * 0.6
    n = gate.normal_ned
    lateral = np.array([-n[1], n[0], 0.0])
    pos = gate.center_ned_m - d * n + side * lateral
    pos[2] = gate.center_ned_m[2] + rng.uniform(-1.0, 0.8)
    pos[2] = min(pos[2], -0.3)
    to_gate = gate.center_ned_m - pos
    bearing = math.atan2(to_gate[1], to_gate[0])
    cam_yaw = math.atan2(camera.body_from_camera[1, 2], camera.body_from_camera[0, 2])
    yaw = bearing - cam_yaw + rng.normal(0, math.radians(15))
    roll = float(np.clip(rng.normal(0, math.radians(25)), -math.radians(60), math.radians(60)))
    pitch = rng.uniform(-math.radians(45), math.radians(5))
    rot = matrix_from_euler(roll, pitch, yaw)
    speed = rng.uniform(0, 12.0)
    vel = speed * to_gate / max(np.linalg.norm(to_gate), 1e-6)
    rates = rng.normal(0, 1.2, 3)
    return rot, pos, vel, rates, gi


def render_sample(index: int, seed: int, cameras: CameraSet, tracks: list[Track], cache: dict, block_size: int = BLOCK,
                  randomize: bool = True, data_format: int = FORMAT) -> Sample:
    """Sample `index` of the data set with this seed and format: the same inputs give the same
    pixels."""
    if data_format not in FORMATS:
        raise DatasetError(f"data-set format {data_format} is not one racer renders ({', '.join(map(str, FORMATS))})")
    split = split_of(index, block_size)
    block = index // block_size
    brng = np.random.default_rng([seed, block])
    envs = environments(split, data_format)
    env: Environment = envs[int(brng.integers(len(envs)))]
    track = tracks[int(brng.integers(len(tracks)))]
    camera = cameras.cameras[int(brng.integers(len(cameras.cameras)))]
    if split == "train" and randomize:
        env = randomized(env, brng, grey=data_format >= 6)
        if data_format >= 4:
            env = randomized_art(env, brng, navy=data_format >= 6, plain=data_format >= 7)
    key = (block, env.name, track.name, camera.name, data_format)
    if cache.get("key") != key:
        scene = build_scene(track, env, seed=int(brng.integers(1 << 31)), look="real" if data_format >= 4 else "flat",
                            real_version=REAL_LOOK_OF_FORMAT.get(data_format, 4))
        cache["key"] = key
        cache["renderer"] = Renderer(camera, scene, seed=int(brng.integers(1 << 31)))
    renderer: Renderer = cache["renderer"]
    rng = np.random.default_rng([seed, index, 1])
    hall = renderer.scene.hall
    rot_b, pos_b, vel, rates_b, target = sample_pose(rng, track, camera, hall.x_m, hall.y_m)
    rot_c, pos_c = camera.world_from_camera(rot_b, pos_b)
    rates_c = camera.body_from_camera.T @ rates_b
    exposure = rng.uniform(*env.exposure)
    quality, noise_offset = 95, None
    if data_format >= 4:
        # the real halls' onboard frames are often over-exposed, now and then dark; lamps bloom,
        # the wide-angle lens fringes, the frames are compressed
        u = rng.random()
        exposure *= rng.uniform(1.4, 2.4) if u < 0.2 else (rng.uniform(0.4, 0.7) if u < 0.27 else 1.0)
        effects = Effects(exposure=float(exposure), exposure_s=cameras.timing.exposure_s, bloom=float(rng.uniform(0.0, 1.5)),
                          chromatic_px=float(rng.uniform(0.0, 2.5)))
        quality = int(rng.integers(60, 96))
        noise_offset = int(rng.integers(1 << 30))
        if data_format >= 6:  # a white balance: mostly cast blue, as the real frames are, else a few per cent either way
            if rng.random() < 0.6:
                wb = (rng.uniform(0.72, 1.0), rng.uniform(0.85, 1.05), rng.uniform(1.0, 1.35))
            else:
                wb = tuple(rng.uniform(0.92, 1.08, 3))
            effects = replace(effects, white_balance=tuple(float(v) for v in wb))
    else:
        if rng.random() < 0.1:
            exposure *= rng.choice([0.5, 2.2])  # strong lighting changes, over-exposure included
        effects = Effects(exposure=float(exposure), exposure_s=cameras.timing.exposure_s)
    frame = renderer.render(CameraPose(rot_c, pos_c, vel, rates_c), effects, noise_offset=noise_offset)
    label = {
        "format": data_format,
        "index": index,
        "environment": env.name,
        "track": track.name,
        "camera": camera.name,
        "target_gate": target,
        "world_from_camera": rot_c.tolist(),
        "camera_position_ned_m": pos_c.tolist(),
        "velocity_ned_mps": vel.tolist(),
        "exposure": float(exposure),
        "blur_px": frame.blur_px,
        "gates": [
            {
                "index": g.index,
                "name": g.name,
                "corners_px": frame.corners_px[g.index].round(3).tolist(),
                "silhouette_px": frame.silhouette_px[g.index].round(3).tolist(),
                "in_front": frame.corners_in_front[g.index].tolist(),
                "visible": frame.corners_visible[g.index].tolist(),
            }
            for g in track.gates
            if frame.corners_in_front[g.index].any()
        ],
    }
    if data_format >= 4:
        label.update({"bloom": effects.bloom, "chromatic_px": effects.chromatic_px, "jpeg_quality": quality})
    if data_format >= 6:
        label["white_balance"] = list(effects.white_balance)
    return Sample(index, split, frame.image, frame.mask, label, quality)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def make_dataset(root: Path, n: int, seed: int, calibration: str = "racer_ai", progress: Callable[[int], None] | None = None,
                 block: int = BLOCK, data_format: int = FORMAT) -> dict:
    """Renders samples 0..n-1 into `root`, skipping those already complete. Returns counts."""
    root = Path(root)
    meta_path = root / "dataset.json"
    if root.is_symlink():
        raise DatasetError(f"{root}: is a symbolic link; give the folder itself")
    if root.is_dir() and not meta_path.exists() and any(root.iterdir()):
        raise DatasetError(f"{root}: a folder with other files and no dataset.json; choose an empty or new folder (racer mixes no data set into your files)")
    cameras = load_camera_set(calibration)
    # the calibration is known by its content: the same file under another name resumes, an edited one does not
    cal_sha = hashlib.sha256(Path(cameras.source).read_bytes()).hexdigest()
    if data_format not in FORMATS:
        raise DatasetError(f"data-set format {data_format} is not one racer renders ({', '.join(map(str, FORMATS))})")
    meta = {"format": data_format, "mask_shows": mask_shows(data_format), "seed": seed, "calibration": calibration, "calibration_sha256": cal_sha, "n": n, "block": block,
            "splits": {s: [e.name for e in environments(s, data_format)] for s in SPLITS}}
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        same_cal = old.get("calibration_sha256") == cal_sha if "calibration_sha256" in old else old.get("calibration") == calibration
        if old.get("seed") != seed or old.get("format") != data_format or not same_cal or old.get("block", BLOCK) != block:
            raise DatasetError(f"{meta_path}: made with seed {old.get('seed')}, format {old.get('format')} and calibration {old.get('calibration')!r}"
                               f"{'' if same_cal else ' (other contents)'}; resuming needs the same (asked seed {seed}, format {data_format}, "
                               f"{calibration!r}); choose another folder")
        meta["n"] = max(n, int(old.get("n", 0)))
    for s in SPLITS:
        for sub in ("images", "masks", "labels"):
            (root / s / sub).mkdir(parents=True, exist_ok=True)
    _write_atomic(meta_path, json_text(meta, indent=1).encode())
    tracks = [load_track(t) for t in shipped_tracks()]
    cache: dict = {}
    made = skipped = 0
    for i in range(n):
        img_p, mask_p, label_p = _paths(root, i, block)
        if label_p.exists():
            skipped += 1
        else:
            s = render_sample(i, seed, cameras, tracks, cache, block, data_format=data_format)
            ok_i, jpg = cv2.imencode(".jpg", cv2.cvtColor(s.image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, s.jpeg_quality])
            ok_m, png = cv2.imencode(".png", s.mask)
            if not (ok_i and ok_m):
                raise DatasetError(f"{img_p}: could not encode the sample")
            _write_atomic(img_p, jpg.tobytes())
            _write_atomic(mask_p, png.tobytes())
            _write_atomic(label_p, json_text(s.label).encode())  # a corner that is not finite is null, never a bare NaN
            made += 1
        if progress:
            progress(1)
    return {"made": made, "skipped": skipped, "n": n}


@dataclass(frozen=True)
class ImageMaskPair:
    image_path: Path
    mask_path: Path


def list_pairs(root: Path, split: str | None = None) -> list[ImageMaskPair]:
    """Image/mask pairs of a folder in racer's format (one split, or all with None) or in the
    real-gate format (images/img_N.png with masks/mask_N.png)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: no such folder")
    if (root / "dataset.json").exists():
        pairs = []
        for s in [split] if split else list(SPLITS):
            for label in sorted((root / s / "labels").glob("*.json")):
                pairs.append(ImageMaskPair(root / s / "images" / f"{label.stem}.jpg", root / s / "masks" / f"{label.stem}.png"))
        return pairs
    images = root / "images"
    masks = root / "masks"
    if images.is_dir() and masks.is_dir():
        pairs = []
        for img in sorted(images.glob("*.png"), key=lambda p: (len(p.stem), p.stem)):
            m = masks / img.name.replace("img", "mask", 1)
            if m.exists():
                pairs.append(ImageMaskPair(img, m))
        if not pairs:
            raise DatasetError(f"{root}: images/ and masks/ hold no matching img_N.png / mask_N.png pairs")
        return pairs
    raise DatasetError(f"{root}: neither a racer data set (dataset.json) nor images/ + masks/ folders")


def read_pair(pair: ImageMaskPair) -> tuple[np.ndarray, np.ndarray]:
    """(RGB uint8 image, uint8 mask), or DatasetError naming the file."""
    img = imread(pair.image_path, cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"{pair.image_path}: not a readable image")
    mask = imread(pair.mask_path, cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise DatasetError(f"{pair.mask_path}: not a readable mask")
    if mask.shape != img.shape[:2]:
        raise DatasetError(f"{pair.mask_path}: mask is {mask.shape[1]}x{mask.shape[0]}, its image {img.shape[1]}x{img.shape[0]}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), mask


def iter_pairs(pairs: list[ImageMaskPair]) -> Iterator[tuple[ImageMaskPair, np.ndarray, np.ndarray]]:
    for p in pairs:
        img, mask = read_pair(p)
        yield p, img, mask
