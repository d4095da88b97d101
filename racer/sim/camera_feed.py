"""The simulated camera of the flying drone: frames of the active camera, rendered from the
true pose at each exposure, delivered after the calibration's delay (or dropped).

The vision thread receives `TimedFrame`s through `due(t_s)`: every frame whose arrival time has
come, in order. In lockstep mode the flight loop calls it after advancing the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from racer.camera import CameraSet, FrameClock
from racer.flight.messages import StateSample
from racer.geometry import matrix_from_quat
from racer.sim.render import CameraPose, Effects, Frame, Renderer
from racer.sim.scenery import Environment, build_scene
from racer.track import Track


@dataclass
class TimedFrame:
    """A frame of the simulated camera. The image is rendered when `frame` is first read, so
    frames a busy vision thread skips cost nothing."""

    index: int
    t_exposure_s: float  # middle of the exposure, on the simulated clock
    t_arrival_s: float  # when the vision thread gets it
    camera: str
    _render: Callable[[], Frame] = field(repr=False)
    _frame: Frame | None = field(default=None, repr=False)

    @property
    def frame(self) -> Frame:
        if self._frame is None:
            self._frame = self._render()
        return self._frame


class SimulatedCamera:
    """Renders the `side` ('left' or 'right') centre camera of `cameras` in `environment`."""

    def __init__(self, cameras: CameraSet, side: str, track: Track, environment: Environment, seed: int, exposure: float = 1.0) -> None:
        self.camera = cameras.active(side)
        self.timing = cameras.timing
        self.renderer = Renderer(self.camera, build_scene(track, environment, seed=seed), seed=seed + 1)
        self.clock = FrameClock(cameras.timing, seed=seed + 2)
        self.effects = Effects(exposure=exposure, exposure_s=cameras.timing.exposure_s)
        self._next = self.clock.next_frame()
        self._pending: list[TimedFrame] = []
        self.dropped = 0

    def render_at(self, state: StateSample) -> Frame:
        rot_b = matrix_from_quat(state.attitude_world_from_body)
        rot_c, pos_c = self.camera.world_from_camera(rot_b, state.position_ned_m)
        rate_c = self.camera.body_from_camera.T @ np.asarray(state.rate_body_radps)
        return self.renderer.render(CameraPose(rot_c, pos_c, np.asarray(state.velocity_ned_mps), rate_c), self.effects)

    def expose(self, t_s: float, state_at: Callable[[float], StateSample]) -> None:
        """Renders every frame whose exposure time is <= t_s; `state_at(t)` gives the true
        state at an exposure time (the flight loop passes its latest truth sample)."""
        while self._next[1] <= t_s:
            index, t_exp, t_arr = self._next
            if t_arr is None:
                self.dropped += 1
            else:
                state = state_at(t_exp)
                self._pending.append(TimedFrame(index, t_exp, t_arr, self.camera.name, lambda s=state: self.render_at(s)))
            self._next = self.clock.next_frame()

    def due(self, t_s: float) -> list[TimedFrame]:
        """Frames that have arrived by t_s, oldest first."""
        ready = [f for f in self._pending if f.t_arrival_s <= t_s]
        self._pending = [f for f in self._pending if f.t_arrival_s > t_s]
        return ready
