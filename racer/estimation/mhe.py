"""The moving-horizon estimator's buffers and the corrections it publishes (paper: "State
estimation"); the fit itself is rust/mhe through `racer._native.mhe_fit`.

Per axis (px, py, yaw) the buffer holds vision fixes paired with the odometry's prediction at
the same instant: at most `buffer_samples` of them and none older than `buffer_s`. Once at
least `min_fixes_to_jump` fixes are in (`min_fixes_after_passage` once a gate has been passed,
`min_fixes_after_passage_uncertain_map` on a map declared off; counted from the last reset),
each new fix refits the axis; the position corrections apply at once (offset + velocity x
time since the fit's reference); the yaw correction is the heading's error, which the
estimator turns in gradually between passages and what is left of it at a passage
(`take_yaw`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from racer._native import mhe_fit
from racer.errors import EstimationError
from racer.estimation.params import Mhe

AXES = ("px", "py", "yaw")


@dataclass
class AxisCorrection:
    offset: float = 0.0
    velocity: float = 0.0
    t_ref_s: float = 0.0
    inliers: int = 0
    used: int = 0

    def at(self, t_s: float) -> float:
        return self.offset + self.velocity * (t_s - self.t_ref_s)


class MovingHorizon:
    def __init__(self, params: Mhe, seed: int = 0, uncertain_map: bool = False) -> None:
        """`uncertain_map`: the map's gates are declared off (the threshold after a passage is
        then `min_fixes_after_passage_uncertain_map`)."""
        self.params = params
        self.uncertain_map = uncertain_map
        self.seed = seed
        self._fits = 0
        self.buffer: deque[tuple[float, float, float, float, float]] = deque(maxlen=params.buffer_samples)  # t, dpx, dpy, dyaw, weight
        self.correction = {a: AxisCorrection() for a in AXES}
        self.active = False
        self.min_fixes = params.min_fixes_to_jump  # min_fixes_after_passage after the first passage
        self.counts = {"fixes": 0, "fits": 0, "nonfinite": 0, "too_few": 0, "resets": 0}

    def reset(self, passage: bool = False) -> None:
        """Start from zero: at a gate passage (`passage`) the prediction now holds the corrected
        state, so the buffers and the corrections start again."""
        if passage:
            p = self.params
            self.min_fixes = p.min_fixes_after_passage_uncertain_map if self.uncertain_map else p.min_fixes_after_passage
        self.buffer.clear()
        self.correction = {a: AxisCorrection() for a in AXES}
        self.active = False
        self.counts["resets"] += 1

    def weight(self, distance_m: float) -> float:
        """A fix's weight from its gate's distance (`weight_distance_m`; 1 when off or unknown)."""
        d0 = self.params.weight_distance_m
        if d0 <= 0 or not math.isfinite(distance_m):
            return 1.0
        return 1.0 / (1.0 + (distance_m / d0) ** 2) ** 2

    def add(self, t_s: float, d_px_m: float, d_py_m: float, d_yaw_rad: float, distance_m: float = math.nan) -> bool:
        """One fix minus the prediction at its time, from a gate `distance_m` away. Returns True
        when the axes were refitted."""
        if not self._append(t_s, d_px_m, d_py_m, d_yaw_rad, distance_m):
            return False
        while self.buffer and self.buffer[0][0] < t_s - self.params.buffer_s:
            self.buffer.popleft()
        if len(self.buffer) < self.min_fixes:
            return False
        self.fit(t_s)
        return True

    def _append(self, t_s: float, d_px_m: float, d_py_m: float, d_yaw_rad: float, distance_m: float) -> bool:
        """One fix into the buffer, counted; False (not kept) when it is not finite."""
        self.counts["fixes"] += 1
        if not all(math.isfinite(v) for v in (t_s, d_px_m, d_py_m, d_yaw_rad)):
            self.counts["nonfinite"] += 1
            return False
        self.buffer.append((t_s, d_px_m, d_py_m, math.remainder(d_yaw_rad, 2 * math.pi), self.weight(distance_m)))
        return True

    def refill(self, fixes: list[tuple[float, float, float, float, float]]) -> None:
        """Start again from these fixes, each (t, d_px, d_py, d_yaw, distance) as `add` takes
        them, in time order, and fit once on them all (a fit per fix would cost a RANSAC each)."""
        self.reset()
        for fix in fixes:
            self._append(*fix)
        while self.buffer and self.buffer[0][0] < self.buffer[-1][0] - self.params.buffer_s:
            self.buffer.popleft()
        if len(self.buffer) >= self.min_fixes:
            self.fit(self.buffer[-1][0])

    def fit(self, t_ref_s: float) -> None:
        p = self.params
        b = np.asarray(self.buffer, dtype=float)
        weights = np.ascontiguousarray(b[:, 4])  # all 1 when weight_distance_m is 0: the paper's fit
        for k, axis in enumerate(AXES, start=1):
            values = b[:, k]
            if axis == "yaw":  # keep the buffer on one branch around its circular mean
                mean = math.atan2(np.sin(values).mean(), np.cos(values).mean())
                values = mean + np.remainder(values - mean + np.pi, 2 * np.pi) - np.pi
            try:
                fit = mhe_fit(b[:, 0], values, t_ref_s, iterations=p.iterations, hypothesis_samples=p.hypothesis_samples,
                              subset_fraction=p.subset_fraction, ridge_offset=p.ridge_offset, ridge_velocity=p.ridge_velocity,
                              inlier_threshold=p.inlier_yaw_rad if axis == "yaw" else p.inlier_position_m,
                              min_samples=min(self.min_fixes, 5), seed=self.seed + self._fits, weights=weights)
            except EstimationError:
                self.counts["too_few"] += 1
                continue
            self.correction[axis] = AxisCorrection(fit["offset"], fit["velocity"], t_ref_s, fit["inliers"], fit["used"])
        self._fits += 1
        self.counts["fits"] += 1
        self.active = True

    def take_yaw(self, t_s: float) -> float:
        """The whole yaw correction now (0 before the first fit); the estimator takes it at a gate
        passage, less what it has already turned in."""
        return self.correction["yaw"].at(t_s) if self.active else 0.0
