"""What the simulated cameras look at: the race hall and its gates as flat quads.

Everything is a quad (four world points, a colour, a kind). The renderer draws them with the
painter's algorithm: the hall first (nothing is ever behind it), then objects (gates, pillars)
from far to near, each object's quads in the order they are listed here.

The gates copy the real AIRR gates (look at ../shared/eval/real-gates): a dark blue frame with
depth, white checker blocks in the corners, white "AIRR" lettering top and bottom, white arrows
on the sides, two small feet. The hall copies the race halls: shiny light floor, dark ceiling
with bright lamps, truss and coloured light strips, a crowd along a wall, banners, some printed
with gate-like frames and checkers that GateNet must learn to ignore.

The environments differ in colours, lighting and clutter; their `split` keeps the test
environments out of training (see racer.training.dataset).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np

from racer.sim.artwork import LOGOS, GateArt, floor_marker, floor_tile, gate_face, number_sign, pyramid, round_lamp, truss_lattice, wall_panel
from racer.track import Gate, Track

Rgb = tuple[int, int, int]


class QuadKind(IntEnum):
    BACKGROUND = 0  # the hall, banners, lamps: never in the mask, never occlude gates
    GATE_FRAME = 1  # the frame of a gate: in the mask (its gate id in the id buffer)
    GATE_DECOR = 2  # printed on a gate frame: colour only, the mask is the frame under it
    OCCLUDER = 3  # solid objects that are not gate frame (feet, pillars): clear the mask


@dataclass(frozen=True)
class Environment:
    name: str
    split: str  # "train", "val" or "test"
    floor: Rgb
    floor_patches: tuple[Rgb, ...]
    wall: Rgb
    ceiling: Rgb
    lamp: Rgb
    light_strip: Rgb
    gate_blue: Rgb
    ambient: float
    exposure: tuple[float, float]  # range of the exposure gain drawn per frame
    banners: int
    distractors: int  # banners printed with gate-like frames and checkers
    crowd: bool
    noise_std: float
    lamp_rows: int = 3
    art: GateArt = GateArt()  # the gates' print for the "real" look (its board: gate_blue, from look 6 mixed towards NAVY)
    board_dark: float = 0.85  # real look 6: the board is gate_blue this far towards NAVY (the real boards are dark navy, not blue)
    since_format: int = 1  # the first data-set format that renders it (older formats stay the same pixels)
    look: str = "flat"  # how build_scene dresses it unless told: "flat" or "real" (LOOKS)


# Seven environments for training and validation would be the paper's count; we add two test
# environments that never appear in training or validation (and, from data-set format 4, three
# bright halls).
ENVIRONMENTS: tuple[Environment, ...] = (
    Environment("washington_hall", "train", (196, 184, 160), ((170, 160, 140), (210, 200, 185)), (70, 72, 80),
                (25, 25, 35), (255, 255, 250), (40, 60, 255), (20, 40, 140), 0.55, (0.9, 1.3), 6, 1, True, 3.0),
    Environment("baltimore_arena", "train", (120, 120, 125), ((90, 90, 95), (150, 150, 150)), (30, 30, 32),
                (15, 15, 18), (255, 250, 235), (255, 255, 255), (25, 45, 150), 0.45, (0.8, 1.2), 4, 1, True, 4.0),
    Environment("littleton_dome", "train", (70, 120, 70), ((60, 100, 60), (200, 200, 200)), (150, 150, 155),
                (200, 200, 210), (255, 255, 255), (255, 240, 200), (15, 35, 130), 0.7, (0.9, 1.4), 5, 2, False, 2.5),
    Environment("austin_center", "train", (60, 55, 60), ((90, 40, 110), (40, 40, 50)), (40, 30, 55),
                (20, 15, 30), (240, 220, 255), (150, 60, 255), (25, 50, 160), 0.5, (0.8, 1.3), 8, 2, True, 4.0),
    Environment("warehouse", "train", (140, 130, 115), ((110, 100, 90), (160, 150, 120)), (110, 100, 90),
                (60, 55, 50), (255, 200, 140), (255, 160, 80), (20, 40, 120), 0.5, (0.6, 1.0), 3, 1, False, 5.0),
    Environment("gymnasium", "train", (190, 140, 90), ((220, 220, 220), (160, 60, 50)), (220, 220, 215),
                (230, 230, 230), (255, 255, 255), (255, 255, 255), (30, 55, 170), 0.8, (1.1, 1.8), 4, 1, False, 2.0),
    Environment("studio_dark", "val", (35, 35, 40), ((60, 60, 70), (25, 25, 30)), (20, 20, 25),
                (10, 10, 12), (255, 255, 255), (80, 120, 255), (25, 45, 150), 0.35, (0.9, 1.6), 4, 1, True, 6.0),
    Environment("sunlit_atrium", "test", (225, 222, 215), ((190, 190, 185), (240, 235, 225)), (170, 185, 210),
                (240, 240, 245), (255, 255, 255), (200, 220, 255), (30, 55, 165), 0.85, (1.3, 2.2), 5, 2, True, 2.5),
    Environment("night_expo", "test", (50, 48, 58), ((30, 30, 80), (90, 30, 30)), (35, 30, 45),
                (12, 10, 18), (255, 240, 220), (60, 80, 255), (25, 50, 155), 0.4, (0.8, 1.5), 8, 3, True, 5.0),
    # Format 4: halls as bright as the real AIRR ones (light glossy floor, light walls, a dark
    # ceiling full of lamps, blue-lit truss), two for training and one for validation.
    Environment("expo_bright", "train", (208, 203, 192), ((188, 184, 175), (226, 222, 214)), (168, 172, 186),
                (42, 44, 56), (255, 255, 250), (70, 90, 255), (40, 55, 160), 0.7, (1.0, 1.7), 6, 2, True, 3.0, 4, since_format=4),
    Environment("arena_bright", "train", (186, 182, 176), ((160, 160, 162), (205, 200, 192)), (142, 146, 162),
                (55, 55, 66), (255, 250, 240), (120, 70, 255), (35, 50, 150), 0.65, (0.9, 1.6), 5, 2, True, 3.5, 3, since_format=4),
    Environment("convention_bright", "val", (200, 197, 190), ((178, 176, 172), (220, 216, 208)), (176, 180, 192),
                (36, 38, 50), (255, 255, 255), (60, 100, 255), (38, 52, 155), 0.7, (1.0, 1.8), 5, 2, True, 3.0, 4, since_format=4),
)


def _tint(rng: np.random.Generator, c: Rgb, amount: float) -> Rgb:
    """`c` scaled per channel by a factor drawn from 1 +- amount, clipped to a byte."""
    return tuple(int(np.clip(v * rng.uniform(1 - amount, 1 + amount), 0, 255)) for v in c)  # type: ignore[return-value]


def randomized(env: Environment, rng: np.random.Generator, grey: bool = False) -> Environment:
    """A variant of `env` for one block of training samples (domain randomisation, ours): every
    surface colour scaled per channel by up to +-35 %, the gate blue by +-20 %, the ambient light
    by +-0.15, the clutter counts by a few, and floor patches of other colours, the gate's blue
    among them. The variant keeps the name: it is that environment
    in other light, and test environments stay apart from training ones.

    `grey` (format 6): a surface's scale is one factor of up to +-35 % for all channels times
    one of up to +-12 % per channel, so that halls stay the greys and beiges real halls are (per
    channel alone drew pink floors and mint ceilings); colour comes from the patches and lights."""

    def tint(c: Rgb, amount: float) -> Rgb:
        if grey:
            k = rng.uniform(1 - amount, 1 + amount)
            return tuple(int(np.clip(v * k * rng.uniform(1 - amount / 3, 1 + amount / 3), 0, 255)) for v in c)  # type: ignore[return-value]
        return _tint(rng, c, amount)

    # Hard negatives (format 3): floor patches in a colour drawn from anywhere, and in one
    # variant of two in the gate's own blue, so that a colour alone never says "gate". The
    # version 2 model marked the blue floor patches of an unseen hall as gate: 70 % of its lost
    # test IoU was false positives.
    extra: list[Rgb] = []
    if rng.random() < 0.5:
        extra.append(tuple(int(c) for c in rng.integers(0, 256, size=3)))  # type: ignore[arg-type]
    if rng.random() < 0.5:
        extra.append(tint(env.gate_blue, 0.35))
    return replace(
        env,
        floor=tint(env.floor, 0.35),
        floor_patches=tuple(tint(c, 0.35) for c in env.floor_patches) + tuple(extra),
        wall=tint(env.wall, 0.35),
        ceiling=tint(env.ceiling, 0.35),
        lamp=tint(env.lamp, 0.1),
        light_strip=tint(env.light_strip, 0.35),
        gate_blue=tint(env.gate_blue, 0.2),
        ambient=float(np.clip(env.ambient + rng.uniform(-0.15, 0.15), 0.2, 0.95)),
        banners=int(max(0, env.banners + rng.integers(-2, 4))),
        distractors=int(max(1, env.distractors + rng.integers(-1, 3))),
        crowd=bool(env.crowd if rng.random() < 0.7 else not env.crowd),
        lamp_rows=int(rng.integers(2, 5)),
    )


def randomized_art(env: Environment, rng: np.random.Generator, navy: bool = False, plain: bool = False) -> Environment:
    """Format 4's randomisation of the gates' print on top of `randomized`: wide where real gates
    vary (board and panel colour, light across the board, how strongly checkers and logo show,
    which logo, how many checkers) and faithful where they do not (the layout: checkers in the
    corners, logo on the bars, panels on the sides). Mostly the real print, so that the network
    learns it; sometimes faded or another one, so that it never needs it."""
    fade = lambda: 1.0 if rng.random() < 0.7 else float(rng.uniform(0.2, 1.0))  # noqa: E731
    art = replace(env.art, panel=_tint(rng, env.art.panel, 0.3), print_colour=tuple(int(v) for v in rng.integers(215, 256, 3)),
                  checker_alpha=fade(), logo_alpha=fade(), panel_alpha=fade(),
                  logo=str(env.art.logo if rng.random() < 0.6 else rng.choice(LOGOS)), gradient=float(rng.uniform(0.0, 0.35)),
                  checker_cells=int(rng.integers(3, 7)))
    if plain and rng.random() < 0.15:  # format 7: now and then no print at all, the board alone (the flat look's gates)
        art = replace(art, checker_alpha=0.0, logo_alpha=0.0, panel_alpha=0.0)
    if navy:  # format 6: mostly near the real navy, now and then bluer, up to format 5's blue
        return replace(env, art=art, board_dark=float(rng.uniform(0.6, 1.0) if rng.random() < 0.8 else rng.uniform(0.0, 0.6)))
    return replace(env, art=art)


def environment(name: str) -> Environment:
    for env in ENVIRONMENTS:
        if env.name == name:
            return env
    raise KeyError(f"no environment {name!r}; have {', '.join(e.name for e in ENVIRONMENTS)}")


def track_hall(track_name: str) -> str:
    """The hall a track flies in unless told: its own (named after it), else the warehouse."""
    return next((e.name for e in ENVIRONMENTS if e.name.startswith(track_name.lower() + "_")), "warehouse")


def environments(split: str, data_format: int | None = None) -> tuple[Environment, ...]:
    """The environments of a split (those a data-set format renders, or all)."""
    return tuple(e for e in ENVIRONMENTS if e.split == split and (data_format is None or e.since_format <= data_format))


@dataclass
class QuadList:
    """Quads in world NED coordinates: verts (N, 4, 3), colour (N, 3) 0..255 after static
    shading, kind, object id, one-sided flag (normal = (v1 - v0) x (v3 - v0), seen from the side
    it points to) and the least projected size in pixels of its object for it to be drawn."""

    verts: list[np.ndarray] = field(default_factory=list)
    colour: list[tuple[float, float, float]] = field(default_factory=list)
    kind: list[int] = field(default_factory=list)
    one_sided: list[bool] = field(default_factory=list)
    min_px: list[float] = field(default_factory=list)
    texture: list[int] = field(default_factory=list)  # index into the scene's textures, -1 flat
    tex_frame: list[np.ndarray] = field(default_factory=list)  # (3, 3): o, a, b with the texture on o + s a + t b
    repeat: list[bool] = field(default_factory=list)
    cutout: list[bool] = field(default_factory=list)

    def add(self, verts: np.ndarray, colour: Rgb, kind: QuadKind, one_sided: bool, min_px: float = 0.0, texture: int = -1,
            tex_frame: np.ndarray | None = None, repeat: bool = False, cutout: bool = False) -> None:
        """A textured quad's colour multiplies its texture (255: as drawn); its texture lies on
        `tex_frame` (default: the quad itself, s from vertex 0 to 1, t from vertex 0 to 3). A
        cutout's black texels are holes: only for background quads (the id buffer takes the
        whole quad)."""
        if cutout and kind != QuadKind.BACKGROUND:
            raise ValueError("only background quads may have holes: the mask takes the whole quad")
        v = np.asarray(verts, dtype=float)
        self.verts.append(v)
        self.colour.append(tuple(float(c) for c in colour))  # type: ignore[arg-type]
        self.kind.append(int(kind))
        self.one_sided.append(one_sided)
        self.min_px.append(min_px)
        self.texture.append(int(texture))
        self.tex_frame.append(np.asarray(tex_frame, dtype=float) if tex_frame is not None else np.array([v[0], v[1] - v[0], v[3] - v[0]]))
        self.repeat.append(bool(repeat))
        self.cutout.append(bool(cutout))


@dataclass(frozen=True)
class SceneObject:
    """A group of quads drawn together, ordered by the distance of `center_ned_m`."""

    center_ned_m: np.ndarray
    radius_m: float
    gate_index: int  # -1 for objects that are not gates
    verts: np.ndarray  # (N, 4, 3)
    colour: np.ndarray  # (N, 3)
    kind: np.ndarray  # (N,)
    one_sided: np.ndarray  # (N,)
    normal: np.ndarray  # (N, 3)
    min_px: np.ndarray  # (N,)
    texture: np.ndarray  # (N,) int, -1 flat
    tex_frame: np.ndarray  # (N, 3, 3): origin, s axis, t axis of the texture, world
    repeat: np.ndarray  # (N,) bool
    cutout: np.ndarray  # (N,) bool: black texels are holes


def _freeze(q: QuadList, center: np.ndarray, radius: float, gate_index: int, light_dir: np.ndarray, ambient: float) -> SceneObject:
    verts = np.stack(q.verts) if q.verts else np.zeros((0, 4, 3))
    normal = np.cross(verts[:, 1] - verts[:, 0], verts[:, 3] - verts[:, 0]) if len(verts) else np.zeros((0, 3))
    norm = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = normal / np.maximum(norm, 1e-12)
    # Static Lambert shading from one overhead key light plus ambient; faces lit from both sides.
    lambert = np.abs(normal @ light_dir)
    shade = ambient + (1.0 - ambient) * lambert
    colour = np.asarray(q.colour, dtype=float).reshape(-1, 3) * shade[:, None]
    tex_frame = np.stack(q.tex_frame) if q.tex_frame else np.zeros((0, 3, 3))
    return SceneObject(center, radius, gate_index, verts, colour, np.asarray(q.kind, dtype=np.int8),
                       np.asarray(q.one_sided, dtype=bool), normal, np.asarray(q.min_px, dtype=float),
                       np.asarray(q.texture, dtype=np.int64), tex_frame, np.asarray(q.repeat, dtype=bool), np.asarray(q.cutout, dtype=bool))


def _rect(origin: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Quad origin, origin+u, origin+u+v, origin+v (normal u x v)."""
    return np.array([origin, origin + u, origin + u + v, origin + v])


def _gate_quads(gate: Gate, env: Environment, face_texture: int = -1, sign_texture: int = -1, side_texture: int = -1) -> QuadList:
    """Gate frame in its own frame (x through the opening, y right, z down). With a face
    texture the faces carry it (the artwork of racer.sim.artwork) instead of the flat prints,
    and `sign_texture` puts the number sign on the top right corner. With `side_texture` (a
    lattice cutout; data-set format 5) the frame's sides are the real gates' truss, which
    shows the hall through it and is not in the mask: the mask is then the face's band, as
    the real images' hand-made masks draw it (../shared/eval/real-gates), not the frame's
    silhouette."""
    q = QuadList()
    o, i, d = gate.outer_size_m / 2, gate.inner_size_m / 2, gate.depth_m / 2
    blue = env.gate_blue
    side = tuple(int(c * 0.75) for c in blue)
    ex, ey, ez = np.eye(3)

    def p(x: float, y: float, z: float) -> np.ndarray:
        return np.array([x, y, z])

    if side_texture >= 0:
        # The truss shows the boards' backs through it: each face's bars seen from behind, in
        # the side colour, never in the mask (drawn first: from where they show, all else is nearer).
        for x, facing in ((-d, ex), (d, -ex)):
            for v in _face_bars(x, o, i, facing):
                q.add(v, side, QuadKind.BACKGROUND, True)
    # Sides of the frame solid: outer faces (normals outward) and inner faces of the opening
    # (normals towards the axis). Drawn before the faces, which may cover them.
    for (a, b, n_out) in (((-o, -o), (o, -o), -ez), ((o, -o), (o, o), ey), ((o, o), (-o, o), ez), ((-o, o), (-o, -o), -ey)):
        v = np.array([p(-d, a[0], a[1]), p(-d, b[0], b[1]), p(d, b[0], b[1]), p(d, a[0], a[1])])
        n = np.cross(v[1] - v[0], v[3] - v[0])
        _gate_side(q, v if n @ n_out > 0 else v[::-1], side, side_texture)
    for (a, b, n_in) in (((-i, -i), (i, -i), ez), ((i, -i), (i, i), -ey), ((i, i), (-i, i), -ez), ((-i, i), (-i, -i), ey)):
        v = np.array([p(-d, a[0], a[1]), p(-d, b[0], b[1]), p(d, b[0], b[1]), p(d, a[0], a[1])])
        n = np.cross(v[1] - v[0], v[3] - v[0])
        _gate_side(q, v if n @ n_in > 0 else v[::-1], side, side_texture)

    # The two faces: each as four bars (trapezoids), then what is printed on it.
    for x, facing in ((-d, -ex), (d, ex)):
        # the texture as read from the side it faces: left to right, top to bottom
        left = -o if x < 0 else o
        frame = np.array([p(x, left, -o), p(0.0, -2 * left, 0.0), p(0.0, 0.0, 2 * o)])
        for v in _face_bars(x, o, i, facing):
            if face_texture >= 0:
                q.add(v, (255, 255, 255), QuadKind.GATE_FRAME, True, texture=face_texture, tex_frame=frame)
            else:
                q.add(v, blue, QuadKind.GATE_FRAME, True)
        if face_texture < 0:
            xe = x + (-0.002 if x < 0 else 0.002)  # printed a hair in front of the face
            _gate_print(q, xe, facing, o, i)
    if sign_texture >= 0:
        # the number sign: a square board standing on the top right corner, both faces
        a = (o - i) * 1.1
        for x, facing in ((-d - 0.01, -ex), (d + 0.01, ex)):
            right = o if x < 0 else -o
            side_sign = 1.0 if x < 0 else -1.0
            y0 = right - side_sign * a * 0.6
            v = np.array([p(x, y0, -o - a), p(x, y0 + side_sign * a, -o - a), p(x, y0 + side_sign * a, -o), p(x, y0, -o)])  # on the frame, not over it
            n = np.cross(v[1] - v[0], v[3] - v[0])
            q.add(v if n @ facing > 0 else v[::-1], (255, 255, 255), QuadKind.OCCLUDER, True, 20.0, texture=sign_texture,
                  tex_frame=np.array([v[0], v[1] - v[0], v[3] - v[0]]))
    # Feet: two small boxes under the frame (only the faces, as occluders).
    foot_h = max(0.0, -gate.center_ned_m[2] - o)  # frame bottom above the floor, if any
    for y0 in (-o + 0.1, o - 0.1 - gate.leg_width_m):
        top = o
        h = max(foot_h, 0.05)
        for x, facing in ((-d - 0.15, -ex), (d + 0.15, ex)):
            v = np.array([p(x, y0, top), p(x, y0 + gate.leg_width_m, top), p(x, y0 + gate.leg_width_m, top + h), p(x, y0, top + h)])
            n = np.cross(v[1] - v[0], v[3] - v[0])
            q.add(v if n @ facing > 0 else v[::-1], (60, 60, 65), QuadKind.OCCLUDER, True, 8.0)
    return q


def _face_bars(x: float, o: float, i: float, facing: np.ndarray) -> list[np.ndarray]:
    """The four bars (trapezoids, top, right, bottom, left) of a gate face in the plane at x,
    outer half-size o and inner i, each wound to face `facing`."""
    outer = [np.array([x, -o, -o]), np.array([x, o, -o]), np.array([x, o, o]), np.array([x, -o, o])]
    inner = [np.array([x, -i, -i]), np.array([x, i, -i]), np.array([x, i, i]), np.array([x, -i, i])]
    bars = []
    for k in range(4):
        v = np.array([outer[k], outer[(k + 1) % 4], inner[(k + 1) % 4], inner[k]])
        n = np.cross(v[1] - v[0], v[3] - v[0])
        bars.append(v if n @ facing > 0 else v[::-1])
    return bars


TRUSS_GREY: Rgb = (200, 202, 208)  # the gates' aluminium truss


def _gate_side(q: QuadList, v: np.ndarray, colour: Rgb, side_texture: int) -> None:
    """One side of the frame: solid and in the mask, or (a lattice texture) the truss, seen
    from both sides through its holes, never in the mask."""
    if side_texture < 0:
        q.add(v, colour, QuadKind.GATE_FRAME, True)
    else:
        q.add(v, TRUSS_GREY, QuadKind.BACKGROUND, False, texture=side_texture, cutout=True)


def _gate_print(q: QuadList, x: float, facing: np.ndarray, o: float, i: float) -> None:
    """White checker blocks in the corners, AIRR letters top and bottom, arrows on the sides."""
    band = o - i
    cell = band / 3

    def add(y0: float, z0: float, w: float, h: float, colour: Rgb, min_px: float) -> None:
        v = np.array([[x, y0, z0], [x, y0 + w, z0], [x, y0 + w, z0 + h], [x, y0, z0 + h]])
        n = np.cross(v[1] - v[0], v[3] - v[0])
        q.add(v if n @ facing > 0 else v[::-1], colour, QuadKind.GATE_DECOR, True, min_px)

    white: Rgb = (235, 235, 235)
    # Checker blocks: an L of squares along each arm at every corner, alternating on the rows.
    for sy in (-1, 1):
        for sz in (-1, 1):
            for k in range(4):
                for row in range(2):
                    if (k + row) % 2:
                        continue
                    # along the horizontal bar
                    y = sy * (o - (k + 1) * cell) if sy > 0 else -o + k * cell
                    z = sz * (o - (row + 1) * cell) if sz > 0 else -o + row * cell
                    add(y, z, cell, cell, white, 20.0)
                    # along the vertical bar (skip the shared corner square)
                    if k == 0:
                        continue
                    y2 = sy * (o - (row + 1) * cell) if sy > 0 else -o + row * cell
                    z2 = sz * (o - (k + 1) * cell) if sz > 0 else -o + k * cell
                    add(y2, z2, cell, cell, white, 20.0)
    # "AIRR": four letters from bars, centred on the top and bottom bars.
    lh = band * 0.5
    lw = lh * 0.55
    t = lh * 0.16
    for zc in (-(o + i) / 2, (o + i) / 2):
        z0 = zc - lh / 2
        y = -2.2 * lw
        for letter in "AIRR":
            if letter == "A":
                add(y, z0, t, lh, white, 60.0)
                add(y + lw - t, z0, t, lh, white, 60.0)
                add(y, z0, lw, t, white, 60.0)
                add(y, z0 + lh * 0.45, lw, t, white, 60.0)
            elif letter == "I":
                add(y + lw / 2 - t / 2, z0, t, lh, white, 60.0)
            else:  # R
                add(y, z0, t, lh, white, 60.0)
                add(y, z0, lw, t, white, 60.0)
                add(y + lw - t, z0, t, lh * 0.5, white, 60.0)
                add(y, z0 + lh * 0.45, lw, t, white, 60.0)
                add(y + lw * 0.55, z0 + lh * 0.5, t, lh * 0.5, white, 60.0)
            y += lw * 1.1
    # Arrows: a thin white line along each side bar.
    for yc in (-(o + i) / 2, (o + i) / 2):
        add(yc - 0.015, -i * 0.6, 0.03, i * 1.2, white, 40.0)


def gate_object(gate: Gate, env: Environment, light_dir: np.ndarray, face_texture: int = -1, sign_texture: int = -1,
                side_texture: int = -1) -> SceneObject:
    q = _gate_quads(gate, env, face_texture, sign_texture, side_texture)
    rot = gate.world_from_gate
    for n, v in enumerate(q.verts):
        q.verts[n] = v @ rot.T + gate.center_ned_m
        f = q.tex_frame[n]
        q.tex_frame[n] = np.array([rot @ f[0] + gate.center_ned_m, rot @ f[1], rot @ f[2]])
    return _freeze(q, gate.center_ned_m, gate.outer_size_m, gate.index, light_dir, env.ambient)


@dataclass(frozen=True)
class Hall:
    """Bounds of the hall in NED: x and y from min to max, floor at z = 0, ceiling at -height."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]
    height_m: float


def hall_around(track: Track, margin_m: float = 8.0, height_m: float = 9.0) -> Hall:
    pts = np.array([track.podium_ned_m] + [g.center_ned_m for g in track.gates])
    return Hall((float(pts[:, 0].min() - margin_m), float(pts[:, 0].max() + margin_m)),
                (float(pts[:, 1].min() - margin_m), float(pts[:, 1].max() + margin_m)), height_m)


FLOOR_TILE_M = 8.0  # the "real" look's floor texture repeats every this many metres


def _hall_quads(hall: Hall, env: Environment, rng: np.random.Generator, tex: dict[str, int] | None = None,
                tex_rng: np.random.Generator | None = None) -> QuadList:
    """The hall; `tex` (the real look) names the textures of the floor, walls, trusses, lamps
    and their glare, and `tex_rng` places what only the real look has (its own stream, so that
    the flat look's placements stay as they were)."""
    tex = tex or {}
    floor_texture, wall_texture = tex.get("floor", -1), tex.get("wall", -1)
    q = QuadList()
    (x0, x1), (y0, y1), h = hall.x_m, hall.y_m, hall.height_m
    ex, ey, ez = np.eye(3)
    # Floor in tiles so that near-plane clipping stays local; then patches and lamp reflections.
    nx, ny = 6, 6
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    floor_frame = np.array([[x0, y0, 0.0], FLOOR_TILE_M * ex, FLOOR_TILE_M * ey])
    for a in range(nx):
        for b in range(ny):
            v = _rect(np.array([xs[a], ys[b], 0.0]), (xs[a + 1] - xs[a]) * ex, (ys[b + 1] - ys[b]) * ey)
            if floor_texture >= 0:
                q.add(v, (255, 255, 255), QuadKind.BACKGROUND, False, texture=floor_texture, tex_frame=floor_frame, repeat=True)
            else:
                q.add(v, env.floor, QuadKind.BACKGROUND, False)
    for _ in range(10):
        w, l = rng.uniform(1.0, 6.0, size=2)
        cx, cy = rng.uniform(x0, x1 - w), rng.uniform(y0, y1 - l)
        colour = env.floor_patches[int(rng.integers(len(env.floor_patches)))]
        q.add(_rect(np.array([cx, cy, -0.002]), w * ex, l * ey), colour, QuadKind.BACKGROUND, False)
    # Ceiling and walls.
    q.add(_rect(np.array([x0, y0, -h]), (x1 - x0) * ex, (y1 - y0) * ey), env.ceiling, QuadKind.BACKGROUND, False)
    wall_h = np.array([0.0, 0.0, -h])
    for a, b in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        pa, pb = np.array([a[0], a[1], 0.0]), np.array([b[0], b[1], 0.0])
        along = (pb - pa) / max(np.linalg.norm(pb - pa), 1e-9)
        wall_frame = np.array([pa + wall_h, along * h, -wall_h])  # one square of texture a wall height high, top down
        for s in range(4):  # split along the wall so that clipping stays local
            qa, qb = pa + (pb - pa) * s / 4, pa + (pb - pa) * (s + 1) / 4
            v = np.array([qa, qb, qb + wall_h, qa + wall_h])
            if wall_texture >= 0:
                q.add(v, (255, 255, 255), QuadKind.BACKGROUND, False, texture=wall_texture, tex_frame=wall_frame, repeat=True)
            else:
                q.add(v, env.wall, QuadKind.BACKGROUND, False)
    # Crowd along two walls: a band of person-sized blocks in random clothes.
    if env.crowd:
        for a, b, inward in (((x0, y0), (x1, y0), ey), ((x0, y1), (x1, y1), -ey)):
            pa, pb = np.array([a[0], a[1], 0.0]) + 0.05 * inward, np.array([b[0], b[1], 0.0]) + 0.05 * inward
            n = 40
            for k in range(n):
                if rng.random() < 0.3:
                    continue
                t0 = k / n
                width = rng.uniform(0.5, 1.0) * np.linalg.norm(pb - pa) / n
                base = pa + (pb - pa) * t0
                height = rng.uniform(1.4, 1.9)
                colour = tuple(int(c) for c in rng.integers(20, 200, size=3))
                q.add(_rect(base, (pb - pa) / np.linalg.norm(pb - pa) * width, -height * ez), colour, QuadKind.BACKGROUND, False)
    # Banners on the walls, some printed with gate-like frames and checkers (distractors).
    walls = (((x0, y0), (x1, y0), ey), ((x1, y0), (x1, y1), -ex), ((x1, y1), (x0, y1), -ey), ((x0, y1), (x0, y0), ex))
    for k in range(env.banners + env.distractors):
        a, b, inward = walls[int(rng.integers(4))]
        pa, pb = np.array([a[0], a[1], 0.0]), np.array([b[0], b[1], 0.0])
        along = (pb - pa) / np.linalg.norm(pb - pa)
        length = np.linalg.norm(pb - pa)
        w, hh = rng.uniform(2.0, 5.0), rng.uniform(1.0, 2.5)
        s = rng.uniform(0, max(length - w, 0.1))
        bottom = rng.uniform(2.0, h - hh - 0.5)
        origin = pa + along * s + inward * 0.08 - ez * bottom
        if k < env.distractors:
            # A gate-like print: a blue square frame with white checkers, on a light banner.
            size = min(w, hh)
            q.add(_rect(origin, along * w, -ez * hh), (225, 225, 225), QuadKind.BACKGROUND, False)
            o0 = origin + inward * 0.01 + along * (w - size) / 2
            band = size * 0.14
            fb = env.gate_blue
            for u0, v0, uu, vv in ((0, 0, size, band), (0, size - band, size, band), (0, 0, band, size), (size - band, 0, band, size)):
                q.add(_rect(o0 + along * u0 - ez * v0, along * uu, -ez * vv), fb, QuadKind.BACKGROUND, False)
            c = band / 2
            for u0, v0 in ((0, 0), (size - c, 0), (0, size - c), (size - c, size - c)):
                q.add(_rect(o0 + inward * 0.01 + along * u0 - ez * v0, along * c, -ez * c), (240, 240, 240), QuadKind.BACKGROUND, False)
        else:
            colour = tuple(int(c) for c in rng.integers(30, 255, size=3))
            q.add(_rect(origin, along * w, -ez * hh), colour, QuadKind.BACKGROUND, False)
            stripe = tuple(int(c) for c in rng.integers(0, 255, size=3))
            q.add(_rect(origin + inward * 0.01 - ez * hh * 0.35, along * w, -ez * hh * 0.3), stripe, QuadKind.BACKGROUND, False)
    # Ceiling: coloured light strips, truss, bright lamps, and their reflections on the floor.
    for k in range(2):
        y = y0 + (y1 - y0) * (k + 1) / 3
        q.add(_rect(np.array([x0, y - 0.15, -h + 0.02]), (x1 - x0) * ex, 0.3 * ey), env.light_strip, QuadKind.BACKGROUND, False)
        if "truss" not in tex:
            truss = np.array([x0, y + 1.0, -h + 2.0])
            q.add(_rect(truss, (x1 - x0) * ex, 0.4 * ez), (170, 170, 175), QuadKind.BACKGROUND, False)
    if "truss" in tex:
        _trusses(q, hall, env, tex["truss"], tex_rng or rng)
    lamp, glare_tex = tex.get("lamp", -1), tex.get("glare", -1)
    for r in range(env.lamp_rows):
        y = y0 + (y1 - y0) * (r + 0.5) / env.lamp_rows
        for x in np.arange(x0 + 3.0, x1 - 1.0, 7.0):
            glare = tuple(min(255, int(0.5 * f + 0.6 * lc)) for f, lc in zip(env.floor, env.lamp))
            if lamp >= 0:  # round lamps and their glare, holes around them
                q.add(_rect(np.array([x - 0.4, y - 0.4, -h + 0.05]), 0.8 * ex, 0.8 * ey), env.lamp, QuadKind.BACKGROUND, False, texture=lamp, cutout=True)
                q.add(_rect(np.array([x - 1.0, y - 0.7, -0.004]), 2.0 * ex, 1.4 * ey), glare, QuadKind.BACKGROUND, False, texture=glare_tex, cutout=True)
            else:
                q.add(_rect(np.array([x - 0.4, y - 0.4, -h + 0.05]), 0.8 * ex, 0.8 * ey), env.lamp, QuadKind.BACKGROUND, False)
                q.add(_rect(np.array([x - 0.8, y - 0.6, -0.004]), 1.6 * ex, 1.2 * ey), glare, QuadKind.BACKGROUND, False)
    return q


def _trusses(q: QuadList, hall: Hall, env: Environment, texture: int, rng: np.random.Generator) -> None:
    """Lattice trusses under the ceiling, as the real halls rig them: long ones across the hall
    and some hanging down at a slant, silver or lit in the hall's light colour (in the real
    halls often blue or violet, the gate's colours: hard negatives for GateNet)."""
    (x0, x1), (y0, y1), h = hall.x_m, hall.y_m, hall.height_m
    silver = np.array([175.0, 178.0, 188.0])
    for _ in range(int(rng.integers(3, 7))):
        lit = rng.uniform(0.0, 0.8) if rng.random() < 0.6 else 0.0
        colour = tuple(float(c) for c in (1 - lit) * silver + lit * np.asarray(env.light_strip, float))
        along_x = rng.random() < 0.5
        if rng.random() < 0.35:  # hanging at a slant from the ceiling towards the floor
            a = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), -h + 0.3])
            b = a + np.array([rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(3.0, h - 2.0)])
        elif along_x:
            y, z = rng.uniform(y0, y1), -h + rng.uniform(0.5, 3.5)
            a, b = np.array([x0, y, z]), np.array([x1, y, z])
        else:
            x, z = rng.uniform(x0, x1), -h + rng.uniform(0.5, 3.5)
            a, b = np.array([x, y0, z]), np.array([x, y1, z])
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length < 1.0:
            continue
        u = axis / length
        side = np.cross(u, [0.0, 0.0, 1.0])
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([0.0, 1.0, 0.0])
        up = np.cross(side, u)
        width = rng.uniform(0.3, 0.5)
        reps = max(1.0, round(length / (width * 8)))  # square bays: the texture's 8 bays a width x 8 long
        corners = [a - width / 2 * side - width / 2 * up, a + width / 2 * side - width / 2 * up,
                   a + width / 2 * side + width / 2 * up, a - width / 2 * side + width / 2 * up]
        for k in range(4):  # the four faces of the box, each a lattice
            p0, p1 = corners[k], corners[(k + 1) % 4]
            v = np.array([p0, p0 + axis, p1 + axis, p1])
            q.add(v, colour, QuadKind.BACKGROUND, False, texture=texture, tex_frame=np.array([p0, axis / reps, p1 - p0]), repeat=True, cutout=True)


def _wall_glows(q: QuadList, hall: Hall, env: Environment, texture: int, rng: np.random.Generator) -> None:
    """Pools of coloured light on the walls, as the real halls' spot and LED lights throw them:
    in the hall's light colour or in a saturated blue, the gates' own (hard negatives: GateNet
    version 6 marked the real halls' blue-lit walls and lamps as gate). A disc near the floor or
    the ceiling may reach past it and paint over it (look 6 keeps this: format 6's pixels are
    fixed; a next look should keep the discs inside the wall)."""
    (x0, x1), (y0, y1), h = hall.x_m, hall.y_m, hall.height_m
    walls = (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0)))
    for _ in range(int(rng.integers(3, 11))):
        (ax, ay), (bx, by) = walls[int(rng.integers(4))]
        pa, pb = np.array([ax, ay, 0.0]), np.array([bx, by, 0.0])
        along = (pb - pa) / max(np.linalg.norm(pb - pa), 1e-9)
        inward = np.array([-along[1], along[0], 0.0])  # the walls run clockwise seen from above: inward is along turned right
        r = rng.uniform(0.6, 2.5)
        c = pa + along * rng.uniform(r, np.linalg.norm(pb - pa) - r) + np.array([0.0, 0.0, -rng.uniform(1.0, h - 1.0)]) + 0.03 * inward
        colour = env.light_strip if rng.random() < 0.5 else (rng.uniform(10, 80), rng.uniform(40, 140), 255.0)
        q.add(_rect(c - r * along - r * np.array([0.0, 0.0, 1.0]), 2 * r * along, np.array([0.0, 0.0, 2 * r])), colour, QuadKind.BACKGROUND, False,
              texture=texture, cutout=True)


@dataclass(frozen=True)
class Scene:
    track: Track
    environment: Environment
    hall: Hall
    background: SceneObject
    objects: tuple[SceneObject, ...]
    textures: tuple[list[np.ndarray], ...] = ()  # pyramids (racer.sim.artwork.pyramid) the quads' texture indices name
    face_masks: bool = False  # the gates' sides are truss, not in the mask: a gate's mask is its face's band, not its silhouette

    @property
    def gates(self) -> tuple[Gate, ...]:
        return self.track.gates


LOOKS = ("flat", "real")
REAL_LOOK_VERSION = 6  # the real look as data-set formats 6 and 7 render it (REAL_LOOK_VERSIONS: what each adds)
REAL_LOOK_VERSIONS = (4, 5, 6)  # 4: artwork, textures, trusses, lamps; 5: truss gate sides (face masks), floor markers, glare without a rim;
# 6: navy boards (Environment.board_dark), pools of coloured light on the walls, pillars lit grey, in the hall's light or blue
NAVY: Rgb = (72, 75, 100)  # what the real boards' print is mixed towards: a dark, slightly blue grey


def build_scene(track: Track, env: Environment, seed: int = 0, pillars: int = 3, look: str | None = None,
                real_version: int = REAL_LOOK_VERSION) -> Scene:
    """The hall around `track` dressed as `env`; the seed places patches, banners and pillars.
    `look` (default: the environment's) "flat": every quad one colour; "real": the gates carry
    the AIRR artwork and their number signs, the floor and walls textures, lattice truss and
    round lamps (racer.sim.artwork), in the version `real_version` (a data-set format renders
    its own, so that its pixels never change)."""
    look = env.look if look is None else look
    if look not in LOOKS:
        raise ValueError(f"look must be one of {', '.join(LOOKS)}, got {look!r}")
    if real_version not in REAL_LOOK_VERSIONS:
        raise ValueError(f"real_version must be one of {', '.join(map(str, REAL_LOOK_VERSIONS))}, got {real_version!r}")
    v5 = look == "real" and real_version >= 5
    v6 = look == "real" and real_version >= 6
    rng = np.random.default_rng(seed)
    hall = hall_around(track)
    light_dir = np.array([0.3, 0.2, -1.0])
    light_dir /= np.linalg.norm(light_dir)
    textures: list[list[np.ndarray]] = []

    def texture(image: np.ndarray) -> int:
        textures.append(pyramid(image))
        return len(textures) - 1

    tex_rng = np.random.default_rng([seed, 1])  # its own stream: the flat look's placements stay as they were
    if look == "real":
        hall_tex = {"floor": texture(floor_tile(env.floor, tex_rng)), "wall": texture(wall_panel(env.wall, tex_rng)),
                    "truss": texture(truss_lattice((235, 235, 235))), "lamp": texture(round_lamp((255, 255, 255))),
                    "glare": texture(round_lamp((255, 255, 255), 32, rim=not v5))}
        board = env.gate_blue
        if v6:
            board = tuple(int(round((1 - env.board_dark) * b + env.board_dark * n)) for b, n in zip(env.gate_blue, NAVY))
        art = replace(env.art, board=board)
        faces: dict[float, int] = {}  # one face texture per opening-to-frame ratio
        for g in track.gates:
            ratio = round(g.inner_size_m / g.outer_size_m, 4)
            if ratio not in faces:
                faces[ratio] = texture(gate_face(art, ratio))
        face_of = {g.index: faces[round(g.inner_size_m / g.outer_size_m, 4)] for g in track.gates}
        signs = {g.index: texture(number_sign(g.index + 1)) for g in track.gates}
    else:
        hall_tex = {}
        face_of, signs = {}, {}
    hall_q = _hall_quads(hall, env, rng, hall_tex, tex_rng)
    if v6:
        _wall_glows(hall_q, hall, env, hall_tex["glare"], np.random.default_rng([seed, 3]))
    background = _freeze(hall_q, np.zeros(3), 0.0, -1, light_dir, env.ambient)
    side = hall_tex["truss"] if v5 else -1
    objects = [gate_object(g, env, light_dir, face_of.get(g.index, -1), signs.get(g.index, -1), side) for g in track.gates]
    if v5:
        objects += _floor_markers(track, env, light_dir, texture, np.random.default_rng([seed, 2]))
    gate_xy = np.array([g.center_ned_m[:2] for g in track.gates] + [track.podium_ned_m[:2]])
    pillar_rng = np.random.default_rng([seed, 4])  # look 6 lights pillars as the real halls' columns: grey, in the hall's light, or blue
    for _ in range(pillars):
        # A square pillar at least 4 m from any gate and from the podium.
        for _try in range(20):
            c = np.array([rng.uniform(*hall.x_m), rng.uniform(*hall.y_m)])
            if np.min(np.linalg.norm(gate_xy - c, axis=1)) > 4.0:
                break
        else:
            continue
        q = QuadList()
        w = 0.6
        ex, ey, ez = np.eye(3)
        corners = [np.array([c[0] - w, c[1] - w, 0.0]), np.array([c[0] + w, c[1] - w, 0.0]),
                   np.array([c[0] + w, c[1] + w, 0.0]), np.array([c[0] - w, c[1] + w, 0.0])]
        up = -hall.height_m * ez
        colour: tuple[float, ...] = (150, 155, 165)
        if v6 and (u := pillar_rng.random()) >= 0.4:
            if u < 0.7:
                colour = tuple(float(v) for v in env.light_strip)
            else:
                colour = (pillar_rng.uniform(10, 80), pillar_rng.uniform(40, 140), pillar_rng.uniform(200, 255))
        for k in range(4):
            a, b = corners[k], corners[(k + 1) % 4]
            v = np.array([a, b, b + up, a + up])
            n = np.cross(v[1] - v[0], v[3] - v[0])
            outward = (a + b) / 2 - np.array([c[0], c[1], 0.0])
            q.add(v if n @ outward > 0 else v[::-1], colour, QuadKind.OCCLUDER, True)
        objects.append(_freeze(q, np.array([c[0], c[1], -hall.height_m / 2]), w * 1.5, -1, light_dir, env.ambient))
    return Scene(track, env, hall, background, tuple(objects), tuple(textures), face_masks=v5)


MARKER_M = 0.5  # ours: the fiducial boards beside the real gates, about half a metre across


def _floor_markers(track: Track, env: Environment, light_dir: np.ndarray, texture: Callable[[np.ndarray], int],
                   rng: np.random.Generator) -> list[SceneObject]:
    """Most gates get a fiducial board standing on the floor beside a foot, facing about the
    way the gate faces (an occluder: it hides what is behind it, it is never gate)."""
    out = []
    for g in track.gates:
        if rng.random() > 0.8:
            continue
        rot = g.world_from_gate
        o = g.outer_size_m / 2
        along, lateral = rng.uniform(-1.2, 0.3), rng.choice([-1.0, 1.0]) * (o + rng.uniform(0.2, 1.5))
        foot = g.center_ned_m + rot @ np.array([along, lateral, 0.0])
        foot[2] = 0.0
        yaw = math.atan2(rot[1, 0], rot[0, 0]) + rng.normal(0.0, math.radians(25))
        n = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # the board's normal, towards where the drone comes from: -n
        right = np.array([-n[1], n[0], 0.0])
        a, lift = MARKER_M, rng.uniform(0.03, 0.25)
        origin = foot - right * a / 2 + np.array([0.0, 0.0, -lift - a])
        q = QuadList()
        v = _rect(origin, a * right, a * np.array([0.0, 0.0, 1.0]))  # top left, top right, bottom right, bottom left
        q.add(v, (255, 255, 255), QuadKind.OCCLUDER, False, 6.0, texture=texture(floor_marker(rng)))
        post = _rect(foot - right * 0.03 + np.array([0.0, 0.0, -lift]), 0.06 * right, lift * np.array([0.0, 0.0, 1.0]))
        q.add(post, (70, 70, 75), QuadKind.OCCLUDER, False, 6.0)
        out.append(_freeze(q, foot + np.array([0.0, 0.0, -lift - a / 2]), a, -1, light_dir, env.ambient))
    return out
