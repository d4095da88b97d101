"""The corner finder a user would reach for instead of snake-gate: OpenCV contours.

findContours on the thresholded mask, the largest outer contour and its largest hole, each
simplified by approxPolyDP to a quadrilateral; corners ordered TL, TR, BR, BL by angle around
the centroid after undoing the roll. Kept as the baseline of `racer bench latency`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def _quad(contour: np.ndarray) -> np.ndarray | None:
    peri = cv2.arcLength(contour, True)
    for eps in (0.02, 0.04, 0.06, 0.1):
        approx = cv2.approxPolyDP(contour, eps * peri, True)
        if len(approx) == 4:
            return approx.reshape(4, 2).astype(float)
    return None


def _order(quad: np.ndarray, roll_rad: float) -> np.ndarray:
    """TL, TR, BR, BL in the roll-corrected frame."""
    c = quad.mean(axis=0)
    d = quad - c
    cr, sr = math.cos(-roll_rad), math.sin(-roll_rad)
    u = cr * d[:, 0] - sr * d[:, 1]
    v = sr * d[:, 0] + cr * d[:, 1]
    ang = np.arctan2(v, u)  # TL is near -135 deg, TR -45, BR 45, BL 135
    targets = np.radians([-135.0, -45.0, 45.0, 135.0])
    out = np.empty((4, 2))
    used = set()
    for k, t in enumerate(targets):
        diff = np.abs((ang - t + math.pi) % (2 * math.pi) - math.pi)
        for j in np.argsort(diff):
            if j not in used:
                used.add(j)
                out[k] = quad[j]
                break
    return out


def contour_corners(mask: np.ndarray, roll_rad: float = 0.0, threshold: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(8, 2) corners (outer TL TR BR BL, inner TL TR BR BL; NaN where none) and validity."""
    # one OpenCV pass to 0/255 (numpy's compare and cast took two, and three times as long on
    # uint8); a uint8 mask is gate at ceil(threshold * 255), as for snake-gate
    level = math.ceil(threshold * 255) if mask.dtype == np.uint8 else threshold
    binary = cv2.compare(mask, level, cv2.CMP_GE)
    contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    corners = np.full((8, 2), np.nan)
    valid = np.zeros(8, dtype=bool)
    if not contours or hierarchy is None:
        return corners, valid
    h = hierarchy[0]
    outers = [k for k in range(len(contours)) if h[k][3] < 0]
    best = max(outers, key=lambda k: cv2.contourArea(contours[k]))
    q = _quad(contours[best])
    if q is not None:
        corners[:4] = _order(q, roll_rad)
        valid[:4] = True
    holes = [k for k in range(len(contours)) if h[k][3] == best]
    if holes:
        hole = max(holes, key=lambda k: cv2.contourArea(contours[k]))
        q = _quad(contours[hole])
        if q is not None:
            corners[4:] = _order(q, roll_rad)
            valid[4:] = True
    return corners, valid
