"""The camera mount's yaw, estimated in flight (ours; the paper calibrates the camera on the
ground and its Fig. S2 flies with the error).

A mount turned about the body's z axis from what the calibration says is invisible on a level
podium, where it looks like a heading error. Tilted in flight, though, the camera's view of the
vertical tells: the world's down as plain PnP sees it (six degrees of freedom; gates stand
upright), taken into the body through the believed mount, is the IMU's body-frame down turned
about the body's z axis by the mount's error (`mount_yaw_sample`). Every fix gives a sample
while the body leans enough; the median of the last `samples` of them (a sliding window), when
beyond `min_correction_deg` and their spread within `max_spread_deg`, turns the believed mount
back, and the samples start again.

Measured on austin (S.5, on vision, seeds 0-1, fixes within 8 m): with the believed mount
turned 10 deg the samples' medians were 10.9 and 7.9 deg (17 and 149 samples); with the exact
calibration -0.5 and -1.6 deg (IQR about 3 deg: the accelerometer's bias tilts the IMU's down
by about a degree). The window slides: a spread sample (take-off, a wild solution) holds a
decision back only while it is in it; a batch emptied after each look decided after austin's
S-turn, too late for gate 2. On the exact calibration it turns nothing on austin; on generated
tracks a few flights turn falsely just after take-off and turn back later.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from racer.geometry import matrix_from_euler

_DOWN = np.array([0.0, 0.0, 1.0])


def mount_yaw_sample(camera_from_gate: np.ndarray, world_from_gate: np.ndarray, body_from_camera: np.ndarray, roll_rad: float, pitch_rad: float,
                     min_lean: float = 0.3) -> float:
    """The believed mount's yaw error (rad, about the body's z axis; positive: the calibration
    has the camera turned further right, clockwise seen from above, than it is) one frame shows, or NaN where the body
    leans too little for it to show (the horizontal part of its down below `min_lean`).
    `camera_from_gate`: plain PnP's rotation; roll and pitch: the attitude estimate's."""
    down_camera = camera_from_gate @ (world_from_gate.T @ _DOWN)
    seen = body_from_camera @ down_camera
    imu = matrix_from_euler(roll_rad, pitch_rad, 0.0).T @ _DOWN
    if math.hypot(imu[0], imu[1]) < min_lean or not np.isfinite(seen).all():
        return math.nan
    return math.atan2(imu[0] * seen[1] - imu[1] * seen[0], imu[0] * seen[0] + imu[1] * seen[1])


@dataclass
class MountYaw:
    max_distance_m: float = 14.0  # fixes farther than this are not used (plain PnP's attitude is poor there)
    samples: int = 20  # a median of this many decides
    min_correction_deg: float = 6.5  # smaller medians are left alone (the IMU's tilt error moves them by 1-2 deg, and by 3.5-5.8 for a window in a slalom's alternating banks)
    max_sample_deg: float = 30.0  # a larger sample is a bad solution, not a mount
    max_spread_deg: float = 5.0  # a window whose samples spread wider (interquartile) decides nothing: seen on take-off, gates 13 m off, 20 deg
    max_tilt_rate_dps: float = 120.0  # frames taken while roll or pitch change faster are not used (an attitude a frame's time off shows as a mount)
    corrected_rad: float = 0.0  # the believed mount turned so far
    _window: deque = field(default_factory=deque)

    def add(self, sample_rad: float, distance_m: float, tilt_rate_radps: float) -> float | None:
        """One fix's sample, from a gate `distance_m` away, taken while roll and pitch changed at
        `tilt_rate_radps`; the turn (rad) to give the believed mount when the window decides
        (then the window starts again), else None."""
        if not (math.isfinite(sample_rad) and distance_m <= self.max_distance_m and abs(sample_rad) <= math.radians(self.max_sample_deg)
                and tilt_rate_radps <= math.radians(self.max_tilt_rate_dps)):
            return None
        self._window.append(sample_rad)
        if len(self._window) > self.samples:  # sliding: the oldest sample leaves
            self._window.popleft()
        if len(self._window) < self.samples:
            return None
        q25, median, q75 = (float(v) for v in np.percentile(self._window, [25, 50, 75]))
        if abs(median) < math.radians(self.min_correction_deg) or q75 - q25 > math.radians(self.max_spread_deg):
            return None
        self._window.clear()  # its samples saw the mount before this turn
        self.corrected_rad -= median
        return -median
