"""Snake-gate's inner corners on a real-gate folder (../shared/eval/real-gates), scored against
its hand-labelled ones: on the hand-made masks (`evaluate_real_corners`) or on GateNet's
(`racer eval pipeline`). Evaluation only: nothing here is tuned on it.

The set's corners.csv has one row per labelled gate (`img_N.png,x1,y1,...,x4,y4`, the inner
corners TL, TR, BR, BL). Snake-gate (with its edge-line refinement, as in flight) reports the
gate it finds (the nearest, by its histogram start); it is scored against the labelled gate
whose inner centroid is closest to its own, on the inner corners it marks valid. The images are
upright enough that the roll is taken as 0.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from racer._native import snake_gate
from racer.errors import RacerError
from racer.inputs import imread
from racer.vision.pipeline import MASK_PX, gate_mask
from racer.vision.preprocess import pad_to_square
from racer.vision.runtime import GateNetRuntime

WITHIN_PX = 5.0


@dataclass(frozen=True)
class RealCornerResult:
    images: int  # images with labels that could be read
    found: int  # snake-gate found a gate
    matched: int  # ... with at least one valid inner corner, scored against the nearest label
    errors_px: list[float]  # one per valid inner corner of a matched detection

    @property
    def median_px(self) -> float | None:
        return float(np.median(self.errors_px)) if self.errors_px else None

    @property
    def corners_valid_pct(self) -> float | None:
        """Valid inner corners out of 4 per image."""
        return 100.0 * len(self.errors_px) / (4 * self.images) if self.images else None

    def to_dict(self) -> dict:
        e = np.asarray(self.errors_px)
        return {"images": self.images, "found": self.found, "matched": self.matched, "corners": int(e.size),
                "corners_valid_pct": self.corners_valid_pct, "median_px": self.median_px,
                "p75_px": float(np.percentile(e, 75)) if e.size else None,
                "within_5px_pct": float(100 * (e <= WITHIN_PX).mean()) if e.size else None}


def read_corner_labels(root: Path | str) -> dict[str, list[np.ndarray]]:
    root = Path(root)
    labels: dict[str, list[np.ndarray]] = {}
    try:
        with open(root / "corners.csv", newline="") as f:
            for k, row in enumerate(csv.reader(f), start=1):
                if not row:
                    continue
                if len(row) != 9:
                    raise RacerError(f"{root / 'corners.csv'}: line {k}: expected an image name and 8 numbers, got {len(row)} fields")
                labels.setdefault(row[0], []).append(np.array([float(v) for v in row[1:]]).reshape(4, 2))
    except FileNotFoundError:
        raise RacerError(f"{root}: no corners.csv") from None
    return labels


def score_inner_corners(detection, gates: list[np.ndarray]) -> np.ndarray | None:  # noqa: ANN001 - a SnakeGateDetection
    """Errors (px) of a detection's valid inner corners against the labelled gate nearest to
    them; None when it found nothing valid."""
    if not detection.found:
        return None
    inner = np.asarray(detection.corners)[4:]
    valid = np.asarray(detection.valid, dtype=bool)[4:] & np.isfinite(inner).all(axis=1)
    if not valid.any():
        return None
    centre = inner[valid].mean(axis=0)
    truth = min(gates, key=lambda g: float(np.linalg.norm(g.mean(axis=0) - centre)))
    return np.linalg.norm(inner - truth, axis=1)[valid]


def evaluate_corners(root: Path | str, mask_for: Callable[[Path], np.ndarray | None]) -> RealCornerResult:
    """Snake-gate on `mask_for(image_path)` (uint8, gate at 128 or more, the image's size;
    None: it could not be read, an error) for every labelled image of a real-gate folder."""
    root = Path(root)
    labels = read_corner_labels(root)
    if not labels:
        raise RacerError(f"{root / 'corners.csv'}: no labelled gate")
    errors: list[float] = []
    found = matched = images = 0
    for name, gates in sorted(labels.items()):
        mask = mask_for(root / "images" / name)
        if mask is None:
            raise RacerError(f"{root}: {name} (listed in corners.csv): its image or mask is not a readable image")
        images += 1
        det = snake_gate(np.ascontiguousarray(mask), roll_rad=0.0)
        found += bool(det.found)
        e = score_inner_corners(det, gates)
        if e is None:
            continue
        matched += 1
        errors += [float(v) for v in e]
    return RealCornerResult(images, found, matched, errors)


def hand_mask(image_path: Path) -> np.ndarray | None:
    """The hand-made mask beside an image of a real-gate folder (masks/mask_N.png)."""
    return imread(image_path.parent.parent / "masks" / image_path.name.replace("img_", "mask_"), cv2.IMREAD_GRAYSCALE)


def evaluate_real_corners(root: Path | str) -> RealCornerResult:
    """Snake-gate on the hand-made masks: the corner finder's own share of the error."""
    return evaluate_corners(root, hand_mask)


def gatenet_masks(runtime: GateNetRuntime) -> Callable[[Path], np.ndarray | None]:
    """GateNet's mask of each image, made as in flight (`pipeline.gate_mask`: the network's
    probability quantised to uint8 and resized to MASK_PX), on the image padded to a square
    and cropped back. A non-finite output is an empty mask."""

    def mask_for(image_path: Path) -> np.ndarray | None:
        bgr = imread(image_path)
        if bgr is None:
            return None
        h, w = bgr.shape[:2]
        square, pad_x, pad_y = pad_to_square(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        mask, _, _ = gate_mask(runtime, square)
        if mask.size == 0:
            return np.zeros((h, w), np.uint8)
        s = square.shape[0]
        if s != MASK_PX:
            mask = cv2.resize(mask, (s, s), interpolation=cv2.INTER_LINEAR)
        return mask[pad_y : pad_y + h, pad_x : pad_x + w]

    return mask_for


def evaluate_pipeline(root: Path | str, runtime: GateNetRuntime) -> dict:
    """`racer eval pipeline`: snake-gate on GateNet's masks, and on the hand-made ones for
    reference."""
    return {"data": str(root), "model": str(runtime.path), "backend": runtime.backend,
            "gatenet": evaluate_corners(root, gatenet_masks(runtime)).to_dict(),
            "hand_masks": evaluate_real_corners(root).to_dict()}
