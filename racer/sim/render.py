"""Renders what a Racer AI camera sees, with the exact gate mask and corner labels.

How: every quad of the scene is moved into the camera frame, clipped against the near plane in
3D, its edges cut into short pieces (a straight edge is a curve through the fisheye lens), each
piece end projected through the calibration's distortion (Rust, racer._native.project_quads),
and the resulting polygon filled by the pixel-centre rule (racer._native.fill_polygons), far
objects first (painter's algorithm); both native calls release the GIL, so a render on a
worker thread leaves the GIL to GateNet's thread most of its time. Because the polygons
are drawn in the distorted image directly, there is no undistorted intermediate image and no
remap: the mask is as exact as the polygon edges (see tests/test_render.py, IoU >= 0.99 against
per-pixel ray casting).

The id buffer holds, per pixel, 0 (no gate), the gate index + 1 of the frame seen there, or 255
for a solid that is not a gate frame (feet, pillars). The gate mask is the frame of every gate.

Then the camera effects, cheap ones only so that a frame takes a few milliseconds on one core:
exposure (per quad colour, saturating: over-exposure), bloom and lateral chromatic aberration
(off unless asked: data sets ask), motion blur along the image motion during the exposure (a
line kernel), vignetting and sensor noise (pre-drawn noise, shifted per frame).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from racer._native import blur_passes, fill_polygons, fill_textured, frame_silhouette_px, project_quads, vignette_and_noise
from racer.camera import FisheyeCamera
from racer.sim.scenery import QuadKind, Scene

NEAR_M = 0.05
MAX_SEGMENT_PX = 12.0  # edges are cut until each piece spans at most about this many pixels
NEAR_PIECES = 64  # pieces an edge for quads cut by the near plane
OCCLUDER_ID = 255
_NEIGHBOURS = np.array([(dv, du) for dv in (-1, 0, 1) for du in (-1, 0, 1)])  # a corner and the 8 pixels around it
BLOOM_LEVEL = 220  # ours: bytes above this glow (lamps, glare, over-exposed boards)


@dataclass(frozen=True)
class CameraPose:
    world_from_camera: np.ndarray  # 3x3
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray | None = None  # for motion blur
    rate_camera_radps: np.ndarray | None = None  # angular velocity in the camera frame


@dataclass(frozen=True)
class Effects:
    """Camera effects of one frame; all off gives the bare geometry (tests)."""

    exposure: float = 1.0
    blur: bool = True
    noise: bool = True
    vignette: bool = True
    exposure_s: float = 0.004
    bloom: float = 0.0  # glow around what is brighter than BLOOM_LEVEL, this strong (0: none)
    chromatic_px: float = 0.0  # lateral colour fringe at the image corners: red out, blue in, px (0: none)
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # gains on R, G, B before the pixels clip (a colour cast)


@dataclass(frozen=True)
class Frame:
    image: np.ndarray  # (H, W, 3) uint8 RGB
    gate_ids: np.ndarray  # (H, W) uint8: 0 none, k + 1 gate k, 255 other solid
    corners_px: np.ndarray  # (G, 8, 2): outer TL TR BR BL, inner TL TR BR BL, approach face
    corners_visible: np.ndarray  # (G, 8) bool: in front, inside the image and not hidden
    corners_in_front: np.ndarray  # (G, 8) bool
    blur_px: float
    _silhouette: Callable[[], np.ndarray] = field(repr=False, compare=False, default=lambda: np.zeros((0, 8, 2)))

    @cached_property
    def silhouette_px(self) -> np.ndarray:
        """(G, 8, 2): the same corners of the frame as the mask shows it (computed on first use:
        data sets need it, flying does not)."""
        return self._silhouette()

    @property
    def mask(self) -> np.ndarray:
        """(H, W) uint8, 255 on the frame of every gate, 0 elsewhere."""
        return cv2.inRange(self.gate_ids, 1, OCCLUDER_ID - 1)

    def gates_in_view(self) -> list[int]:
        return [int(g) for g in np.flatnonzero(self.corners_visible.any(axis=1))]


def _fill(image: np.ndarray, points: np.ndarray, lengths: np.ndarray, values: np.ndarray) -> None:
    """Fills polygons of `lengths` points each, one after the other in `points`, in order with
    the pixel-centre rule (racer._native.fill_polygons)."""
    if not len(lengths):
        return
    fill_polygons(image, np.ascontiguousarray(points), _starts(lengths), np.ascontiguousarray(values))


def _starts(lengths: np.ndarray) -> np.ndarray:
    """Where each polygon begins in the points, and the end: the natives' `starts`."""
    starts = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=starts[1:])
    return starts


class Renderer:
    """Draws a scene through one camera. One instance per camera; not thread-safe."""

    def __init__(self, camera: FisheyeCamera, scene: Scene, seed: int = 0) -> None:
        self.camera = camera
        self.scene = scene
        h, w = camera.height_px, camera.width_px
        rng = np.random.default_rng(seed)
        self._rng = rng
        self._noise_rows = h + 97
        noise = rng.normal(0.0, scene.environment.noise_std, size=(self._noise_rows, w, 3))
        self._noise_pos = np.clip(noise, 0, 255).astype(np.uint8)
        self._noise_neg = np.clip(-noise, 0, 255).astype(np.uint8)
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - camera.cx_px) / (w / 2)) ** 2 + ((yy - camera.cy_px) / (w / 2)) ** 2
        vig = np.clip(1.0 - 0.25 * r2, 0.4, 1.0)
        self._vignette = np.repeat((vig * 255).astype(np.uint8)[:, :, None], 3, axis=2)
        self._unit_gain = np.full((h, w, 3), 255, dtype=np.uint8)  # x * 255 / 255: unchanged
        self._zeros = np.zeros((h, w, 3), dtype=np.uint8)
        self._corners_world = np.concatenate([g.corners_ned_m() for g in scene.gates]).reshape(-1, 3)
        self._corners_far_world = np.concatenate([g.corners_ned_m(+1) for g in scene.gates]).reshape(-1, 3)
        self._limit = (w - 0.5, h - 0.5)
        # Every quad of the scene in one set of arrays; object k + 1 owns _obj_slices[k + 1]
        # (slice 0 is the hall).
        objs = (scene.background, *scene.objects)
        self._verts = np.concatenate([o.verts for o in objs])
        self._colour = np.concatenate([o.colour for o in objs])
        self._normal = np.concatenate([o.normal for o in objs])
        self._one_sided = np.concatenate([o.one_sided for o in objs])
        self._min_px = np.concatenate([o.min_px for o in objs])
        self._texture = np.concatenate([o.texture for o in objs])
        self._tex_frame = np.concatenate([o.tex_frame for o in objs])
        self._repeat = np.concatenate([o.repeat for o in objs])
        self._cutout = np.concatenate([o.cutout for o in objs])
        self._textures = [list(levels) for levels in scene.textures]
        # a textured quad seen edge-on has no texture map: it is drawn in its texture's mean colour
        self._tex_mean = np.array([lv[-1].reshape(-1, 3).mean(axis=0) for lv in self._textures]).reshape(-1, 3)
        ids = []
        for o in objs:
            gate_id = o.gate_index + 1 if 0 <= o.gate_index < OCCLUDER_ID - 1 else OCCLUDER_ID
            ids.append(np.where(o.kind == QuadKind.GATE_FRAME, gate_id, np.where(o.kind == QuadKind.OCCLUDER, OCCLUDER_ID, 0)))
        self._id_value = np.concatenate(ids).astype(np.int64)
        bounds = np.cumsum([0] + [len(o.verts) for o in objs])
        self._obj_slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self._obj_center = np.array([o.center_ned_m for o in scene.objects]).reshape(-1, 3)
        self._obj_radius = np.array([max(o.radius_m, 0.1) for o in scene.objects])

    # -- geometry -------------------------------------------------------------------------

    # -- drawing ----------------------------------------------------------------------------

    def render(self, pose: CameraPose, effects: Effects = Effects(), noise_offset: int | None = None) -> Frame:
        """The image and its labels: the gate-id buffer (masks) and every gate's corners."""
        return self._draw(pose, effects, noise_offset, labels=True)

    def render_image(self, pose: CameraPose, effects: Effects = Effects(), noise_offset: int | None = None) -> np.ndarray:
        """The image alone, the same pixels as `render` (and the same draw from the noise
        stream): a flying camera needs no labels, and the id buffer and the corners' visibility
        are about a fifth of a flat frame's time."""
        return self._draw(pose, effects, noise_offset, labels=False)

    def _draw(self, pose: CameraPose, effects: Effects, noise_offset: int | None, labels: bool):  # noqa: ANN202 - Frame, or the image alone
        cam = self.camera
        h, w = cam.height_px, cam.width_px
        rot = np.asarray(pose.world_from_camera, dtype=float)
        pos = np.asarray(pose.position_ned_m, dtype=float)
        gain = effects.exposure * np.asarray(effects.white_balance, dtype=float)
        image = np.empty((h, w, 3), dtype=np.uint8)
        sky = np.clip(np.asarray(self.scene.environment.ceiling, dtype=float) * gain, 0, 255)
        cv2.rectangle(image, (0, 0), (w - 1, h - 1), sky.tolist(), -1)

        # Draw order: the hall, then objects from far to near, each in its own quad order.
        dist = np.linalg.norm(self._obj_center - pos, axis=1)
        size_px = cam.fx_px * self._obj_radius / np.maximum(dist, 1e-3)
        order = [self._obj_slices[0]] + [self._obj_slices[k + 1] for k in np.argsort(-dist)]
        idx = np.concatenate([np.arange(s.start, s.stop) for s in order])
        obj_size = np.concatenate([np.full(self._obj_slices[0].stop, np.inf)] + [np.full(s.stop - s.start, size_px[k]) for k, s in zip(np.argsort(-dist), order[1:])])
        keep = self._min_px[idx] <= obj_size
        one = self._one_sided[idx]
        facing = np.einsum("nk,nk->n", self._normal[idx], pos - self._verts[idx, 0]) > 0
        keep &= facing | ~one
        idx = idx[keep]
        points, starts = project_quads(np.ascontiguousarray((self._verts[idx] - pos) @ rot), cam.lens, NEAR_M, MAX_SEGMENT_PX, NEAR_PIECES, self._limit)
        lengths = np.diff(starts)
        drawn = lengths >= 3  # the others are empty: behind, off the image
        sel = idx[drawn]
        if self._textures and (self._texture[sel] >= 0).any():
            self._fill_textured(image, points, lengths[drawn], sel, rot, pos, gain)
        else:
            colours = np.clip(self._colour[sel] * gain + 0.5, 0, 255).astype(np.uint8)
            _fill(image, points, lengths[drawn], colours)
        if labels:
            ids = np.zeros((h, w), dtype=np.uint8)
            solid = drawn & (self._id_value[idx] != 0)
            _fill(ids, points[np.repeat(solid, lengths)], lengths[solid], self._id_value[idx[solid]].astype(np.uint8)[:, None])
            corners_px, in_front, visible = self._corners(rot, pos, ids)
        if effects.bloom > 0:
            _bloom(image, effects.bloom)
        if effects.chromatic_px > 0:
            self._chromatic(image, effects.chromatic_px)
        blur_px = 0.0
        if effects.blur:
            blur_px = self._motion_blur(image, pose, effects.exposure_s)
        if effects.vignette or effects.noise:
            # one native pass, byte for byte cv2.multiply(scale=1/255), cv2.add, cv2.subtract
            gain = self._vignette if effects.vignette else self._unit_gain
            if effects.noise:
                # the noise image's rows from the caller's offset (a data set's sample seeds its
                # own), else the next of the renderer's stream
                r = int(self._rng.integers(0, self._noise_rows - h)) if noise_offset is None else int(noise_offset) % (self._noise_rows - h)
                add, sub = self._noise_pos[r : r + h], self._noise_neg[r : r + h]
            else:
                add = sub = self._zeros
            vignette_and_noise(image, gain, add, sub)
        if not labels:
            return image
        return Frame(image, ids, corners_px, visible, in_front, blur_px, lambda: self._silhouette(rot, pos, corners_px, in_front))

    def _fill_textured(self, image: np.ndarray, points: np.ndarray, lengths: np.ndarray, sel: np.ndarray, rot: np.ndarray, pos: np.ndarray,
                       gain: np.ndarray) -> None:
        """The quads `sel` (drawn in this order), textured ones through their texture: each
        one's homography maps a pixel's camera ray to its texture coordinates (rust/raster)."""
        tex = self._texture[sel].copy()
        frame = self._tex_frame[sel]
        m = np.empty((len(sel), 3, 3))
        m[:, :, 0] = frame[:, 1] @ rot  # s axis, camera frame
        m[:, :, 1] = frame[:, 2] @ rot  # t axis
        m[:, :, 2] = (frame[:, 0] - pos) @ rot  # origin
        textured = tex >= 0
        scale = np.linalg.norm(m, axis=1).prod(axis=1)
        det = np.linalg.det(m)
        usable = textured & np.isfinite(det) & (np.abs(det) > 1e-9 * np.maximum(scale, 1e-300))
        homography = np.zeros((len(sel), 9), np.float32)
        if usable.any():
            homography[usable] = np.linalg.inv(m[usable]).reshape(-1, 9)
        colour = self._colour[sel] * gain
        tint = (colour / 255.0).astype(np.float32)
        flat = colour.copy()
        flat[textured] = self._tex_mean[tex[textured]] * tint[textured]
        tex[textured & ~usable] = -1
        starts = _starts(lengths)
        cutout = self._cutout[sel] & (tex >= 0)
        fill_textured(image, np.ascontiguousarray(points), starts, tex, homography, tint, np.ascontiguousarray(self._repeat[sel]),
                      np.ascontiguousarray(cutout), np.clip(flat + 0.5, 0, 255).astype(np.uint8), self._textures, self.camera.pixel_rays)

    def _corners(self, rot: np.ndarray, pos: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels of every gate's 8 corners; a corner is visible when it is in front, inside
        the image and its own gate's frame is drawn within one pixel of it (not hidden)."""
        h, w = ids.shape
        g = len(self.scene.gates)
        pc = (self._corners_world - pos) @ rot
        uv, imaged = self.camera.project(pc)
        front = (pc[:, 2] > NEAR_M) & imaged
        ui, vi = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
        inside = front & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        own = np.repeat(np.arange(1, g + 1), 8)
        vs = np.clip(vi[:, None] + _NEIGHBOURS[:, 0], 0, h - 1)
        us = np.clip(ui[:, None] + _NEIGHBOURS[:, 1], 0, w - 1)
        visible = inside & (ids[vs, us] == own[:, None]).any(axis=1)
        return uv.reshape(g, 8, 2), front.reshape(g, 8), visible.reshape(g, 8)

    def _silhouette(self, rot: np.ndarray, pos: np.ndarray, near_px: np.ndarray, in_front: np.ndarray) -> np.ndarray:
        """Corners of every frame as its silhouette shows them (rust/gate_prior's silhouette
        of the near and far faces' projections)."""
        if self.scene.face_masks:  # the sides are not in the mask: it shows the near face
            return near_px.copy()
        g = len(self.scene.gates)
        pc = (self._corners_far_world - pos) @ rot
        far_px, _ = self.camera.project(pc)
        far_px = far_px.reshape(g, 8, 2)
        out = near_px.copy()
        for k in range(g):
            if not in_front[k].all() or (pc.reshape(g, 8, 3)[k, :, 2] <= NEAR_M).any():
                continue
            out[k] = frame_silhouette_px(np.ascontiguousarray(near_px[k]), np.ascontiguousarray(far_px[k]))
        return out

    def _chromatic(self, image: np.ndarray, corner_px: float) -> None:
        """Lateral chromatic aberration: red scaled out and blue in about the principal point,
        by `corner_px` at the image corner (in place)."""
        cam = self.camera
        h, w = image.shape[:2]
        k = corner_px / math.hypot(max(cam.cx_px, w - cam.cx_px), max(cam.cy_px, h - cam.cy_px))
        for ch, scale in ((0, 1.0 + k), (2, 1.0 - k)):
            m = np.array([[scale, 0.0, cam.cx_px * (1 - scale)], [0.0, scale, cam.cy_px * (1 - scale)]])
            image[:, :, ch] = cv2.warpAffine(np.ascontiguousarray(image[:, :, ch]), m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def _motion_blur(self, image: np.ndarray, pose: CameraPose, exposure_s: float) -> float:
        """Blurs along the image motion of the image centre during the exposure; returns the
        blur length in pixels (0 when under 1.5 px, then nothing is done)."""
        cam = self.camera
        flow = np.zeros(2)
        if pose.rate_camera_radps is not None:
            wx, wy, _wz = pose.rate_camera_radps
            # A point on the axis moves opposite to the rotation: du = -fx wy... (OpenCV frame)
            flow += np.array([cam.fx_px * wy, -cam.fy_px * wx])
        if pose.velocity_ned_mps is not None:
            v_cam = np.asarray(pose.velocity_ned_mps) @ pose.world_from_camera
            # Sideways motion seen at a typical gate distance of 4 m.
            flow += np.array([-cam.fx_px * v_cam[0], -cam.fy_px * v_cam[1]]) / 4.0
        length = float(np.linalg.norm(flow) * exposure_s)
        if length < 1.5:
            return 0.0
        _line_blur(image, flow / np.linalg.norm(flow), length)
        return length


def _bloom(image: np.ndarray, strength: float) -> None:
    """In place: what is brighter than BLOOM_LEVEL spreads a glow around it, a tight one and a
    wide halo, computed at an eighth of the size (lamps, glare, over-exposed prints)."""
    h, w = image.shape[:2]
    small = cv2.resize(image, (max(1, w // 8), max(1, h // 8)), interpolation=cv2.INTER_AREA)
    bright = cv2.subtract(small, np.full_like(small, BLOOM_LEVEL))
    glow = cv2.addWeighted(cv2.GaussianBlur(bright, (0, 0), 1.5), strength, cv2.GaussianBlur(bright, (0, 0), 6.0), strength * 0.6, 0.0)
    cv2.add(image, cv2.resize(glow, (w, h), interpolation=cv2.INTER_LINEAR), dst=image)


def _line_blur(image: np.ndarray, direction: np.ndarray, length_px: float) -> None:
    """In place: averages the image along `direction` over `length_px` pixels, by repeated
    halving (average with a copy shifted by 1, 2, 4, ... steps), which builds a uniform line
    kernel of 2^k taps in k passes instead of a dense n x n convolution. The strips a shift
    uncovers average with themselves, so they keep their pixels (rust/raster's effects)."""
    passes = max(1, math.ceil(math.log2(length_px)))
    step = length_px / 2**passes
    blur_passes(image, [tuple(int(round(c * step * 2**k)) for c in direction) for k in range(passes)])
