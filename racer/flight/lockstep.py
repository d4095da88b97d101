"""Lockstep: the simulator's clock drives every onboard component at its rate, reproducible
from a seed and as fast as the CPU allows (experiments and tests).

Each control period: the control step on the latest estimate, its command to the autopilot
port, the world advanced one period, every sensor sample into the estimator, then the vision
thread modelled: when it is free it takes the newest frame that has arrived (older ones are
skipped, as a thread reading the latest frame does), and its result reaches the estimator
`latency_s` later: a configured constant by default, so that the same seed gives the same
flight, or the measured compute time of the pipeline (`latency_s=None`).

The world is anything with `advance_to(t_s)` and `ended` (racer/sim/world.py's SimWorld);
the onboard components are the same objects the real-time threads run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from racer.flight.faults import FaultPlan
from racer.flight.onboard import OnboardProgram
from racer.messages import disarmed
from racer.ports import AutopilotLink, CameraSource, SensorSource
from racer.vision.pipeline import PerceptionResult

DEFAULT_VISION_LATENCY_S = 0.020  # ours: the lite pipeline's ~5 ms on 2 CPU cores, rounded up towards the paper's 17 ms on the Xavier


class LockstepWorld(Protocol):
    @property
    def ended(self) -> bool: ...

    def advance_to(self, t_end_s: float) -> None: ...


class LockstepVision:
    """The vision thread on the simulated clock."""

    def __init__(self, program: OnboardProgram, camera: CameraSource, latency_s: float | None, faults: FaultPlan | None = None) -> None:
        self.program = program
        self.camera = camera
        self.latency_s = latency_s
        self.faults = faults or FaultPlan()
        self._busy_until = -1.0
        self._in_flight: tuple[float, PerceptionResult] | None = None

    def step(self, t_s: float) -> None:
        self._deliver(t_s)
        if self._busy_until > t_s or not self.program.racing:
            return
        frame = self.camera.read(0.0)
        if frame is None:
            return
        self.program.busy("vision", t_s)
        if self.faults.active("vision-stall", frame.t_exposure_s):
            self._busy_until = self.faults.end_of("vision-stall", frame.t_exposure_s)  # the thread hangs on this frame
            return
        prefetch = getattr(self.camera, "prefetch", None)
        if prefetch is not None and self.latency_s is not None:
            # the frame it takes next renders on the world's worker while GateNet runs on this one
            prefetch(self._next_read_s(t_s + self.latency_s))
        result = self.program.process_frame(frame)
        latency = self.latency_s
        if result is None:
            self._busy_until = t_s + (latency or 0.0)
            self.program.busy("vision", None)
            return
        if latency is None:
            latency = result.timings_ms["total"] / 1e3
        self._busy_until = t_s + latency
        self._in_flight = (self._busy_until, result)
        self._deliver(t_s)

    def _next_read_s(self, t_free_s: float) -> float:
        """The first control tick at or after the vision is free: when it reads next."""
        dt = self.program.dt_s
        return math.ceil(t_free_s / dt - 1e-9) * dt

    def _deliver(self, t_s: float) -> None:
        if self._busy_until <= t_s:
            self.program.busy("vision", None)
        if self._in_flight is not None and self._in_flight[0] <= t_s:
            t_done, result = self._in_flight
            self._in_flight = None
            self.program.deliver(result, t_done)

    @property
    def skipped(self) -> int:
        return self.camera.skipped


def run_lockstep(world: LockstepWorld, program: OnboardProgram, sensors: SensorSource, camera: CameraSource | None, link: AutopilotLink,
                 latency_s: float | None = DEFAULT_VISION_LATENCY_S, faults: FaultPlan | None = None,
                 after_tick: Callable[[float], None] | None = None, stop: Callable[[], bool] | None = None) -> float:
    """Flies until the world ends the run or `stop()` says so (checked once a tick: a signal
    never interrupts a tick half-way); returns the simulated time. The last command sent is a
    disarm."""
    dt = program.dt_s
    vision = LockstepVision(program, camera, latency_s, faults) if camera is not None and program.pipeline is not None else None
    tick = 0
    while not world.ended and not (stop is not None and stop()):
        t = tick * dt
        link.send(program.control_step(t, link.status(t)))
        tick += 1
        t = tick * dt
        world.advance_to(t)
        program.on_sensors(sensors.read(0.0))
        if vision is not None:
            vision.step(t)
        if after_tick is not None:
            after_tick(t)
    t = tick * dt
    link.send(disarmed(t))
    if vision is not None:
        program.stats.frames_skipped = vision.skipped
    return t
