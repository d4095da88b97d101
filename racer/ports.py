"""The ports a drone offers its flight program: a camera source, a sensor source and an
autopilot link. The simulated world implements them (racer/sim/world.py), and so do a real
camera (racer/flight/sources.py: an OpenCV V4L2 device or GStreamer pipeline), a flight-log
replayer, the test fakes, and later the MAVLink and Betaflight links.

Every read takes a timeout: a real source blocks up to it for data to arrive; a lockstep source
(whose clock the scheduler drives) answers at once with what is due. Reads never raise for a
missing sample: silence is for the failsafe to judge, not an exception.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

import numpy as np

from racer.messages import EMPTY_IMU, EMPTY_RANGE, CameraFrame, ImuSamples, LinkStatus, RangeSamples, RateCommand, SensorPacket


@runtime_checkable
class CameraSource(Protocol):
    """One camera. `read` returns the newest frame not returned before (older unread ones are
    skipped and counted in `skipped`), or None if none came within the timeout."""

    name: str
    skipped: int

    def read(self, timeout_s: float) -> CameraFrame | None: ...

    def close(self) -> None: ...


@runtime_checkable
class SensorSource(Protocol):
    """IMU and range finder. `read` returns every sample since the last read (possibly none)."""

    def read(self, timeout_s: float) -> SensorPacket: ...

    def close(self) -> None: ...


@runtime_checkable
class AutopilotLink(Protocol):
    """The rate controller's command input. `send` never blocks for long; `status` says what
    the link knows of the autopilot's side."""

    def send(self, command: RateCommand) -> None: ...

    def status(self, t_s: float) -> LinkStatus: ...

    def close(self) -> None: ...


def _stack(blocks: list[np.ndarray]) -> np.ndarray:
    return blocks[0] if len(blocks) == 1 else np.vstack(blocks)


class SensorQueue:
    """A SensorSource over rows a producer puts (the simulated world, the simulator process's
    receiver): bounded to the newest `max_packets` puts when nobody reads (counted in
    `dropped`). `cond` is the producer's condition, so a read wakes on its notify."""

    def __init__(self, cond: threading.Condition, max_packets: int = 400) -> None:
        self.cond = cond
        self.max_packets = max_packets
        self.dropped = 0
        self._imu: list[np.ndarray] = []
        self._range: list[np.ndarray] = []

    def put(self, imu_rows: np.ndarray, range_rows: np.ndarray) -> None:
        """Under `cond`."""
        for rows, q in ((imu_rows, self._imu), (range_rows, self._range)):
            if len(rows):
                q.append(rows)
                if len(q) > self.max_packets:
                    del q[0]
                    self.dropped += 1

    def read(self, timeout_s: float) -> SensorPacket:
        with self.cond:
            if not self._imu and not self._range and timeout_s > 0:
                self.cond.wait(timeout_s)
            imu = ImuSamples(_stack(self._imu)) if self._imu else EMPTY_IMU
            rng = RangeSamples(_stack(self._range)) if self._range else EMPTY_RANGE
            self._imu, self._range = [], []
        return SensorPacket(imu, rng)

    def close(self) -> None:
        pass
