"""The paper's training augmentation: random affine transforms, HSV jitter and artificial motion
blur. Geometry moves image and mask together; colour and blur touch the image only. Pure numpy
and OpenCV, seeded by the caller's generator."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AugmentParams:
    rotate_deg: float = 15.0
    scale: tuple[float, float] = (0.8, 1.25)
    translate_frac: float = 0.1
    hue_shift: float = 8.0  # OpenCV hue units (0..180)
    saturation: tuple[float, float] = (0.7, 1.3)
    value: tuple[float, float] = (0.6, 1.4)
    blur_probability: float = 0.5
    blur_size_px: tuple[int, int] = (5, 15)  # at the paper's 360 px input, scaled to ours
    flip: bool = True


def affine_matrix(rng: np.random.Generator, p: AugmentParams, src_px: int, dst_px: int) -> np.ndarray:
    """2x3 matrix from a src_px square to a dst_px square: random rotation about the centre,
    scale, translation (and mirror), on top of the plain resize."""
    angle = rng.uniform(-p.rotate_deg, p.rotate_deg)
    s = rng.uniform(*p.scale) * dst_px / src_px
    m = cv2.getRotationMatrix2D((src_px / 2, src_px / 2), angle, s)
    m[:, 2] += (dst_px - src_px) / 2 + rng.uniform(-p.translate_frac, p.translate_frac, size=2) * dst_px
    if p.flip and rng.random() < 0.5:
        m = np.array([[-1.0, 0.0, dst_px], [0.0, 1.0, 0.0]]) @ np.vstack([m, [0.0, 0.0, 1.0]])
    return m


def motion_blur_kernel(size_px: int, angle_rad: float) -> np.ndarray:
    """A square size x size averaging kernel along a line at `angle_rad` (the paper's blur)."""
    k = np.zeros((size_px, size_px), dtype=np.float32)
    c = (size_px - 1) / 2
    dx, dy = math.cos(angle_rad) * c, math.sin(angle_rad) * c
    cv2.line(k, (int(round(c - dx)), int(round(c - dy))), (int(round(c + dx)), int(round(c + dy))), 1.0, 1)
    return k / k.sum()


def hsv_jitter(image_rgb: np.ndarray, rng: np.random.Generator, p: AugmentParams) -> np.ndarray:
    hsv = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2HSV).astype(np.float32)
    hsv[..., 0] = (hsv[..., 0] + rng.uniform(-p.hue_shift, p.hue_shift)) % 180
    hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(*p.saturation), 0, 255)
    hsv[..., 2] = np.clip(hsv[..., 2] * rng.uniform(*p.value), 0, 255)
    return cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)


def augment(image_rgb: np.ndarray, mask: np.ndarray, out_px: int, rng: np.random.Generator, p: AugmentParams = AugmentParams()) -> tuple[np.ndarray, np.ndarray]:
    """(image uint8 out_px^2 x 3, mask bool out_px^2) from a square image and its 0/255 mask."""
    src = image_rgb.shape[0]
    m = affine_matrix(rng, p, src, out_px)
    img = cv2.warpAffine(image_rgb, m, (out_px, out_px), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    msk = cv2.warpAffine(mask, m, (out_px, out_px), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT) >= 128
    img = hsv_jitter(img, rng, p)
    if rng.random() < p.blur_probability:
        size = int(rng.integers(p.blur_size_px[0], p.blur_size_px[1] + 1))
        size = max(3, int(round(size * out_px / 360)) | 1)
        img = cv2.filter2D(img, -1, motion_blur_kernel(size, rng.uniform(0, math.pi)))
    return img, msk
