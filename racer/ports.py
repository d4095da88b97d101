"""The ports a drone offers its flight program: a camera source, a sensor source and an
autopilot link. The simulated world implements them (racer/sim/world.py), and so do a real
camera (racer/flight/sources.py: an OpenCV V4L2 device or GStreamer pipeline), a flight-log
replayer, the test fakes, and later the MAVLink and Betaflight links.

Every read takes a timeout: a real source blocks up to it for data to arrive; a lockstep source
(whose clock the scheduler drives) answers at once with what is due. Reads never raise for a
missing sample: silence is for the failsafe to judge, not an exception.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from racer.messages import CameraFrame, LinkStatus, RateCommand, SensorPacket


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
