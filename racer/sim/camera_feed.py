"""The simulated camera of the flying drone: frames of the active camera, rendered from the
true pose at each exposure, delivered after the calibration's delay (or dropped).

`due(t_s)` gives every `CameraFrame` whose arrival time has come, in order; the simulated world
(racer/sim/world.py) serves them through its camera port. The image is rendered when first
read, so frames a busy vision thread skips cost nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, Future

import numpy as np

from racer.camera import CameraSet, FrameClock
from racer.messages import CameraFrame, StateSample
from racer.geometry import matrix_from_quat
from racer.sim.render import CameraPose, Effects, Frame, Renderer
from racer.sim.scenery import Environment, build_scene
from racer.track import Track


class SimulatedCamera:
    """Renders the `side` ('left' or 'right') centre camera of `cameras` in `environment`.

    A frame renders when its image is first read, or earlier on `render_pool` (one worker):
    every frame as soon as it is exposed (`render_all`, real time), or the one frame the
    vision will take next (`prefetch`, lockstep: it renders while GateNet runs on the frame
    before, and the renders happen in the same order as without it, so a seed gives the same
    pixels)."""

    def __init__(self, cameras: CameraSet, side: str, track: Track, environment: Environment, seed: int, exposure: float = 1.0,
                 render_pool: Executor | None = None, render_all: bool = False) -> None:
        self.camera = cameras.active(side)
        self.timing = cameras.timing
        self.renderer = Renderer(self.camera, build_scene(track, environment, seed=seed), seed=seed + 1)
        self.clock = FrameClock(cameras.timing, seed=seed + 2)
        self.effects = Effects(exposure=exposure, exposure_s=cameras.timing.exposure_s)
        self._next = self.clock.next_frame()
        self._pending: list[CameraFrame] = []
        self.dropped = 0
        self.render_pool = render_pool
        self.render_all = render_all and render_pool is not None
        self.render_dropped = 0
        self.renders: dict[int, Future] = {}  # frame index -> its render on the pool
        self._states: dict[int, StateSample] = {}  # frame index -> true state at its exposure, until rendered

    def render_at(self, state: StateSample) -> Frame:
        """The frame at the true `state`, with its labels (tests, tools)."""
        return self.renderer.render(self._pose(state), self.effects)

    def image_at(self, state: StateSample) -> np.ndarray:
        """The image alone at the true `state`: what the flight reads (the same pixels)."""
        return self.renderer.render_image(self._pose(state), self.effects)

    def _pose(self, state: StateSample) -> CameraPose:
        rot_b = matrix_from_quat(state.attitude_world_from_body)
        rot_c, pos_c = self.camera.world_from_camera(rot_b, state.position_ned_m)
        rate_c = self.camera.body_from_camera.T @ np.asarray(state.rate_body_radps)
        return CameraPose(rot_c, pos_c, np.asarray(state.velocity_ned_mps), rate_c)

    def expose(self, t_s: float, state_at: Callable[[float], StateSample]) -> None:
        """Renders every frame whose exposure time is <= t_s; `state_at(t)` gives the true
        state at an exposure time (the flight loop passes its latest truth sample)."""
        while self._next[1] <= t_s:
            index, t_exp, t_arr = self._next
            if t_arr is None:
                self.dropped += 1
            else:
                self._states[index] = state_at(t_exp)
                if self.render_all:
                    # a render worker behind the camera drops the older frames it has not begun
                    # (counted as dropped), as a camera whose pipeline is full does
                    for k, fut in list(self.renders.items()):
                        if k < index and fut.cancel():
                            self.renders.pop(k)
                            self.render_dropped += 1
                    self.submit(index)
                self._pending.append(CameraFrame(index, self.camera.name, t_exp, t_arr, self.timing.exposure_s, _render=lambda i=index: self._image(i)))
            self._next = self.clock.next_frame()

    def submit(self, index: int) -> None:
        """Start rendering frame `index` on the pool (once)."""
        if self.render_pool is not None and index not in self.renders and index in self._states:
            self.renders[index] = self.render_pool.submit(self.image_at, self._states.pop(index))

    def rendered(self, index: int) -> bool | None:
        """True when frame `index` is rendered, False while it is being rendered, None when it
        never will be (dropped by the render worker)."""
        fut = self.renders.get(index)
        if fut is None:
            return None if self.render_all and index not in self._states else True
        return fut.done() or False

    def _image(self, index: int) -> np.ndarray:
        # Through the pool when there is one, so that every render runs on its one worker in
        # the order asked for (the renderer is not thread-safe, and its noise is sequential).
        self.submit(index)
        fut = self.renders.pop(index, None)
        if fut is not None:
            return fut.result()
        return self.image_at(self._states.pop(index))

    def forget(self, index: int, cancel: bool) -> None:
        """Frame `index` will never be read: drop its state, and with `cancel` its render if
        not begun (real time; lockstep lets a begun-or-not render run, so that the renderer's
        noise does not depend on timing)."""
        self._states.pop(index, None)
        fut = self.renders.pop(index, None)
        if fut is not None and cancel:
            fut.cancel()

    def due(self, t_s: float) -> list[CameraFrame]:
        """Frames that have arrived by t_s, oldest first."""
        ready = [f for f in self._pending if f.t_arrival_s <= t_s]
        self._pending = [f for f in self._pending if f.t_arrival_s > t_s]
        return ready
