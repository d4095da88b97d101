"""Textures for the renderer's "real" look: the AIRR gate boards and the hall's surfaces.

Drawn procedurally (OpenCV), nothing copied: the gate face copies what the real AIRR gates show
(look at ../shared/eval/real-gates): a mid-blue board, a lighter blue panel on each side bar
with a white chevron and a thin sponsor line, white checker blocks along both arms of every
corner, "AIRR" in white on the top and bottom bars. `GateArt` holds what the domain
randomisation varies (colours, the checkers' and logo's transparency, the logo itself) and
what the feature study (paper Fig. S1) sweeps.

A texture is a pyramid: level 0 the drawing, each next level half the size (area average),
down to 4 px, as rust/raster's texture module samples it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

Rgb = tuple[int, int, int]
FACE_PX = 1024  # a gate face's texture, across the outer square
LOGOS = ("AIRR", "RACE", "GATE", "")  # what the bars may carry: the real one, stand-ins, none


@dataclass(frozen=True)
class GateArt:
    board: Rgb = (38, 52, 150)
    panel: Rgb = (40, 110, 205)
    print_colour: Rgb = (240, 240, 240)
    checker_alpha: float = 1.0  # 1: white checkers as printed, 0: none (board colour)
    logo_alpha: float = 1.0
    logo: str = "AIRR"
    panel_alpha: float = 1.0
    gradient: float = 0.15  # the board darker towards its bottom by this fraction (uneven light)
    checker_cells: int = 5  # checker squares along each arm from a corner


def _blend(img: np.ndarray, mask: np.ndarray, colour: Rgb, alpha: float) -> None:
    """In place: where mask, img becomes (1 - alpha) img + alpha colour."""
    if alpha <= 0:
        return
    m = mask.astype(bool)
    img[m] = np.clip(img[m] * (1 - alpha) + np.asarray(colour, float) * alpha + 0.5, 0, 255).astype(np.uint8)


def gate_face(art: GateArt, inner_frac: float, size_px: int = FACE_PX) -> np.ndarray:
    """The printed face of a gate (RGB, size_px square across the outer edge, the opening in the
    middle `inner_frac` of it, drawn as board too: it is never sampled), as seen from the front
    (x to the right, y down)."""
    s = size_px
    band = s * (1 - inner_frac) / 2
    img = np.empty((s, s, 3), np.uint8)
    shade = 1.0 - art.gradient * np.linspace(0.0, 1.0, s)[:, None, None]
    img[:] = np.clip(np.asarray(art.board, float)[None, None, :] * shade, 0, 255).astype(np.uint8)
    b = int(round(band))
    # side panels: a lighter parallelogram on each vertical bar, between the corner checkers
    for x0 in (0, s - b):
        panel = np.zeros((s, s), np.uint8)
        top, bottom = int(band * 2.2), int(s - band * 2.2)
        slant = int(band * 0.35)
        pts = np.array([[x0 + b * 0.12, top + slant], [x0 + b * 0.88, top], [x0 + b * 0.88, bottom - slant], [x0 + b * 0.12, bottom]], np.int32)
        cv2.fillPoly(panel, [pts], 1)
        _blend(img, panel, art.panel, art.panel_alpha)
        # a chevron and a thin sponsor line, white
        mark = np.zeros((s, s), np.uint8)
        cx, cy = x0 + b // 2, int(s * 0.42)
        chevron = np.array([[cx - b * 0.25, cy - b * 0.15], [cx, cy - b * 0.4], [cx + b * 0.25, cy - b * 0.15]], np.int32)
        cv2.polylines(mark, [chevron], False, 1, max(2, int(b * 0.06)))
        cv2.line(mark, (cx, int(s * 0.5)), (cx, int(s * 0.72)), 1, max(2, int(b * 0.05)))
        _blend(img, mark, art.print_colour, art.logo_alpha)
    # checkers: along both arms of every corner, two rows, alternating
    cell = band / 3
    checkers = np.zeros((s, s), np.uint8)
    cells = []
    for k in range(art.checker_cells):
        for row in range(2):
            if (k + row) % 2 == 0:
                cells.append((k * cell, row * cell))  # along the horizontal arm
                if k:
                    cells.append((row * cell, k * cell))  # along the vertical arm (the corner square once)
    for x, y in cells:
        for xm in (x, s - x - cell):
            for ym in (y, s - y - cell):
                cv2.rectangle(checkers, (int(round(xm)), int(round(ym))), (int(round(xm + cell)) - 1, int(round(ym + cell)) - 1), 1, -1)
    _blend(img, checkers, art.print_colour, art.checker_alpha)
    # the logo on the top and bottom bars
    if art.logo:
        text = np.zeros((s, s), np.uint8)
        font = cv2.FONT_HERSHEY_DUPLEX
        target_h = band * 0.42
        (tw, th), _ = cv2.getTextSize(art.logo, font, 1.0, 1)
        scale = target_h / max(th, 1)
        thick = max(2, int(scale * 2.2))
        (tw, th), _ = cv2.getTextSize(art.logo, font, scale, thick)
        for yc in (band / 2, s - band / 2):
            cv2.putText(text, art.logo, (int(s / 2 - tw / 2), int(yc + th / 2)), font, scale, 1, thick, cv2.LINE_AA)
        _blend(img, text, art.print_colour, art.logo_alpha)
    return img


def number_sign(number: int, size_px: int = 128) -> np.ndarray:
    """The yellow "GATE n" board on a gate's top corner."""
    img = np.full((size_px, size_px, 3), (235, 200, 40), np.uint8)
    font = cv2.FONT_HERSHEY_DUPLEX
    cv2.putText(img, "GATE", (int(size_px * 0.12), int(size_px * 0.3)), font, size_px / 160, (20, 20, 20), max(1, size_px // 64), cv2.LINE_AA)
    cv2.putText(img, str(number % 100), (int(size_px * 0.3), int(size_px * 0.85)), font, size_px / 50, (20, 20, 20), max(2, size_px // 24), cv2.LINE_AA)
    return img


def floor_tile(base: Rgb, rng: np.random.Generator, size_px: int = 512, sheen: float = 0.12) -> np.ndarray:
    """A repeating patch of polished hall floor: broad, soft brightness waves (the sheen of a
    glossy floor), a few faint scuffs, and a faint seam along two edges."""
    s = size_px
    low = cv2.resize(rng.normal(0, 1, (4, 4)).astype(np.float32), (s, s), interpolation=cv2.INTER_CUBIC)
    low = cv2.GaussianBlur(low, (0, 0), s / 10)
    gain = 1.0 + sheen * low / max(1e-6, float(np.abs(low).max()))
    img = np.asarray(base, np.float32)[None, None, :] * gain[:, :, None]
    for _ in range(int(rng.integers(0, 4))):  # scuffs: short faint strokes
        p0 = rng.integers(0, s, 2)
        p1 = np.clip(p0 + rng.integers(-s // 8, s // 8, 2), 0, s - 1)
        cv2.line(img, tuple(int(v) for v in p0), tuple(int(v) for v in p1), tuple(float(c) * 0.9 for c in base), 1, cv2.LINE_AA)
    seam = tuple(float(c) * 0.9 for c in base)
    cv2.line(img, (0, 0), (s - 1, 0), seam, 1)
    cv2.line(img, (0, 0), (0, s - 1), seam, 1)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def wall_panel(base: Rgb, rng: np.random.Generator, size_px: int = 256) -> np.ndarray:
    """A repeating stretch of hall wall: a darker skirting band, vertical panel seams and, now
    and then, a dark doorway."""
    s = size_px
    img = np.empty((s, s, 3), np.float32)
    img[:] = np.asarray(base, np.float32)
    img *= (1.08 - 0.16 * np.linspace(0, 1, s))[:, None, None]  # lit from above
    img[int(s * 0.85):] *= 0.6
    for x in range(0, s, s // 4):
        cv2.line(img, (x, 0), (x, s - 1), tuple(float(c) * 0.8 for c in base), 2)
    if rng.random() < 0.5:
        x0 = int(rng.integers(s // 8, s // 2))
        cv2.rectangle(img, (x0, int(s * 0.55)), (x0 + s // 5, int(s * 0.85)), (25.0, 25.0, 30.0), -1)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def pyramid(image: np.ndarray, min_px: int = 4) -> list[np.ndarray]:
    """The image and its halvings (area average) down to `min_px` on the shorter side."""
    levels = [np.ascontiguousarray(image)]
    while min(levels[-1].shape[:2]) >= 2 * min_px:
        h, w = levels[-1].shape[:2]
        levels.append(np.ascontiguousarray(cv2.resize(levels[-1], (w // 2, h // 2), interpolation=cv2.INTER_AREA)))
    return levels


def truss_lattice(colour: Rgb, size_px: tuple[int, int] = (64, 512), bays: int = 8) -> np.ndarray:
    """One face of a lattice truss, a cutout (black is a hole): two chords along its length and
    zig-zag diagonals between, `bays` of them. Height x length in pixels."""
    h, w = size_px
    img = np.zeros((h, w, 3), np.uint8)
    c = tuple(max(1, int(v)) for v in colour)  # never pure black: that is a hole
    chord = max(2, h // 8)
    cv2.rectangle(img, (0, 0), (w - 1, chord - 1), c, -1)
    cv2.rectangle(img, (0, h - chord), (w - 1, h - 1), c, -1)
    step = w / bays
    for k in range(bays):
        x0, x1 = int(k * step), int((k + 1) * step)
        cv2.line(img, (x0, chord), (x1, h - chord), c, max(2, h // 14))
        cv2.line(img, (x1, chord), (x1, h - chord), c, max(1, h // 20))
    return img


def round_lamp(colour: Rgb, size_px: int = 64, rim: bool = True) -> np.ndarray:
    """A round ceiling lamp, a cutout: a bright disk with a dimmer rim, black (a hole) around.
    Without the rim (a glare on the floor, from data-set format 5): the disk alone, as a rim
    darker than a bright floor drew a grey ring around the glare."""
    img = np.zeros((size_px, size_px, 3), np.uint8)
    c = size_px // 2
    if rim:
        cv2.circle(img, (c, c), int(size_px * 0.48), tuple(max(1, int(v * 0.7)) for v in colour), -1, cv2.LINE_8)
    cv2.circle(img, (c, c), int(size_px * 0.38), tuple(max(1, int(v)) for v in colour), -1, cv2.LINE_8)
    return img


def floor_marker(rng: np.random.Generator, cells: int = 4, size_px: int = 96) -> np.ndarray:
    """A square fiducial board as the real halls stand beside each gate: a random `cells` x
    `cells` black-and-white code inside a black border and a white margin (ArUco-like: a hard
    negative, the checkers' black and white without the gate's blue)."""
    n = cells + 4  # margin, border, code, border, margin
    grid = np.ones((n, n), np.uint8)
    grid[1:-1, 1:-1] = 0
    grid[2:-2, 2:-2] = rng.integers(0, 2, (cells, cells))
    img = cv2.resize(grid * 235 + 15, (size_px, size_px), interpolation=cv2.INTER_NEAREST)
    return np.repeat(img[:, :, None], 3, axis=2)
