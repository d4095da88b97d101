"""Rotations in the project's conventions: NED world, FRD body, Hamilton (w, x, y, z)
quaternions of `world_from_body`, ZYX Euler angles (yaw, pitch, roll) in radians."""

from __future__ import annotations

import math

import numpy as np


def rot_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch_rad: float) -> np.ndarray:
    c, s = math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll_rad: float) -> np.ndarray:
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def matrix_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def euler_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a world_from_body matrix."""
    pitch = -math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return roll, pitch, yaw


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a world_from_body quaternion, without building the matrix."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_angle(angle_rad: float) -> float:
    """Into [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection of two convex polygons (N, 2) by Sutherland-Hodgman; either winding."""
    def area2(p: np.ndarray) -> float:
        return float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))

    sign = 1.0 if area2(clip) > 0 else -1.0
    out = list(subject)
    n = len(clip)
    for k in range(n):
        a, b = clip[k], clip[(k + 1) % n]
        edge = b - a
        inside = [sign * (edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0])) >= 0 for p in out]
        nxt = []
        for j in range(len(out)):
            p, q = out[j], out[(j + 1) % len(out)]
            ip, iq = inside[j], inside[(j + 1) % len(out)]
            if ip:
                nxt.append(p)
            if ip != iq:
                dp, dq = (p - a), (q - a)
                cp = edge[0] * dp[1] - edge[1] * dp[0]
                cq = edge[0] * dq[1] - edge[1] * dq[0]
                t = cp / (cp - cq)
                nxt.append(p + t * (q - p))
        out = nxt
        if not out:
            break
    return np.array(out) if out else np.zeros((0, 2))


def frame_silhouette_corners(near_px: np.ndarray, far_px: np.ndarray) -> np.ndarray:
    """The 8 corners (outer TL TR BR BL, inner TL TR BR BL) a gate frame with depth shows in
    the image, from the projections (8, 2) of its near and far faces' corners: each outer
    corner is the one of the two faces that reaches further out from the opening's centre; the
    opening is the overlap of the two faces' openings, and its corner is the overlap's vertex
    furthest along the corner's direction. Straight edges between projected corners are
    assumed (the lens bends them little over one gate)."""
    out = np.array(near_px, dtype=float, copy=True)
    centre = near_px[4:].mean(axis=0)
    for c in range(4):
        d = near_px[c] - centre
        if (far_px[c] - centre) @ d > (near_px[c] - centre) @ d:
            out[c] = far_px[c]
    opening = clip_convex(np.asarray(near_px[4:], dtype=float), np.asarray(far_px[4:], dtype=float))
    if len(opening) >= 3:
        for c in range(4):
            d = near_px[4 + c] - centre
            out[4 + c] = opening[int(np.argmax((opening - centre) @ d))]
    return out
