"""Snake-gate on the real AIRR images' hand-made masks (../shared/eval/real-gates): how far its
inner corners are from the hand-labelled ones. Evaluation only: nothing here is tuned on it.

The set's corners.csv has one row per labelled gate (`img_N.png,x1,y1,...,x4,y4`, the inner
corners TL, TR, BR, BL). Snake-gate reports the gate it finds (the nearest, by its histogram
start); it is scored against the labelled gate whose inner centroid is closest to its own, on
the inner corners it marks valid. The images are upright enough that the roll is taken as 0.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from racer._native import snake_gate
from racer.errors import RacerError
from racer.inputs import imread


@dataclass(frozen=True)
class RealCornerResult:
    images: int
    found: int
    matched: int
    errors_px: list[float]

    @property
    def median_px(self) -> float | None:
        return float(np.median(self.errors_px)) if self.errors_px else None

    def to_dict(self) -> dict:
        e = np.asarray(self.errors_px)
        return {"images": self.images, "found": self.found, "matched": self.matched, "corners": int(e.size),
                "median_px": self.median_px, "p75_px": float(np.percentile(e, 75)) if e.size else None,
                "within_5px_pct": float(100 * (e <= 5).mean()) if e.size else None}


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


def evaluate_real_corners(root: Path | str) -> RealCornerResult:
    root = Path(root)
    labels = read_corner_labels(root)
    errors: list[float] = []
    found = matched = images = 0
    for name, gates in sorted(labels.items()):
        mask = imread(root / "masks" / name.replace("img_", "mask_"), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            continue
        images += 1
        det = snake_gate(np.ascontiguousarray(mask), roll_rad=0.0)
        if not det.found:
            continue
        found += 1
        inner = np.asarray(det.corners)[4:]
        valid = np.asarray(det.valid, dtype=bool)[4:]
        if not valid.any():
            continue
        centre = inner[valid].mean(axis=0)
        truth = min(gates, key=lambda g: float(np.linalg.norm(g.mean(axis=0) - centre)))
        matched += 1
        errors += [float(e) for e in np.linalg.norm(inner - truth, axis=1)[valid]]
    return RealCornerResult(images, found, matched, errors)
