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
from racer.vision.preprocess import centre_crop_square, iou
from racer.vision.runtime import GateNetRuntime

EVAL_PX = 360


@dataclass(frozen=True)
class EvalResult:
    data: str
    model: str
    backend: str
    mean_iou: float
    n_images: int
    per_image: list[dict]

    def to_dict(self) -> dict:
        return {"data": self.data, "model": self.model, "backend": self.backend, "mean_iou": self.mean_iou,
                "n_images": self.n_images, "per_image": self.per_image}


def predict_mask(runtime: GateNetRuntime, image_rgb: np.ndarray, mask_shape: tuple[int, int]) -> np.ndarray:
    """Bool mask of `mask_shape` for a square-ish image: the image is padded to a square (if
    narrower than tall), run, and the prediction cropped back."""
    h, w = image_rgb.shape[:2]
    s = max(h, w)
    pad_x, pad_y = (s - w) // 2, (s - h) // 2
    square = cv2.copyMakeBorder(image_rgb, pad_y, s - h - pad_y, pad_x, s - w - pad_x, cv2.BORDER_CONSTANT, value=(0, 0, 0))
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
        per_image.append({"image": pair.image_path.name, "iou": iou(pred, truth)})
    scores = [p["iou"] for p in per_image]
    return EvalResult(str(data), str(runtime.path), runtime.backend, float(np.mean(scores)) if scores else float("nan"), len(scores), per_image)
