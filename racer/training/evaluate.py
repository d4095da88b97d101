"""`racer eval gatenet`: mean IoU of a GateNet model on a data set folder.

Two folder formats: racer's own (`racer dataset make`; one split, `test` by default) and the
real-gate set's (images/img_N.png with masks/mask_N.png, already cropped around the centre and
scaled to 360 px tall, some narrower than wide). IoU is measured at 360x360, the paper's mask
resolution: racer frames are centre-cropped and their masks area-resized to 360; real-gate images
narrower than tall are padded to a square for the network and the padding is left out of the
IoU. Probabilities are resized bilinearly and thresholded at 0.5. An image with no gate and no
prediction scores 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from racer.training.dataset import DatasetError, list_pairs, read_pair
from racer.vision.preprocess import centre_crop_square, iou, pad_to_square
from racer.vision.runtime import GateNetRuntime

EVAL_PX = 360
# `--by scale` bins: the largest gate's height in the 360 px evaluation frame (ours: octaves
# from 1/8 of the frame, about where a gate stops being a few pixels wide).
SCALE_BINS_PX = (45, 90, 180)


def gate_height_px(truth: np.ndarray) -> int:
    """Height of the largest gate (connected component) of a bool mask's gate pixels; 0 for none."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(truth.astype(np.uint8), connectivity=8)
    if n <= 1:
        return 0
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return int(stats[largest, cv2.CC_STAT_HEIGHT])


def scale_bin(height_px: int) -> str:
    if height_px == 0:
        return "no gate"
    lo = 0
    for hi in SCALE_BINS_PX:
        if height_px < hi:
            return f"{lo}-{hi} px"
        lo = hi
    return f">={lo} px"


def by_scale(per_image: list[dict]) -> list[dict]:
    """Mean IoU per gate-size bin, smallest first (bins with no image left out)."""
    order = ["no gate"] + [scale_bin(b - 1) for b in SCALE_BINS_PX] + [scale_bin(SCALE_BINS_PX[-1])]
    out = []
    for name in order:
        scores = [p["iou"] for p in per_image if scale_bin(p["gate_px"]) == name]
        if scores:
            out.append({"scale": name, "n_images": len(scores), "mean_iou": float(np.mean(scores))})
    return out


@dataclass(frozen=True)
class EvalResult:
    data: str
    model: str
    backend: str
    mean_iou: float
    n_images: int
    per_image: list[dict]  # image, iou, gate_px (the largest gate's height at EVAL_PX)

    def to_dict(self) -> dict:
        return {"data": self.data, "model": self.model, "backend": self.backend, "mean_iou": self.mean_iou,
                "n_images": self.n_images, "by_scale": by_scale(self.per_image), "per_image": self.per_image}


def predict_mask(runtime: GateNetRuntime, image_rgb: np.ndarray, mask_shape: tuple[int, int]) -> np.ndarray:
    """Bool mask of `mask_shape` for a square-ish image: the image is padded to a square (if
    narrower than tall), run, and the prediction cropped back."""
    h, w = image_rgb.shape[:2]
    square, pad_x, pad_y = pad_to_square(image_rgb)
    s = square.shape[0]
    small = cv2.resize(square, (runtime.input_size_px, runtime.input_size_px), interpolation=cv2.INTER_AREA)
    x = np.ascontiguousarray(small.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
    prob = runtime.infer(x)
    big = cv2.resize(prob, (s, s), interpolation=cv2.INTER_LINEAR)[pad_y : pad_y + h, pad_x : pad_x + w]
    return cv2.resize(big, (mask_shape[1], mask_shape[0]), interpolation=cv2.INTER_LINEAR) >= 0.5


def evaluate(runtime: GateNetRuntime, data: Path, split: str = "test") -> EvalResult:
    data = Path(data)
    racer_format = (data / "dataset.json").exists()
    pairs = list_pairs(data, split if racer_format else None)
    if not pairs:  # a mean over nothing is no result
        raise DatasetError(f"{data}: the {split} split holds no images (a small data set has none there; see dataset.json)")
    per_image = []
    for pair in pairs:
        image, mask = read_pair(pair)
        if racer_format:
            image = centre_crop_square(image)
            truth = cv2.resize(centre_crop_square(mask), (EVAL_PX, EVAL_PX), interpolation=cv2.INTER_AREA) >= 128
            image = cv2.resize(image, (EVAL_PX, EVAL_PX), interpolation=cv2.INTER_AREA)
        else:
            truth = mask >= 128
        pred = predict_mask(runtime, image, truth.shape)
        per_image.append({"image": pair.image_path.name, "iou": iou(pred, truth), "gate_px": gate_height_px(truth)})
    scores = [p["iou"] for p in per_image]
    return EvalResult(str(data), str(runtime.path), runtime.backend, float(np.mean(scores)) if scores else float("nan"), len(scores), per_image)
