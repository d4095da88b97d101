"""The simulated world behind the ports: the Racer AI's physics, its IMU and range finder, its
cameras, the Betaflight-style autopilot's command input, and the referee.

The world is built from the **true** track, vehicle and calibration; the onboard program is
built from the **believed** ones (by default the same files). Nothing the onboard program does
reaches the world except through `sensors`, `camera(name)` and `autopilot`, the ports a real
drone offers (racer/ports.py).

One lock guards the simulation, so the same world serves the lockstep scheduler (which calls
`advance_to` itself) and the real-time runner (whose world thread calls `advance_to` with the
wall clock while the onboard threads read the ports).
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from racer.camera import CameraSet
from racer.messages import (
    POS,
    QUAT,
    VEL,
    CameraFrame,
    LinkStatus,
    RateCommand,
    StateSample,
    TruthSamples,
    state_from_truth_row,
)
from racer.geometry import euler_from_quat
from racer.ports import SensorQueue
from racer.priority import lower_thread_priority
from racer.sim.camera_feed import SimulatedCamera
from racer.sim.drone import SimulatedRacer
from racer.sim.referee import GatePassage, Referee, RunEnd
from racer.sim.scenery import Environment
from racer.sim.vehicle import Vehicle
from racer.track import Track


@dataclass(frozen=True)
class AutopilotFailsafe:
    """The rate controller's own answer to a silent command link, after Betaflight's RX-loss
    failsafe: the last command is held for `hold_s`, then the autopilot levels the drone on
    its own attitude estimate (angle mode) with a throttle a little under hover, so that it
    sinks slowly, and disarms after `disarm_after_s`. Commands coming back end it."""

    hold_s: float = 0.1  # Betaflight declares RX loss after 100 ms without valid frames
    level_gain_per_s: float = 4.0  # ours: angle-mode rate per radian of tilt
    throttle_of_hover: float = 0.92  # ours: about 0.5 m/s of sink at hover tilt
    disarm_after_s: float = 10.0


AUTOPILOT_LOOP_S = 0.01  # ours: the simulated autopilot's angle loop in its failsafe


class SimWorld:
    """The simulated Racer AI in its hall. `takeoff_t_s`: when the flight program will take
    off (the referee's time limit and the lap count from then)."""

    def __init__(self, track: Track, vehicle: Vehicle, cameras: CameraSet, environment: Environment | None, seed: int,
                 takeoff_t_s: float = 0.0, failsafe: AutopilotFailsafe | None = None, realtime: bool = False) -> None:
        """`realtime`: the cameras render every frame on the world's render worker as it is
        exposed and deliver it once rendered; else (lockstep) a frame renders when the vision
        takes it, ahead of time when the vision says which (`prefetch`)."""
        self.track = track
        self.cameras = cameras
        self.environment = environment
        self.seed = seed
        self.takeoff_t_s = takeoff_t_s
        self.failsafe = failsafe or AutopilotFailsafe()
        self.drone = SimulatedRacer(vehicle, track, seed)
        self.referee = Referee(track)
        self.lock = threading.Condition()
        self.t_s = 0.0
        self.truth_sink: Callable[[TruthSamples], None] | None = None
        self.passage_sink: Callable[[GatePassage], None] | None = None
        self._truth_recent = np.zeros((0, 22))
        self._cameras: dict[str, SimCameraPort] = {}
        self.realtime = realtime
        # real time: the render worker yields the CPU to the world's clock and the flight's threads (racer/priority.py)
        init = lower_thread_priority if realtime else None
        self._render_pool = ThreadPoolExecutor(1, thread_name_prefix="sim-render", initializer=init) if environment is not None else None
        self.sensors = SensorQueue(self.lock)  # the IMU and range finder
        self.autopilot = SimAutopilot(self)
        # lap statistics, from the truth
        self.top_speed_mps = 0.0
        self.path_length_m = 0.0
        self._speed_sum, self._speed_n = 0.0, 0
        self._last_pos = self.drone.start_ned_m.copy()

    # ---- the ports -----------------------------------------------------------------------
    def camera(self, name: str) -> SimCameraPort:
        """The camera port of one of the drone's cameras ('right_centre', ...); needs an
        environment to render."""
        if self.environment is None:
            raise ValueError("this simulated world has no environment to render cameras in")
        if name not in self._cameras:
            side = name.removesuffix("_centre")
            cam = SimulatedCamera(self.cameras, side, self.track, self.environment, self.seed, render_pool=self._render_pool, render_all=self.realtime)
            self._cameras[name] = SimCameraPort(self, cam)
            self._cameras[name].wait_for_render = self.realtime
        return self._cameras[name]

    def close(self) -> None:
        if self._render_pool is not None:
            self._render_pool.shutdown(wait=True, cancel_futures=True)

    # ---- the clock -----------------------------------------------------------------------
    @property
    def ended(self) -> bool:
        return self.referee.end is not None

    def advance_to(self, t_end_s: float) -> None:
        """Simulate up to t_end_s: physics, sensors into the sensor port, frames exposed and
        arrived into the camera ports, the referee."""
        with self.lock:
            if t_end_s <= self.t_s or self.ended:
                return
            # the autopilot's own failsafe levels the drone at 100 Hz: sub-step while it may fly
            while self.autopilot.silent_after(t_end_s) and t_end_s - self.t_s > AUTOPILOT_LOOP_S + 1e-9:
                self._advance(self.t_s + AUTOPILOT_LOOP_S)
                if self.ended:
                    return
            self._advance(t_end_s)

    def _advance(self, t_end_s: float) -> None:
        """Under the lock: one step of the physics and what follows from it."""
        self.autopilot.apply(t_end_s)
        batch = self.drone.advance_to(t_end_s)
        self.t_s = t_end_s
        self.sensors.put(batch.imu, batch.range)
        tr = batch.truth
        if len(tr):
            self._truth_recent = np.vstack([self._truth_recent[-200:], tr])
            if self.truth_sink is not None:
                self.truth_sink(TruthSamples(tr))
            self._judge(tr)
        for port in self._cameras.values():
            port.camera.expose(t_end_s, self._truth_at)
            port.arrive(t_end_s)
        self.lock.notify_all()

    def _judge(self, tr: np.ndarray) -> None:
        n_before = len(self.referee.passages)
        end = self.referee.judge(tr[:, 0], tr[:, POS], tr[:, VEL])
        if self.passage_sink is not None:
            for p in self.referee.passages[n_before:]:
                self.passage_sink(p)
        lap_end = self.referee.end_t_s if end is not None else math.inf
        # The lap's statistics over a handful of rows: plain floats cost a tenth of numpy here.
        rows = [r for r in tr[:, :7].tolist() if self.takeoff_t_s <= r[0] <= lap_end]
        if rows:
            speeds = [math.sqrt(r[4] * r[4] + r[5] * r[5] + r[6] * r[6]) for r in rows]
            self.top_speed_mps = max(self.top_speed_mps, max(speeds))
            self._speed_sum += _sum(speeds)
            self._speed_n += len(speeds)
            last, steps = self._last_pos, []
            for r in rows:
                dx, dy, dz = r[1] - last[0], r[2] - last[1], r[3] - last[2]
                steps.append(math.sqrt(dx * dx + dy * dy + dz * dz))
                last = r[1:4]
            self.path_length_m += _sum(steps)
            self._last_pos = last
        if end is None:
            self.referee.timeout(self.t_s - self.takeoff_t_s)

    def _truth_at(self, t_s: float) -> StateSample:
        tt = self._truth_recent[:, 0]
        k = int(np.clip(np.searchsorted(tt, t_s), 0, len(tt) - 1))
        return state_from_truth_row(self._truth_recent[k])

    # ---- what only a simulation knows -----------------------------------------------------
    def truth(self) -> StateSample:
        with self.lock:
            if len(self._truth_recent):
                return state_from_truth_row(self._truth_recent[-1])
            return self.drone.truth()

    @property
    def mean_speed_mps(self) -> float:
        return self._speed_sum / self._speed_n if self._speed_n else 0.0

    def end(self) -> tuple[RunEnd | None, str]:
        return self.referee.end, self.referee.end_detail


def _sum(xs: list[float]) -> float:
    """Left to right from the first term, as numpy sums a row of fewer than 8 (the shipped
    200 Hz truth gives 4 a step; numpy sums 8 or more pairwise, so a faster truth rate differs
    from the numpy sum in the last bits)."""
    total = xs[0]
    for x in xs[1:]:
        total += x
    return total


class SimCameraPort:
    """One simulated camera (a CameraSource). A frame is readable once its arrival time has
    come; in real time (`wait_for_render`) also only once its render is done, as a real camera
    delivers a finished image, and frames skipped unread are not rendered at all."""

    def __init__(self, world: SimWorld, camera: SimulatedCamera) -> None:
        self.world = world
        self.camera = camera
        self.name = camera.camera.name
        self.skipped = 0
        self.wait_for_render = False
        self._ready: list[CameraFrame] = []

    def arrive(self, t_s: float) -> None:
        """Under the world's lock: frames whose arrival time has come become readable."""
        due = self.camera.due(t_s)
        self._ready.extend(due)
        if self.wait_for_render:
            for f in due:
                fut = self.camera.renders.get(f.index)
                if fut is not None:
                    fut.add_done_callback(self._rendered)

    def _rendered(self, _fut) -> None:  # noqa: ANN001
        with self.world.lock:
            self.world.lock.notify_all()

    def read(self, timeout_s: float) -> CameraFrame | None:
        w = self.world
        with w.lock:
            frames = self._readable()
            if not frames and timeout_s > 0:
                w.lock.wait_for(lambda: bool(self._readable()), timeout_s)
                frames = self._readable()
            if not frames:
                return None
            newest = frames[-1]
            self.skipped += len(frames) - 1
            for f in self._ready:
                if f.index < newest.index:
                    self.camera.forget(f.index, cancel=self.wait_for_render)
            self._ready = [f for f in self._ready if f.index > newest.index]
            return newest

    def prefetch(self, t_free_s: float) -> None:
        """Lockstep: the vision will next read at t_free_s; render the frame it will take then
        (the newest to have arrived by then) while it works on this one."""
        with self.world.lock:
            cands = [f for f in self._ready + self.camera._pending if f.t_arrival_s <= t_free_s]
            if cands:
                self.camera.submit(cands[-1].index)

    def _readable(self) -> list[CameraFrame]:
        if not self.wait_for_render:
            return self._ready
        out = []
        gone = False
        for f in self._ready:
            state = self.camera.rendered(f.index)
            if state is None:
                gone = True  # dropped by the render worker: this frame never arrives
            elif state:
                out.append(f)
        if gone:
            self._ready = [f for f in self._ready if self.camera.rendered(f.index) is not None]
        return out

    def close(self) -> None:
        pass


class SimAutopilot:
    """The Betaflight-style rate controller's command input (an AutopilotLink), with its own
    RX-loss failsafe (AutopilotFailsafe). Every command received is acknowledged at once, as
    a MAVLink autopilot answers with its attitude target."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self._last: RateCommand | None = None
        self._t_last_rx_s = math.nan
        self.sent = 0
        self.in_failsafe = False
        self.failsafe_s = 0.0  # seconds spent in the failsafe
        self.disarmed = False

    def send(self, command: RateCommand) -> None:
        w = self.world
        with w.lock:
            self._last = command
            self._t_last_rx_s = w.t_s
            self.sent += 1

    def status(self, t_s: float) -> LinkStatus:
        with self.world.lock:
            return LinkStatus(t_s, True, self._t_last_rx_s, self.sent, 0, self.in_failsafe)

    def close(self) -> None:
        pass

    def silent_after(self, t_s: float) -> bool:
        """Whether the link will have been silent past the hold time by t_s."""
        return self._last is not None and not self.disarmed and t_s - self._t_last_rx_s > self.world.failsafe.hold_s

    def apply(self, t_end_s: float) -> None:
        """Under the world's lock, before the physics advance to t_end_s: the command the rate
        controller flies on over this step."""
        w, fs, drone = self.world, self.world.failsafe, self.world.drone
        cmd = self._last
        if cmd is None or self.disarmed:
            drone.send(RateCommand(w.t_s, 0.0, 0.0, 0.0, 0.0))
            return
        silent_s = w.t_s - self._t_last_rx_s
        if silent_s <= fs.hold_s:
            self.in_failsafe = False
            drone.send(cmd if cmd.armed else RateCommand(cmd.t_s, 0.0, 0.0, 0.0, 0.0))
            return
        # RX loss: angle mode on the autopilot's own attitude (the truth here), sink slowly
        self.in_failsafe = True
        self.failsafe_s += t_end_s - w.t_s
        if silent_s > fs.hold_s + fs.disarm_after_s or not cmd.armed:
            self.disarmed = True
            drone.send(RateCommand(w.t_s, 0.0, 0.0, 0.0, 0.0))
            return
        row = w._truth_recent[-1] if len(w._truth_recent) else drone.dynamics.state_row()[0]
        roll, pitch, _ = euler_from_quat(row[QUAT])
        k = fs.level_gain_per_s
        cos_tilt = max(math.cos(roll) * math.cos(pitch), 0.5)
        throttle = fs.throttle_of_hover * drone.hover_throttle_frac / cos_tilt
        drone.send(RateCommand(w.t_s, -k * roll, -k * pitch, 0.0, min(throttle, 1.0)))
