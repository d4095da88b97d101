"""Injected faults, for tests and for users (`racer fly --fault KIND@T[+DURATION]`): wrappers
around the ports (sensors, camera, autopilot link) and the GateNet runtime that break them on
schedule. Times are on the flight clock, judged by each message's own sample time, so a fault
falls on the same samples in lockstep and in real time. Without a duration a fault lasts to the
end of the flight.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

import numpy as np

from racer.errors import ConfigError
from racer.messages import CameraFrame, ImuSamples, LinkStatus, RateCommand, SensorPacket
from racer.ports import AutopilotLink, CameraSource, SensorSource

KINDS = {
    "imu-nan": "IMU samples become NaN",
    "imu-silent": "no IMU samples",
    "imu-stuck": "the IMU repeats its last sample",
    "camera-freeze": "the camera repeats its last image",
    "camera-lost": "no camera frames",
    "link-loss": "commands to the autopilot are lost",
    "vision-stall": "the vision thread stops answering",
    "gatenet-nan": "GateNet's output becomes NaN",
}
TRUTH_FAULTS = ("link-loss",)  # the kinds that act when the drone flies on ground truth (no IMU, camera or GateNet in its loop)
_SPEC = re.compile(r"^(?P<kind>[a-z-]+)@(?P<t>[0-9.]+)(\+(?P<d>[0-9.]+))?$")


@dataclass(frozen=True)
class Fault:
    kind: str
    t_s: float
    duration_s: float = math.inf

    def active(self, t_s: float) -> bool:
        return self.t_s <= t_s < self.t_s + self.duration_s

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t_s": self.t_s, "duration_s": None if math.isinf(self.duration_s) else self.duration_s}


def parse_fault(spec: str) -> Fault:
    """'imu-nan@3' or 'link-loss@4.5+0.5'; a ConfigError naming --fault otherwise."""
    m = _SPEC.match(spec.strip())
    if m is None:
        raise ConfigError("--fault", "", f"expected KIND@T or KIND@T+DURATION (seconds), got {spec!r}")
    kind = m["kind"]
    if kind not in KINDS:
        raise ConfigError("--fault", "", f"unknown fault {kind!r} (have: {', '.join(KINDS)})")
    try:
        t = float(m["t"])
        d = float(m["d"]) if m["d"] is not None else math.inf
    except ValueError:
        raise ConfigError("--fault", "", f"expected KIND@T or KIND@T+DURATION (seconds), got {spec!r}") from None
    if not (math.isfinite(t) and t >= 0 and d > 0):
        raise ConfigError("--fault", "", f"expected a finite start >= 0 s and a duration > 0 s, got {spec!r}")
    return Fault(kind, t, d)


@dataclass(frozen=True)
class FaultPlan:
    faults: tuple[Fault, ...] = ()

    def active(self, kind: str, t_s: float) -> bool:
        return any(f.kind == kind and f.active(t_s) for f in self.faults)

    def has(self, kind: str) -> bool:
        return any(f.kind == kind for f in self.faults)

    def end_of(self, kind: str, t_s: float) -> float:
        """When the fault of this kind active at t_s ends (t_s if none is)."""
        ends = [f.t_s + f.duration_s for f in self.faults if f.kind == kind and f.active(t_s)]
        return max(ends) if ends else t_s

    def __bool__(self) -> bool:
        return bool(self.faults)


class FaultySensors:
    def __init__(self, inner: SensorSource, plan: FaultPlan) -> None:
        self.inner, self.plan = inner, plan
        self._last_row: np.ndarray | None = None

    def read(self, timeout_s: float) -> SensorPacket:
        packet = self.inner.read(timeout_s)
        rows = packet.imu.rows
        if not len(rows):
            return packet
        t = rows[:, 0]
        keep = np.ones(len(rows), bool)
        out = rows.copy()
        for k in range(len(rows)):
            if self.plan.active("imu-silent", t[k]):
                keep[k] = False
            elif self.plan.active("imu-nan", t[k]):
                out[k, 1:] = np.nan
            elif self.plan.active("imu-stuck", t[k]) and self._last_row is not None:
                out[k, 1:] = self._last_row
            else:
                self._last_row = rows[k, 1:].copy()
        return SensorPacket(ImuSamples(out[keep]), packet.range)

    def close(self) -> None:
        self.inner.close()


class FaultyCamera:
    def __init__(self, inner: CameraSource, plan: FaultPlan) -> None:
        self.inner, self.plan = inner, plan
        self.name = inner.name
        self._last: np.ndarray | None = None

    @property
    def skipped(self) -> int:
        return self.inner.skipped

    def read(self, timeout_s: float) -> CameraFrame | None:
        frame = self.inner.read(timeout_s)
        if frame is None:
            return None
        t = frame.t_exposure_s
        if self.plan.active("camera-lost", t):
            return None
        if self.plan.active("camera-freeze", t) and self._last is not None:
            return replace(frame, _image=self._last, _render=None)
        if self.plan.has("camera-freeze"):
            self._last = frame.image
        return frame

    def close(self) -> None:
        self.inner.close()


class FaultyLink:
    def __init__(self, inner: AutopilotLink, plan: FaultPlan) -> None:
        self.inner, self.plan = inner, plan
        self.lost = 0

    def send(self, command: RateCommand) -> None:
        if self.plan.active("link-loss", command.t_s):
            self.lost += 1
            return
        self.inner.send(command)

    def status(self, t_s: float) -> LinkStatus:
        return self.inner.status(t_s)

    def close(self) -> None:
        self.inner.close()


class FaultyRuntime:
    """GateNet whose output turns NaN while `gatenet-nan` is active at the frame's exposure
    time (`frame_time_s`, which the onboard program sets on any runtime before a frame)."""

    def __init__(self, inner, plan: FaultPlan) -> None:  # noqa: ANN001 - a GateNetRuntime
        self.inner, self.plan = inner, plan
        self.input_size_px = inner.input_size_px
        self.frame_time_s = 0.0

    def __getattr__(self, name: str):  # noqa: ANN204 - the runtime's other attributes
        return getattr(self.inner, name)

    def infer(self, x: np.ndarray) -> np.ndarray:
        y = self.inner.infer(x)
        return np.full_like(y, np.nan) if self.plan.active("gatenet-nan", self.frame_time_s) else y


def wrap_ports(sensors: SensorSource, camera: CameraSource | None, link: AutopilotLink, plan: FaultPlan):  # noqa: ANN201
    """The ports with the plan's faults in them (unchanged when the plan is empty)."""
    if not plan:
        return sensors, camera, link
    return FaultySensors(sensors, plan), (FaultyCamera(camera, plan) if camera is not None else None), FaultyLink(link, plan)
