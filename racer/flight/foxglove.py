"""Messages in Foxglove's well-known schemas (JSON encoding), so that Foxglove opens a flight
log with no set-up: poses and transforms for truth and estimate, the gates as a scene, camera
frames and GateNet masks as compressed images, the corners as image annotations, failsafes in
the log panel. The schemas are Foxglove's own (MIT), shipped in racer/data/foxglove.

Frames: `world_ned` is racer's NED world; `map` above it is ENU (z up), the frame Foxglove's
3D panel shows the right way up; `truth_body` and `estimate_body` are the FRD body.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np

from racer._native import base64 as b64
from racer.geometry import quat_from_matrix

SCHEMA_DIR = Path(__file__).resolve().parent.parent / "data" / "foxglove"
POINTS, LINE_LOOP = 1, 2  # foxglove.PointsAnnotationType
LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4  # foxglove.LogLevel
# map (ENU) from world_ned: x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned; as a quaternion w, x, y, z
ENU_FROM_NED_Q = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)


@cache
def schema(name: str) -> bytes:
    """The JSON schema of foxglove.<name>."""
    return (SCHEMA_DIR / f"{name}.json").read_bytes()


def stamp(t_s: float) -> dict:
    ns = max(0, int(round(t_s * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _q(q_wxyz) -> dict:  # noqa: ANN001
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def _v(p) -> dict:  # noqa: ANN001
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _rgba(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def pose_in_frame(t_s: float, position_ned_m, q_wxyz) -> dict:  # noqa: ANN001
    return {"timestamp": stamp(t_s), "frame_id": "world_ned", "pose": {"position": _v(position_ned_m), "orientation": _q(q_wxyz)}}


def frame_transform(t_s: float, parent: str, child: str, translation, q_wxyz) -> dict:  # noqa: ANN001
    return {"timestamp": stamp(t_s), "parent_frame_id": parent, "child_frame_id": child, "translation": _v(translation), "rotation": _q(q_wxyz)}


def map_transform(t_s: float) -> dict:
    return frame_transform(t_s, "map", "world_ned", (0.0, 0.0, 0.0), ENU_FROM_NED_Q)


def compressed_image(t_s: float, frame_id: str, data: bytes, fmt: str) -> dict:
    return {"timestamp": stamp(t_s), "frame_id": frame_id, "data": b64(data).decode("ascii"), "format": fmt}


def corner_annotations(t_s: float, corners_px: np.ndarray, usable: np.ndarray, measured: bool) -> dict:
    """The gate's eight corners after the gate-prior (usable ones green, others red) and its
    inner opening as a loop when all four inner corners are usable."""
    ts = stamp(t_s)
    pts = [{"x": float(u), "y": float(v)} for u, v in corners_px if math.isfinite(u) and math.isfinite(v)]
    colors = [_rgba(0.1, 0.9, 0.2) if ok else _rgba(0.9, 0.1, 0.1) for (u, v), ok in zip(corners_px, usable) if math.isfinite(u) and math.isfinite(v)]
    ann = []
    if pts:
        ann.append({"timestamp": ts, "type": POINTS, "points": pts, "outline_color": _rgba(1, 1, 1), "outline_colors": colors,
                    "fill_color": _rgba(0, 0, 0, 0), "thickness": 8.0})
    inner = corners_px[4:8]
    if usable[4:8].all() and np.isfinite(inner).all():
        ann.append({"timestamp": ts, "type": LINE_LOOP, "points": [{"x": float(u), "y": float(v)} for u, v in inner],
                    "outline_color": _rgba(0.1, 0.9, 0.2) if measured else _rgba(1.0, 0.8, 0.0), "outline_colors": [],
                    "fill_color": _rgba(0, 0, 0, 0), "thickness": 2.0})
    return {"timestamp": ts, "circles": [], "points": ann, "texts": []}


def gates_scene(t_s: float, gates, namespace: str, rgba: tuple[float, float, float, float]) -> dict:  # noqa: ANN001 - racer.track.Gate
    """Each gate's four frame bars as cubes, in world_ned."""
    entities = []
    for g in gates:
        q = quat_from_matrix(g.world_from_gate)
        cubes = []
        for centre_g, half in zip(*g.bars_gate_m()):
            c = g.center_ned_m + g.world_from_gate @ centre_g
            cubes.append({"pose": {"position": _v(c), "orientation": _q(q)}, "size": _v(2 * half), "color": _rgba(*rgba)})
        entities.append({"timestamp": stamp(t_s), "frame_id": "world_ned", "id": f"{namespace}/{g.name}", "lifetime": {"sec": 0, "nsec": 0},
                         "frame_locked": True, "metadata": [{"key": "gate", "value": g.name}], "arrows": [], "cubes": cubes, "spheres": [],
                         "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": []})
    return {"deletions": [], "entities": entities}


def log_line(t_s: float, level: int, message: str) -> dict:
    return {"timestamp": stamp(t_s), "level": level, "message": message, "name": "racer", "file": "", "line": 0}
