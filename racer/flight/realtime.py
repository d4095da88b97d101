"""Real time: the onboard program as threads on the wall clock, the simulated world beside it.

Onboard threads, each woken by its primary input and passing typed messages through bounded
queues (what does not fit is dropped and counted, never queued without bound):
- `sensors`: reads the sensor port, hands each packet to the estimator;
- `estimator`: sensor packets and vision results into the estimator;
- `vision`: the newest camera frame through the perception pipeline (onnxruntime, snake-gate
  and PnP release the GIL, so it runs beside the others on the second core);
- `control`: 50 Hz on absolute deadlines, the command to the autopilot link;
- `vision_log` and `log`: the flight log's threads (racer/flight/log.py).
The main thread watches the control thread (a control thread that stops answering is a
failsafe the autopilot's own RX-loss failsafe answers) and the end of the race.

The simulated world runs in a process of its own (racer/sim/process.py), as a real drone's
sensors and camera are outside its flight computer.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from racer.flight.faults import FaultPlan
from racer.flight.onboard import OnboardProgram
from racer.flight.priority import set_thread_priority
from racer.messages import FailsafeAction, FailsafeEvent, FailsafeKind, disarmed
from racer.ports import AutopilotLink, CameraSource, SensorSource

SWITCH_INTERVAL_S = 0.0005  # ours: the GIL changes hands at least this often (Python's default 5 ms would be the control jitter)
CONTROL_STALL_S = 0.15
TIMING_BATCH_S = 1.0  # per-sample thread timings go to the log once a second


class FlightClock:
    """Seconds since the flight began, on the monotonic wall clock."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def sleep_until(self, t_s: float) -> None:
        d = t_s - self.now()
        if d > 0:
            time.sleep(d)


@dataclass
class ThreadStats:
    """Wake-up times and processing times of one thread (flight clock, seconds)."""

    name: str
    nominal_period_s: float | None = None
    wakes: list[float] = field(default_factory=list)
    processing: list[float] = field(default_factory=list)
    dropped: int = 0
    _flushed: int = 0

    def record(self, t_wake_s: float, processing_s: float) -> None:
        self.wakes.append(t_wake_s)
        self.processing.append(processing_s)

    def summary(self) -> dict:
        w = np.asarray(self.wakes)
        p = np.asarray(self.processing) * 1e3
        period = np.diff(w) * 1e3 if len(w) > 1 else np.zeros(0)
        out = {"samples": int(len(w)),
               "rate_hz": float((len(w) - 1) / (w[-1] - w[0])) if len(w) > 1 and w[-1] > w[0] else 0.0,
               "period_ms_p50": _pct(period, 50), "period_ms_p99": _pct(period, 99),
               "processing_ms_p50": _pct(p, 50), "processing_ms_p99": _pct(p, 99), "dropped": int(self.dropped)}
        if self.nominal_period_s is not None and len(period):
            out["jitter_ms_p99"] = float(np.percentile(np.abs(period - self.nominal_period_s * 1e3), 99))
        return out

    def take_batch(self) -> tuple[list[float], list[float]]:
        k = self._flushed
        self._flushed = len(self.wakes)
        return self.wakes[k:], [x * 1e3 for x in self.processing[k:]]


def _pct(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


class _Stop(Exception):
    pass


class World(Protocol):
    """A world on the wall clock (racer/sim/process.py's SimProcess): started with the flight
    clock's origin, it says when the run has ended."""

    @property
    def ended(self) -> bool: ...

    def start(self, t0: float) -> None: ...


def run_realtime(world: World | None, program: OnboardProgram, sensors: SensorSource, camera: CameraSource | None, link: AutopilotLink,  # noqa: C901
                 log=None, after_tick: Callable[[float], None] | None = None, stop: Callable[[], bool] | None = None,  # noqa: ANN001 - a McapFlightLog
                 faults: FaultPlan | None = None, max_s: float | None = None) -> tuple[float, dict]:
    """Flies until the world ends the race, `stop()` says so or `max_s` passes; returns the
    flight-clock time and each thread's figures. The last command sent is a disarm; every
    thread is joined before it returns, also on an exception (Ctrl-C, SIGTERM). `world` None:
    the ports are fed from elsewhere (a real drone, the test fakes)."""
    faults = faults or FaultPlan()
    clock = FlightClock()
    done = threading.Event()
    stats: dict[str, ThreadStats] = {}
    lock = threading.Lock()

    def st(name: str, nominal: float | None = None) -> ThreadStats:
        with lock:
            if name not in stats:
                stats[name] = ThreadStats(name, nominal)
            return stats[name]

    if log is not None:
        log.thread_timing = lambda name, w0, proc: st(name).record(clock.now() - proc, proc)
    est_q: queue.Queue = queue.Queue(maxsize=512)
    latencies_ms: list[float] = []
    pending_fix: list[float] = []  # exposure times of fixes delivered, awaiting the next command
    errors: list[str] = []

    priorities: dict[str, str] = {}
    wanted: dict[str, str] = {}  # SCHED_FIFO for control was tried: a FIFO thread waiting on the GIL starves its holder (vision 50 -> 25 Hz)

    def guarded(name: str, body: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            priorities[name] = set_thread_priority(wanted.get(name, "normal"))
            try:
                while not done.is_set():
                    body()
            except _Stop:
                pass
            except Exception as exc:  # noqa: BLE001 - a dead thread is reported, the others stop cleanly
                errors.append(f"{name}: {exc.__class__.__name__}: {exc}")
                done.set()
        return run


    # ---- onboard threads --------------------------------------------------------------
    def sensors_body() -> None:
        packet = sensors.read(0.05)
        if len(packet.imu) or len(packet.range):
            w0 = time.perf_counter()
            try:
                est_q.put_nowait(("sensors", packet, 0.0))
            except queue.Full:
                st("sensors").dropped += 1
            st("sensors").record(clock.now(), time.perf_counter() - w0)

    def estimator_body() -> None:
        try:
            kind, item, t_done = est_q.get(timeout=0.05)
        except queue.Empty:
            return
        t_wake = clock.now()
        w0 = time.perf_counter()
        program.monitor.busy("estimator", t_wake)
        if kind == "sensors":
            program.on_sensors(item)
        else:
            program.deliver(item, clock.now())
            if item.measurement is not None:
                with lock:
                    pending_fix.append(item.t_frame_s)
        program.monitor.busy("estimator", None)
        st("estimator").record(t_wake, time.perf_counter() - w0)

    def vision_body() -> None:
        if camera is None or not program.racing:
            time.sleep(0.01)
            return
        frame = camera.read(0.1)
        if frame is None:
            return
        t_wake = clock.now()
        w0 = time.perf_counter()
        program.monitor.busy("vision", t_wake)
        if faults.active("vision-stall", frame.t_exposure_s):
            while faults.active("vision-stall", clock.now()) and not done.is_set():
                time.sleep(0.005)
        result = program.process_frame(frame)
        program.monitor.busy("vision", None)
        s = st("vision")
        s.dropped = camera.skipped
        s.record(t_wake, time.perf_counter() - w0)
        if result is not None:
            try:
                est_q.put(("fix", result, clock.now()), timeout=0.02)
            except queue.Full:
                s.dropped += 1

    tick = [0]

    def control_body() -> None:
        t_deadline = tick[0] * program.dt_s
        clock.sleep_until(t_deadline)
        t_wake = clock.now()
        w0 = time.perf_counter()
        command = program.control_step(t_wake, link.status(t_wake))
        link.send(command)
        with lock:
            if pending_fix:
                latencies_ms.extend((t_wake - t) * 1e3 for t in pending_fix)
                pending_fix.clear()
        st("control", program.dt_s).record(t_wake, time.perf_counter() - w0)
        tick[0] += 1
        # a late control thread skips the deadlines it missed instead of bunching commands
        missed = int((clock.now() - tick[0] * program.dt_s) / program.dt_s)
        if missed > 0:
            st("control").dropped += missed
            tick[0] += missed

    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    threads = [threading.Thread(target=guarded(n, b), name=n, daemon=True) for n, b in
               [("sensors", sensors_body), ("estimator", estimator_body),
                ("vision", vision_body), ("control", control_body)]]
    next_batch = TIMING_BATCH_S
    control_stalled = False
    try:
        if world is not None:
            world.start(clock.t0)
        for t in threads:
            t.start()
        while not done.is_set():
            time.sleep(0.02)
            now = clock.now()
            if world is not None and world.ended:
                break
            if after_tick is not None:
                after_tick(now)
            if stop is not None and stop():
                break
            if max_s is not None and now > max_s:
                break
            c = stats.get("control")
            last = c.wakes[-1] if c is not None and c.wakes else 0.0
            if now - last > CONTROL_STALL_S and not control_stalled and program._took_off:
                control_stalled = True
                ev = FailsafeEvent(now, FailsafeKind.THREAD_STALLED, FailsafeAction.LEVEL_AND_SLOW,
                                   f"control thread silent for {1e3 * (now - last):.0f} ms (the autopilot's RX-loss failsafe takes over)", last)
                program.monitor.history.append(ev)
                program.recorder.failsafe(ev)
            elif now - last <= CONTROL_STALL_S:
                control_stalled = False
            if log is not None and now >= next_batch:
                next_batch = now + TIMING_BATCH_S
                for s in list(stats.values()):
                    wakes, proc = s.take_batch()
                    if wakes:
                        log.threads(s.name, wakes, proc, s.dropped)
    finally:
        done.set()
        for t in threads:
            t.join(timeout=2.0)
        # what arrived before the end still reaches the estimator (the log keeps all of it)
        while True:
            try:
                kind, item, t_done = est_q.get_nowait()
            except queue.Empty:
                break
            program.on_sensors(item) if kind == "sensors" else program.deliver(item, t_done)
        last = sensors.read(0.0)
        if len(last.imu) or len(last.range):
            program.on_sensors(last)
        link.send(disarmed(clock.now()))
        sys.setswitchinterval(old_switch)
        if log is not None:
            for s in list(stats.values()):
                wakes, proc = s.take_batch()
                if wakes:
                    log.threads(s.name, wakes, proc, s.dropped)
            log.thread_timing = None
    out = {name: s.summary() | ({"priority": priorities[name]} if name in priorities else {}) for name, s in sorted(stats.items())}
    lat = np.asarray(latencies_ms)
    out["end_to_end"] = {"exposure_to_command_ms_p50": _pct(lat, 50), "exposure_to_command_ms_p99": _pct(lat, 99), "fixes": int(len(lat))}
    if errors:
        out["errors"] = errors
    return clock.now() if not math.isnan(clock.now()) else 0.0, out
