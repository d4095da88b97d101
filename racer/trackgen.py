"""Generated race tracks: `racer track generate --kind K --gates N --seed S`.

A track is drawn as a walk from the podium: a leg of 7-12 m to each gate (6-15 m for the
random kind, 6-8 m through a hairpin's turn; never outside 6-15 m), the heading turned
at each gate by what the kind asks, the gate's yaw the mean of the legs in and out (the way a
drone flies through it). Every kind keeps what the AIRR tracks had: consecutive gates at most
120 deg apart in yaw, the next gate within 60 deg of where the drone points through the last
(so that it is seen behind it), heights within 1.5 m of the gate before; a draw whose gates
come closer than two outer sizes (a walk that crosses itself) is drawn again from the next
stream, so a seed always gives a track, and the same one.

Kinds: "slalom" (a straight line, gates offset left and right in turn), "hairpin" (out, a turn
about, and back beside the way out), "s-curve" (a sweep one way, then the other), "climb"
(gates rising and falling by up to 1.5 m), "random" (turns up to 60 deg either way).
"""

from __future__ import annotations

import math

import numpy as np

from racer.errors import ConfigError

KINDS = ("slalom", "hairpin", "s-curve", "climb", "random")
GATE = {"inner_size_m": 2.4, "outer_size_m": 3.3, "depth_m": 0.2}  # the AIRR gate (racer/data/tracks)
ALTITUDE_M = 1.75  # gate centres' base height: the frame's bottom 0.1 m above the floor, as on the shipped tracks
LEG_M = (6.0, 15.0)
MAX_YAW_STEP_DEG = 120.0
MAX_BEARING_DEG = 60.0  # the next gate, from the last, within this of the flight direction through it
MAX_CLIMB_M = 1.5


def _turns(kind: str, n: int, rng: np.random.Generator) -> tuple[list[float], list[float], list[float]]:
    """Per gate: the heading change after it (deg), the leg to it (m), its height above the base (m)."""
    legs = list(rng.uniform(7.0, 12.0, n))
    heights = [0.0] * n
    if kind == "slalom":
        # zig-zag: the heading swings either side of the line, so gates sit left and right in turn
        swing = rng.uniform(25.0, 45.0)
        turns = [(-1) ** (k + 1) * 2 * swing for k in range(n)]  # -swing, +swing, -swing ... after the first
        turns[0] = -swing
        return turns, legs, heights
    if kind == "hairpin":
        out = max(1, (n - 2) // 2)
        turns = [rng.uniform(-8.0, 8.0) for _ in range(n)]
        about = 180.0 / 2
        for k in (out - 1, out):
            if 0 <= k < n:
                turns[k] = about  # the turn about in two gates of 90 deg
        for k in range(out - 1, min(out + 1, n)):
            legs[k] = rng.uniform(6.0, 8.0)
        return turns, legs, heights
    if kind == "s-curve":
        side = rng.choice([-1.0, 1.0])
        half = n // 2
        turns = [side * rng.uniform(20.0, 45.0) if k < half else -side * rng.uniform(20.0, 45.0) for k in range(n)]
        return turns, legs, heights
    if kind == "climb":
        turns = [rng.uniform(-25.0, 25.0) for _ in range(n)]
        h = 0.0
        for k in range(n):
            h = float(np.clip(h + rng.uniform(-MAX_CLIMB_M, MAX_CLIMB_M), 0.0, 3.0))
            heights[k] = h
        return turns, legs, heights
    if kind == "random":
        turns = [rng.uniform(-60.0, 60.0) for _ in range(n)]
        legs = list(rng.uniform(*LEG_M, n))
        return turns, legs, [float(rng.uniform(0.0, 1.0)) for _ in range(n)]
    raise ConfigError("--kind", "", f"expected one of {', '.join(KINDS)}, got {kind!r}")


def _draw(kind: str, n: int, rng: np.random.Generator) -> tuple[np.ndarray, list[float]] | None:
    turns, legs, heights = _turns(kind, n, rng)
    pos, heading = np.zeros(2), 0.0
    xy, headings_in = [], []
    for k in range(n):
        pos = pos + legs[k] * np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
        xy.append(pos.copy())
        headings_in.append(heading)
        heading += turns[k]
    xy_a = np.array(xy)
    # the yaw through a gate: the mean of the legs in and out (the last: its leg in)
    yaws = []
    for k in range(n):
        a = headings_in[k]
        b = headings_in[k + 1] if k + 1 < n else a
        yaws.append(a + _wrap(b - a) / 2)
    pts = np.vstack([np.zeros((1, 2)), xy_a])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    if d.min() < 2 * GATE["outer_size_m"]:
        return None  # the walk came back on itself
    for k in range(n - 1):
        if abs(_wrap(yaws[k + 1] - yaws[k])) > MAX_YAW_STEP_DEG:
            return None
        to_next = xy_a[k + 1] - xy_a[k]
        if abs(_wrap(math.degrees(math.atan2(to_next[1], to_next[0])) - yaws[k])) > MAX_BEARING_DEG:
            return None
        if abs(heights[k + 1] - heights[k]) > MAX_CLIMB_M + 1e-9:
            return None
    return np.column_stack([xy_a, heights]), yaws


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def generate(kind: str, gates: int, seed: int) -> str:
    """The YAML text of a generated track (racer's track format, checked as a file is)."""
    if kind not in KINDS:
        raise ConfigError("--kind", "", f"expected one of {', '.join(KINDS)}, got {kind!r}")
    if not 2 <= gates <= 40:
        raise ConfigError("--gates", "", f"expected 2 to 40 gates, got {gates}")
    for attempt in range(1000):
        drawn = _draw(kind, gates, np.random.default_rng([seed, attempt]))
        if drawn is not None:
            break
    else:
        raise ConfigError("--seed", "", f"no {kind} track of {gates} gates found in 1000 draws from seed {seed}; try fewer gates")
    pts, yaws = drawn
    name = f"{kind}-{gates}-s{seed}"
    lines = [f"# generated: racer track generate --kind {kind} --gates {gates} --seed {seed}",
             f"name: {name}",
             f"description: generated {kind}, {gates} gates (seed {seed})",
             "gate: {inner_size_m: %g, outer_size_m: %g, depth_m: %g}" % (GATE["inner_size_m"], GATE["outer_size_m"], GATE["depth_m"]),
             "podium: {position_ned_m: [0.0, 0.0, -0.1], yaw_deg: 0}",
             f"altitude_m: {ALTITUDE_M}",
             "gates:"]
    for k, ((x, y, h), yaw) in enumerate(zip(pts, yaws)):
        lines.append(f"  - {{name: g{k + 1}, position_ned_m: [{x:.2f}, {y:.2f}, {-(ALTITUDE_M + h):.2f}], yaw_deg: {_wrap(yaw):.1f}}}")
    lines.append(f"time_limit_s: {max(40, int(6 * gates + 10))}")
    return "\n".join(lines) + "\n"
