"""The simulated world in a process of its own, on the wall clock: what the real-time flight
flies against.

A real drone's flight computer gets its sensor samples and camera frames from outside; so does
the onboard program here. In one process the simulator's Python (physics bookkeeping, the
referee, the renderer's projection) would share the onboard program's interpreter lock, and
the vision thread would wait for it. The child process runs a `SimWorld` advanced to the wall
clock every 2.5 ms, renders each frame on its worker between exposure and arrival, and sends:
sensor packets, ground truth (for the log and the referee's verdict only), gate passages, the
autopilot's acknowledgements and the end of the run through a pipe; frames through a ring of
shared-memory slots. Commands come back through a second pipe. Both sides read the same
CLOCK_MONOTONIC, so the flight clock is one.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import multiprocessing.connection
import threading
import time
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np

from racer.errors import RacerError
from racer.ports import SensorQueue
from racer.messages import (
    CameraFrame,
    LinkStatus,
    RateCommand,
    StateSample,
    TruthSamples,
    state_from_truth_row,
)

WORLD_STEP_S = 0.0025
MAX_PACKETS = 400  # sensor packets kept for a reader that stopped reading (1 s of them)
SLOTS = 8  # frames in flight between the processes; a slot is reused after 8 frames (133 ms), and the reader copies it at once
START_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class WorldSpec:
    """What the child builds its SimWorld from (all picklable)."""

    track: object
    vehicle: object
    cameras: object
    environment: object
    seed: int
    takeoff_t_s: float
    camera_names: tuple[str, ...]


def _child(spec: WorldSpec, cmd_conn, out_conn, shm_name: str | None, shape: tuple[int, int, int] | None) -> None:  # noqa: ANN001, C901
    from racer.sim.world import SimWorld

    world = SimWorld(spec.track, spec.vehicle, spec.cameras, spec.environment, spec.seed, takeoff_t_s=spec.takeoff_t_s, realtime=True)
    ports = [world.camera(n) for n in spec.camera_names] if spec.environment is not None else []
    shm = shared_memory.SharedMemory(name=shm_name) if shm_name else None
    slots, seq = _views(shm, shape) if shm is not None else (None, None)
    truth: list[np.ndarray] = []
    passages: list[dict] = []
    world.truth_sink = lambda s: truth.append(s.rows)
    world.passage_sink = lambda p: passages.append(p.to_record())
    out_conn.send(("ready",))
    msg = cmd_conn.recv()
    if msg[0] != "start":
        return
    t0 = msg[1]
    slot = 0
    stopping = False
    out_conn.send([("truth", world.drone.dynamics.state_row())])
    try:
        while not stopping:
            t = time.monotonic() - t0
            got_command = False
            while cmd_conn.poll():
                m = cmd_conn.recv()
                if m[0] == "cmd":
                    world.autopilot.send(RateCommand(*m[1]))
                    got_command = True
                elif m[0] == "stop":
                    stopping = True
            world.advance_to(t)
            packet = world.sensors.read(0.0)
            out: list[tuple] = []
            if len(packet.imu) or len(packet.range):
                out.append(("sensors", packet.imu.rows, packet.range.rows))
            if truth:
                out.append(("truth", np.vstack(truth)))
                truth.clear()
            for p in passages:
                out.append(("passage", p))
            passages.clear()
            if got_command:
                st = world.autopilot.status(t)
                out.append(("ack", st.t_last_ack_s, st.commands_sent, st.autopilot_failsafe))
            for port in ports:
                frame = port.read(0.0)
                if frame is not None and slots is not None:
                    seq[slot] = -1
                    slots[slot] = frame.image
                    seq[slot] = frame.index
                    out.append(("frame", port.name, slot, frame.index, frame.t_exposure_s, frame.t_arrival_s, frame.exposure_duration_s))
                    slot = (slot + 1) % SLOTS
            if world.ended:
                end, detail = world.end()
                out.append(("end", end.value, detail, {"mean_speed_mps": world.mean_speed_mps, "top_speed_mps": world.top_speed_mps,
                                                       "path_length_m": world.path_length_m, "autopilot_failsafe_s": world.autopilot.failsafe_s,
                                                       "passages": [p.to_record() for p in world.referee.passages], "t_s": world.t_s,
                                                       "render_dropped": sum(pt.camera.render_dropped for pt in ports)}))
            if out:
                out_conn.send(out)  # one message a step: each costs the parent's receiver a wake-up and the GIL
            if world.ended:
                while not stopping:  # wait for the parent to say stop
                    m = cmd_conn.recv()
                    stopping = m[0] == "stop"
                break
            d = t + WORLD_STEP_S - (time.monotonic() - t0)
            if d > 0:
                time.sleep(d)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    finally:
        world.close()
        if shm is not None:
            del slots, seq
            shm.close()


def _views(shm: shared_memory.SharedMemory, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The frame slots and, after them, each slot's frame index (-1 while being written)."""
    n = SLOTS * int(np.prod(shape))
    return (np.ndarray((SLOTS, *shape), dtype=np.uint8, buffer=shm.buf),
            np.ndarray((SLOTS,), dtype=np.int64, buffer=shm.buf, offset=n))


class SimError(RacerError):
    """The simulator process could not start or broke off."""


class SimProcess:
    """The parent's side: the ports (`sensors`, `camera(name)`, `autopilot`), the run's end and
    the truth as it streams in. A receiver thread ('sim-link') moves the child's messages into
    the ports' buffers."""

    def __init__(self, spec: WorldSpec) -> None:
        self.spec = spec
        ctx = mp.get_context("spawn")
        self._cmd_parent, cmd_child = ctx.Pipe()
        out_child_recv, self._out_child_send = ctx.Pipe(duplex=False)
        self._out = out_child_recv
        shape = None
        self._shm = None
        if spec.environment is not None and spec.camera_names:
            cam = spec.cameras.camera(spec.camera_names[0])
            shape = (cam.height_px, cam.width_px, 3)
            self._shm = shared_memory.SharedMemory(create=True, size=SLOTS * int(np.prod(shape)) + 8 * SLOTS)
            self._slots, self._seq = _views(self._shm, shape)
        self._proc = ctx.Process(target=_child, args=(spec, cmd_child, self._out_child_send, self._shm.name if self._shm else None, shape),
                                 name="racer-sim", daemon=True)
        try:
            self._proc.start()
        except BaseException:
            self._release_shm()
            raise
        cmd_child.close()
        self._out_child_send.close()  # only the child writes: its death is then an EOF here
        self.cond = threading.Condition()
        self._frames: dict[str, CameraFrame | None] = {n: None for n in spec.camera_names}
        self.frames_unread = 0
        self.frames_torn = 0
        self._truth_last: np.ndarray | None = None
        self.truth_sink = None
        self.passage_sink = None
        self.passages: list[dict] = []
        self.end_info: tuple[str, str, dict] | None = None
        self._ack = (math.nan, 0, False)
        self._sent = 0
        self.commands_lost = 0
        self._send_lock = threading.Lock()
        self._rx: threading.Thread | None = None
        self.t0: float | None = None
        self.sensors = SensorQueue(self.cond, MAX_PACKETS)
        self.autopilot = _AutopilotPort(self)
        self._cameras = {n: _CameraPort(self, n) for n in spec.camera_names}
        ready = multiprocessing.connection.wait([self._out, self._proc.sentinel], START_TIMEOUT_S)
        msg = None
        if self._out in ready:
            try:
                msg = self._out.recv()
            except (EOFError, OSError):
                msg = None
        if msg is None or msg[0] != "ready":
            self.close()
            raise SimError("the simulator process did not start (it failed while building the world, or took over a minute)")
        self._rx = threading.Thread(target=self._receive, name="sim-link", daemon=True)
        self._rx.start()

    def camera(self, name: str) -> _CameraPort:
        return self._cameras[name]

    def start(self, t0: float) -> None:
        self.t0 = t0
        self._cmd_parent.send(("start", t0))

    @property
    def ended(self) -> bool:
        return self.end_info is not None

    def truth(self) -> StateSample:
        """The latest true state (the child sends one before the start)."""
        with self.cond:
            if self._truth_last is None:
                self.cond.wait_for(lambda: self._truth_last is not None or self.end_info is not None, 5.0)
            row = self._truth_last
        if row is None:
            raise SimError("the simulator process sent no state")
        return state_from_truth_row(row)

    def _receive(self) -> None:
        try:
            while True:
                items = self._out.recv()  # what the child's step made, in one message
                images = {}
                for m in items:
                    if m[0] == "frame":
                        slot, index = m[2], m[3]
                        image = self._slots[slot].copy()  # outside the lock: 2.6 MB
                        if int(self._seq[slot]) != index:  # the child wrote the slot again before we copied it
                            self.frames_torn += 1
                            continue
                        images[slot] = image
                for m in items:  # into the log before the run's end can be seen (the sinks are let go at the end)
                    sink = self.truth_sink if m[0] == "truth" else self.passage_sink if m[0] == "passage" else None
                    if sink is not None:
                        sink(TruthSamples(m[1]) if m[0] == "truth" else m[1])
                with self.cond:
                    for m in items:
                        kind = m[0]
                        if kind == "sensors":
                            self.sensors.put(m[1], m[2])
                        elif kind == "truth":
                            self._truth_last = m[1][-1]
                        elif kind == "frame" and m[2] in images:
                            name, slot, index, t_exp, t_arr, exp_s = m[1:]
                            if self._frames[name] is not None:
                                self.frames_unread += 1  # the port keeps the newest frame only
                            self._frames[name] = CameraFrame(index, name, t_exp, t_arr, exp_s, _image=images[slot])
                        elif kind == "ack":
                            self._ack = (m[1], m[2], m[3])
                        elif kind == "passage":
                            self.passages.append(m[1])
                        elif kind == "end":
                            self.end_info = (m[1], m[2], m[3])
                    self.cond.notify_all()
                if any(m[0] == "end" for m in items):
                    return
        except Exception as exc:  # noqa: BLE001 - the child died or its stream broke: the run ends, never hangs
            with self.cond:
                if self.end_info is None:
                    reason = "ended unexpectedly" if isinstance(exc, (EOFError, OSError)) else f"stream failed ({exc.__class__.__name__})"
                    self.end_info = ("error", f"the simulator process {reason}", {"passages": list(self.passages)})
                self.cond.notify_all()

    def send(self, command: RateCommand) -> None:
        """Never blocks for long: a child that stopped reading loses the command (counted)."""
        c = command
        if not self._send_lock.acquire(timeout=0.05):
            self.commands_lost += 1
            return
        try:
            if self.end_info is not None and not self._proc.is_alive():
                self.commands_lost += 1
                return
            self._cmd_parent.send(("cmd", (c.t_s, c.roll_rate_radps, c.pitch_rate_radps, c.yaw_rate_radps, c.throttle_frac, c.armed)))
            self._sent += 1
        except (BrokenPipeError, OSError):
            self.commands_lost += 1
        finally:
            self._send_lock.release()

    def close(self) -> None:
        if self._send_lock.acquire(timeout=1.0):
            try:
                self._cmd_parent.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
            finally:
                self._send_lock.release()
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=2.0)
        if self._rx is not None:
            self._rx.join(timeout=2.0)
        self.truth_sink = self.passage_sink = None
        self._release_shm()

    def _release_shm(self) -> None:
        if self._shm is not None:
            shm, self._shm = self._shm, None
            self._slots = self._seq = None
            try:
                shm.unlink()
            finally:
                try:
                    shm.close()
                except BufferError:  # a view still alive: the memory goes with the process
                    pass


class _CameraPort:
    def __init__(self, sim: SimProcess, name: str) -> None:
        self.sim = sim
        self.name = name
        self.skipped = 0

    def read(self, timeout_s: float) -> CameraFrame | None:
        s = self.sim
        with s.cond:
            if s._frames[self.name] is None and timeout_s > 0:
                s.cond.wait_for(lambda: s._frames[self.name] is not None or s.end_info is not None, timeout_s)
            newest = s._frames[self.name]
            s._frames[self.name] = None
            self.skipped = s.frames_unread
            return newest

    def close(self) -> None:
        pass


class _AutopilotPort:
    def __init__(self, sim: SimProcess) -> None:
        self.sim = sim

    def send(self, command: RateCommand) -> None:
        self.sim.send(command)

    def status(self, t_s: float) -> LinkStatus:
        sim = self.sim
        t_ack, _received, failsafe = sim._ack
        connected = sim._proc.is_alive() and not (sim.end_info is not None and sim.end_info[0] == "error")
        return LinkStatus(t_s, connected, t_ack, sim._sent, sim.commands_lost, failsafe)

    def close(self) -> None:
        pass
