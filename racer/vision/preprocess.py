"""Pre-processing exactly as the paper: centre-crop the 1200x720 frame to 720x720, resize to the
network input. No torch here: the flight path uses it too."""

from __future__ import annotations

import cv2
import numpy as np


def centre_crop_square(image: np.ndarray) -> np.ndarray:
    """The central square of an image (a view, no copy): 1200x720 -> 720x720."""
    h, w = image.shape[:2]
    s = min(h, w)
    y0, x0 = (h - s) // 2, (w - s) // 2
    return image[y0 : y0 + s, x0 : x0 + s]


def pad_to_square(image: np.ndarray) -> tuple[np.ndarray, int, int]:
    """An image narrower (or shorter) than square, centred on black to a square; and the
    padding added on the left and on the top (the real-gate set's 315-360 px wide images)."""
    h, w = image.shape[:2]
    s = max(h, w)
    pad_x, pad_y = (s - w) // 2, (s - h) // 2
    if pad_x == 0 and pad_y == 0 and h == w:
        return image, 0, 0
    border = (0,) * (image.shape[2] if image.ndim == 3 else 1)
    return cv2.copyMakeBorder(image, pad_y, s - h - pad_y, pad_x, s - w - pad_x, cv2.BORDER_CONSTANT, value=border), pad_x, pad_y


def to_network(image_rgb: np.ndarray, size_px: int) -> np.ndarray:
    """uint8 RGB frame (H, W, 3) to the network input (1, 3, size, size) float32 in [0, 1]."""
    crop = centre_crop_square(image_rgb)
    # Area averaging by whole factors of two first (fast), then to the size (4.5x in one
    # INTER_AREA step takes three times as long).
    while crop.shape[0] >= 2 * size_px and crop.shape[0] % 2 == 0:
        crop = cv2.resize(crop, (crop.shape[1] // 2, crop.shape[0] // 2), interpolation=cv2.INTER_AREA)
    small = cv2.resize(crop, (size_px, size_px), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(small.transpose(2, 0, 1)[None], dtype=np.float32) * np.float32(1.0 / 255.0)


def mask_to_size(mask: np.ndarray, size_px: int, crop: bool = True) -> np.ndarray:
    """uint8 0/255 mask to a bool mask of size_px x size_px (area-averaged, then >= half)."""
    m = centre_crop_square(mask) if crop else mask
    small = cv2.resize(m, (size_px, size_px), interpolation=cv2.INTER_AREA)
    return small >= 128


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two bool masks; 1.0 when both are empty."""
    union = np.count_nonzero(pred | truth)
    if union == 0:
        return 1.0
    return float(np.count_nonzero(pred & truth)) / union
