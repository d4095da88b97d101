"""Real time: the onboard program as threads on the wall clock, the simulated world beside it.

Onboard threads, each woken by its primary input and passing typed messages through bounded
queues (what does not fit is dropped and counted, never queued without bound):
- `sensors`: reads the sensor port, hands each packet to the estimator;
- `estimator`: sensor packets and vision results into the estimator;
- `vision`: the newest camera frame through the perception pipeline (onnxruntime, snake-gate
  and PnP release the GIL, so it runs beside the others on the second core);
- `control`: 50 Hz on absolute deadlines, the command to the autopilot link;
- `vision_log` and `log`: the flight log's threads (racer/flight/log.py).
The GIL: the native calls that take long release it, so the threads overlap on 2 cores:
onnxruntime's GateNet run (~4 ms), OpenCV's resize and JPEG/PNG encoding, PnP's gate fix in
rust/pnp (0.1-0.3 ms, src/pnp.rs), the MHE fit (src/mhe.rs), the simulator's physics and the
rasteriser (src/sim.rs, src/raster.rs; in the simulator's own process here anyway). Snake-gate
(~20 us) and the gate-prior's judgement (~40 us) keep it: releasing costs about as much.
Priorities (racer/priority.py): GateNet's compute, the log's encoding threads and the
simulator's renderer run at the OS's idle priority, so a flight thread that wakes gets a core
at once; the control thread asks for SCHED_RR where the OS grants it.
The main thread watches the control thread (a control thread that stops answering is a
failsafe the autopilot's own RX-loss failsafe answers) and the end of the race.

The simulated world runs in a process of its own (racer/sim/process.py), as a real drone's
sensors and camera are outside its flight computer.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from racer.flight.faults import FaultPlan
from racer.flight.onboard import OnboardProgram
from racer.messages import disarmed
from racer.ports import AutopilotLink, CameraSource, SensorSource
from racer.priority import raise_thread_priority

SWITCH_INTERVAL_S = 0.0005  # ours: the GIL changes hands at least this often (Python's default 5 ms would be the control jitter)
CONTROL_STALL_S = 0.15
KEEP_SAMPLES = 200_000  # per thread, for the figures (the log has every one)
BATCH_LIMIT = 20_000  # per thread between two log writes
MAX_ERRORS = 20  # error texts kept for the summary (all are counted)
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
    """Wake-up times and processing times of one thread (flight clock, seconds): the last
    KEEP_SAMPLES for the figures, a batch for the log since its last write."""

    name: str
    nominal_period_s: float | None = None
    wakes: deque = field(default_factory=lambda: deque(maxlen=KEEP_SAMPLES))
    processing: deque = field(default_factory=lambda: deque(maxlen=KEEP_SAMPLES))
    samples: int = 0
    dropped: int = 0
    fix_drops: int = 0
    errors: int = 0
    priority: str | None = None  # what the thread asked the OS for and got (racer/priority.py)
    last_wake: float = 0.0
    _batch: list = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def record(self, t_wake_s: float, processing_s: float) -> None:
        with self._lock:
            self.wakes.append(t_wake_s)
            self.processing.append(processing_s)
            self.samples += 1
            self.last_wake = t_wake_s
            if len(self._batch) < BATCH_LIMIT:
                self._batch.append((t_wake_s, processing_s * 1e3))

    def summary(self) -> dict:
        with self._lock:
            w = np.asarray(self.wakes)
            p = np.asarray(self.processing) * 1e3
        period = np.diff(w) * 1e3 if len(w) > 1 else np.zeros(0)
        out = {"samples": int(self.samples),
               "rate_hz": float((len(w) - 1) / (w[-1] - w[0])) if len(w) > 1 and w[-1] > w[0] else 0.0,
               "period_ms_p50": _pct(period, 50), "period_ms_p99": _pct(period, 99),
               "processing_ms_p50": _pct(p, 50), "processing_ms_p99": _pct(p, 99), "dropped": int(self.dropped)}
        if self.nominal_period_s is not None and len(period):
            out["jitter_ms_p99"] = float(np.percentile(np.abs(period - self.nominal_period_s * 1e3), 99))
        if self.errors:
            out["errors"] = int(self.errors)
        if self.priority is not None:
            out["priority"] = self.priority
        return out

    def take_batch(self) -> tuple[list[float], list[float]]:
        with self._lock:
            batch, self._batch = self._batch, []
        return [b[0] for b in batch], [b[1] for b in batch]


def _pct(x: np.ndarray, q: float) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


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
        log.thread_timing = lambda name, proc: st(name).record(clock.now() - proc, proc)  # stamped at the wake-up
    est_q: queue.Queue = queue.Queue(maxsize=512)
    latencies_ms: deque = deque(maxlen=KEEP_SAMPLES)
    pending_fix: list[float] = []  # exposure times of fixes delivered, awaiting the next command
    errors: list[str] = []

    def guarded(name: str, body: Callable[[], None], init: Callable[[], None] | None = None) -> Callable[[], None]:
        def run() -> None:
            if init is not None:
                init()
            while not done.is_set():
                try:
                    body()
                except Exception as exc:  # noqa: BLE001 - one bad input is counted and logged; the thread goes on
                    if len(errors) < MAX_ERRORS:
                        errors.append(f"{name}: {exc.__class__.__name__}: {exc}")
                    st(name).errors += 1
                    time.sleep(0.001)
        return run


    # ---- onboard threads --------------------------------------------------------------
    def sensors_body() -> None:
        packet = sensors.read(0.05)
        if len(packet.imu) or len(packet.range):
            w0 = time.perf_counter()
            if len(packet.imu):
                with program.lock:
                    program.monitor.imu_arrived(clock.now())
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
        program.busy("estimator", t_wake)
        try:
            if kind == "sensors":
                program.on_sensors(item)
            else:
                before = program.stats.measurements
                program.deliver(item, t_done)
                if program.stats.measurements > before:  # taken (a fix of a gate already passed is not)
                    with lock:
                        pending_fix.append(item.t_frame_s)
        finally:
            program.busy("estimator", None)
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
        program.busy("vision", t_wake)
        try:
            if faults.active("vision-stall", frame.t_exposure_s):  # the thread hangs on this frame
                end = faults.end_of("vision-stall", frame.t_exposure_s)
                while clock.now() < end and not done.is_set():
                    time.sleep(0.005)
            result = program.process_frame(frame)
        finally:
            program.busy("vision", None)
        s = st("vision")
        s.record(t_wake, time.perf_counter() - w0)
        if result is not None:
            try:
                est_q.put(("fix", result, clock.now()), timeout=0.02)
            except queue.Full:
                s.fix_drops += 1
        s.dropped = camera.skipped + s.fix_drops
        program.stats.frames_skipped = camera.skipped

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
    def control_init() -> None:
        st("control", program.dt_s).priority = raise_thread_priority()

    threads = [threading.Thread(target=guarded(n, b, i), name=n, daemon=True) for n, b, i in
               [("sensors", sensors_body, None), ("estimator", estimator_body, None),
                ("vision", vision_body, None), ("control", control_body, control_init)]]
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
            last = c.last_wake if c is not None and c.samples else 0.0
            stalled_now = now - last > CONTROL_STALL_S
            if stalled_now != control_stalled:
                control_stalled = stalled_now
                with program.lock:  # judged at the control thread's next step (the autopilot's RX-loss failsafe flies meanwhile)
                    program.monitor.stalled_elsewhere("control", last if stalled_now else None)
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
        link.send(disarmed(clock.now()))
        sys.setswitchinterval(old_switch)
        stuck = [t.name for t in threads if t.is_alive()]
        if stuck:
            errors.append(f"threads still running at the end: {', '.join(stuck)}")
        try:  # what arrived before the end still reaches the estimator
            while True:
                try:
                    kind, item, t_done = est_q.get_nowait()
                except queue.Empty:
                    break
                program.on_sensors(item) if kind == "sensors" else program.deliver(item, t_done)
            last = sensors.read(0.0)
            if len(last.imu) or len(last.range):
                program.on_sensors(last)
        except Exception as exc:  # noqa: BLE001 - the flight is over; say why the last samples were not taken
            errors.append(f"drain: {exc.__class__.__name__}: {exc}")
        if log is not None:
            for s in list(stats.values()):
                wakes, proc = s.take_batch()
                if wakes:
                    log.threads(s.name, wakes, proc, s.dropped)
            log.thread_timing = None
    out = {name: s.summary() for name, s in sorted(stats.items())}
    lat = np.asarray(latencies_ms)
    out["end_to_end"] = {"exposure_to_command_ms_p50": _pct(lat, 50), "exposure_to_command_ms_p99": _pct(lat, 99), "fixes": int(len(lat))}
    if errors:
        out["errors"] = errors
    return clock.now(), out
