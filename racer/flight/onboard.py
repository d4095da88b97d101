"""The onboard program: the drone's own software, as the units of work its threads do.

`OnboardProgram` holds the algorithm objects (estimator, perception pipeline, race controller,
failsafe monitor and controller) built from the **believed** track, calibration, tuning and
estimator parameters, and offers one method per thread:

- `on_sensors(packet)`: the estimator thread, for every IMU / range packet;
- `process_frame(frame)`: the vision thread, for a camera frame (GateNet, snake-gate,
  gate-prior, PnP), returning its result;
- `deliver(result, t_s)`: the estimator thread again, when a vision result reaches it;
- `control_step(t_s, link_status)`: the control thread at 50 Hz, returning the command.

The lockstep scheduler (racer/flight/lockstep.py) and the real-time threads
(racer/flight/realtime.py) call exactly these; only the runner differs. One lock guards the
state the threads share (the estimator, the monitor, the counters); the long native calls in
`process_frame` (onnxruntime, snake-gate, PnP) run outside it.
"""

from __future__ import annotations

import math
import threading
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from racer.camera import FisheyeCamera
from racer.control.controller import RaceController
from racer.control.safe import SafeController
from racer.control.tuning import Tuning
from racer.estimation.estimator import StateEstimator
from racer.estimation.params import EstimatorParams
from racer.flight.failsafe import FailsafeMonitor, FailsafeParams, track_bounds
from racer.geometry import rot_z
from racer.messages import CameraFrame, FailsafeAction, FailsafeEvent, LinkStatus, RateCommand, SensorPacket, StateSample
from racer.track import Track
from racer.vision.mount import MountYaw
from racer.vision.pipeline import PerceptionPipeline, PerceptionResult

KEEP_FRAMES = 100_000  # frames whose times the figures keep (30 min at 54 Hz; the log has them all)
PREFLIGHT_S = 1.0  # ours: seconds on the podium before take-off when the drone estimates its own state (the gyroscope is calibrated then)


@dataclass
class VisionStats:
    frames_taken: int = 0
    frames_skipped: int = 0
    frames_rejected: int = 0  # frozen or non-finite: not used
    measurements: int = 0
    fixes_buffered: int = 0
    reasons: dict[str, int] = field(default_factory=dict)
    compute_ms: deque = field(default_factory=lambda: deque(maxlen=KEEP_FRAMES))
    stage_ms: dict[str, deque] = field(default_factory=dict)  # per pipeline stage, the frames that ran it (the last KEEP_FRAMES)
    mount_yaw_corrections_deg: list[float] = field(default_factory=list)  # the believed camera mount turned in flight (racer.vision.mount)

    def count(self, reason: str) -> None:
        key = reason.split(":")[0]
        self.reasons[key] = self.reasons.get(key, 0) + 1

    def to_dict(self) -> dict:
        c = np.asarray(self.compute_ms) if self.compute_ms else np.zeros(1)
        return {"frames_taken": self.frames_taken, "frames_skipped": self.frames_skipped, "frames_rejected": self.frames_rejected,
                "measurements": self.measurements, "fixes_buffered": self.fixes_buffered,
                "reasons": dict(sorted(self.reasons.items(), key=lambda kv: -kv[1])),
                "compute_median_ms": float(np.median(c)), "compute_p99_ms": float(np.percentile(c, 99)),
                "stage_median_ms": {k: float(np.median(v)) for k, v in self.stage_ms.items()},
                "mount_yaw_corrections_deg": [round(d, 2) for d in self.mount_yaw_corrections_deg]}


def frame_digest(image: np.ndarray) -> bytes:
    """A cheap fingerprint of a frame (CRC-32 and Adler-32 of every 8th pixel of every 8th
    row, ~0.05 ms): two frames of a live sensor never share it, a frozen camera's repeats do."""
    sample = np.ascontiguousarray(image[::8, ::8]).data
    return zlib.crc32(sample).to_bytes(4, "little") + zlib.adler32(sample).to_bytes(4, "little")


class OnboardRecorder:
    """What the onboard program hands to the log; the default keeps nothing."""

    def sensors(self, packet: SensorPacket) -> None: ...
    def control(self, state: StateSample, command: RateCommand, internals) -> None: ...  # noqa: ANN001
    def estimate(self, t_s: float, internals: Callable[[], dict]) -> None:
        """`internals()` builds the estimator's record; a recorder that keeps none never calls it."""
    def vision(self, frame: CameraFrame, result: PerceptionResult) -> None: ...
    def fix(self, t_s: float, result: PerceptionResult, buffered: bool) -> None: ...
    def failsafe(self, event: FailsafeEvent) -> None: ...


class OnboardProgram:
    def __init__(self, track: Track, tuning: Tuning, params: EstimatorParams, camera: FisheyeCamera | None, pipeline: PerceptionPipeline | None,
                 seed: int, failsafe: FailsafeParams | None = None, preflight_s: float | None = None,
                 truth_state: Callable[[], StateSample] | None = None, recorder: OnboardRecorder | None = None) -> None:
        """`pipeline` None: no camera (flying on `truth_state`, the simulator's ground truth,
        which only tests and the controller studies use)."""
        self.track = track
        self.tuning = tuning
        self.camera = camera
        self.pipeline = pipeline
        self.truth_state = truth_state
        self.recorder = recorder or OnboardRecorder()
        self.controller = RaceController(track, tuning)
        self.dt_s = self.controller.dt_s
        self.estimator = StateEstimator(params, track.podium_ned_m, track.podium_yaw_rad, seed=seed, gate_position_error_m=track.gate_position_error_m,
                                        gate_yaw_error_deg=track.gate_yaw_error_deg)
        lo, hi = track_bounds(np.array([track.podium_ned_m] + [g.center_ned_m for g in track.gates]), (failsafe or FailsafeParams()).bounds_margin_m)
        self.monitor = FailsafeMonitor(failsafe or FailsafeParams(), lo, hi, watch_camera=pipeline is not None, watch_imu=truth_state is None)
        self.safe = SafeController(tuning, self.controller.thrust.hover_throttle_frac)
        if preflight_s is None:
            preflight_s = 0.0 if truth_state is not None else PREFLIGHT_S
        self.takeoff_tick = int(round(preflight_s / self.dt_s))
        self.takeoff_t_s = self.takeoff_tick * self.dt_s
        self.lock = threading.RLock()
        self.stats = VisionStats()
        self.calibration: dict = {"calibrated": False}
        self._at_rest: list[np.ndarray] | None = [] if self.takeoff_tick > 0 and truth_state is None else None
        self._took_off = False
        if self._at_rest is not None:
            self.estimator.watch_podium()  # its fixes give the heading at take-off
        self._gate = (0, 0.0)  # (next gate index, time it became next): the vision resets its prior on a change
        self._prior_gate = 0
        self._last_command = RateCommand(0.0, 0.0, 0.0, 0.0, 0.0, armed=False)
        self._mode = FailsafeAction.CONTINUE
        self.mount = MountYaw()  # the believed camera mount's yaw, corrected from the fixes in flight
        self._mount_turn_rad = 0.0  # decided by the fixes, not yet applied by the vision thread

    @property
    def camera_name(self) -> str:
        """The camera the controller aligns with the gates: the one to open."""
        return f"{self.controller.active_camera}_centre"

    @property
    def gate_index(self) -> int:
        return self._gate[0]

    @property
    def racing(self) -> bool:
        return self._gate[0] < len(self.track.gates)

    def busy(self, thread: str, since_s: float | None) -> None:
        """A thread began (since_s) or finished (None) its current input: the stall watch."""
        with self.lock:
            self.monitor.busy(thread, since_s)

    # ---- estimator thread -----------------------------------------------------------------
    def on_sensors(self, packet: SensorPacket) -> None:
        if self.truth_state is not None:  # flying on ground truth: the samples are only logged
            self.recorder.sensors(packet)
            return
        rows = packet.imu.rows
        with self.lock:
            ok = self.monitor.observe_imu(rows) if len(rows) else np.zeros(0, bool)
            imu = rows if ok.all() else rows[ok]
            if self._at_rest is not None and len(imu):
                self._at_rest.append(imu)
            self.estimator.on_sensors(imu, packet.range.rows)
        self.recorder.sensors(packet)

    def deliver(self, result: PerceptionResult, t_s: float) -> None:
        """A vision result reaches the estimator at t_s (a fix of a gate already passed is of
        no use now)."""
        m = result.measurement
        if m is None:
            return
        with self.lock:
            if m.gate_index != self._gate[0]:
                return
            self.stats.measurements += 1
            buffered = self.estimator.on_gate_measurement(m, t_s, self.track.gates[m.gate_index].center_ned_m)
            self.stats.fixes_buffered += buffered
            turn = self.mount.add(m.mount_yaw_rad, m.distance_m, self.estimator.tilt_rate_at(m.t_frame_s))
            if turn is not None:
                self._mount_turn_rad += turn
                self.stats.mount_yaw_corrections_deg.append(math.degrees(turn))
        self.recorder.fix(t_s, result, buffered)

    # ---- vision thread --------------------------------------------------------------------
    def process_frame(self, frame: CameraFrame) -> PerceptionResult | None:
        """One frame through the pipeline; None when it is not used (no pipeline, the race
        is over, or the frame is frozen)."""
        if self.pipeline is None or not self.racing:
            return None
        try:
            image = frame.image  # a lazy render, a decode: may fail on a bad file
            digest = frame_digest(image)
        except Exception as exc:  # noqa: BLE001 - the flight goes on without this frame; the reason is counted
            return self._refuse(f"frame error ({exc.__class__.__name__})", rejected=True)
        with self.lock:
            gate_index, t_gate = self._gate
            if not self.monitor.observe_frame(frame.t_exposure_s, digest):
                return self._refuse("frozen frame", rejected=True)
            est = self.estimator.estimate_at(frame.t_exposure_s)
            if est is None:
                s = self.estimator.state()
                est = (s.position_ned_m, s.euler_rad)
            if self._mount_turn_rad:  # the vision thread turns the mount between frames, never within one
                cam = self.pipeline.camera
                self.pipeline.camera = self.camera = replace(cam, body_from_camera=rot_z(self._mount_turn_rad) @ cam.body_from_camera)
                self._mount_turn_rad = 0.0
        if gate_index != self._prior_gate:
            self.pipeline.prior.reset(t_gate)
            self._prior_gate = gate_index
        position, attitude = est
        gate = self.track.gates[gate_index]
        self.pipeline.runtime.frame_time_s = frame.t_exposure_s  # what the frame's inference belongs to (fault injection reads it)
        try:
            result = self.pipeline.process(image, frame.t_exposure_s, gate, attitude, position)
        except Exception as exc:  # noqa: BLE001 - the flight goes on without this frame; the reason is counted
            return self._refuse(f"pipeline error ({exc.__class__.__name__})", rejected=False)
        with self.lock:
            self.monitor.observe_gatenet(frame.t_exposure_s, result.gatenet_finite)
            self.stats.frames_taken += 1
            if not result.gatenet_finite:
                self.stats.frames_rejected += 1
            self.stats.compute_ms.append(result.timings_ms["total"])
            for stage, ms in result.timings_ms.items():
                self.stats.stage_ms.setdefault(stage, deque(maxlen=KEEP_FRAMES)).append(ms)
            self.stats.count(result.reason)
        self.recorder.vision(frame, result)
        return result

    def _refuse(self, reason: str, rejected: bool) -> None:
        """A frame that gives no result: counted as refused before the pipeline (`rejected`)
        or as taken by it, with the reason."""
        with self.lock:
            if rejected:
                self.stats.frames_rejected += 1
            else:
                self.stats.frames_taken += 1
            self.stats.count(reason)

    # ---- control thread -------------------------------------------------------------------
    def control_step(self, t_s: float, link: LinkStatus | None = None) -> RateCommand:
        with self.lock:
            if not self._took_off:
                if t_s < self.takeoff_t_s - 1e-9:
                    self._last_command = RateCommand(t_s, 0.0, 0.0, 0.0, 0.0, armed=False)
                    self.recorder.control(self.state(), self._last_command, None)
                    if self.truth_state is None:
                        self.recorder.estimate(t_s, self.estimator.internals)
                    return self._last_command
                self._take_off()
            state = self.state()
            mon = self.monitor
            if self.truth_state is None:
                mon.observe_state(state)
            if link is not None:
                mon.observe_link(link)
            events = mon.update(t_s)
            action = mon.action
            for ev in events:
                self.recorder.failsafe(ev)
            if action is FailsafeAction.CONTINUE and not self.safe.landed:
                if self._mode is not FailsafeAction.CONTINUE:
                    self.safe.reset()
                gate_before = self.controller.gates.index
                command = self.controller.step(state)
                if self.controller.gates.index != gate_before:
                    self._gate_passed(state.t_s)
                internals = self.controller.internals
            else:
                if mon.imu_faulted and self.truth_state is None:
                    last = self._last_command
                    self.estimator.coast(t_s, (last.roll_rate_radps, last.pitch_rate_radps, last.yaw_rate_radps))
                    state = self.state()
                command = self.safe.step(state if state.t_s == t_s else _restamped(state, t_s), action, attitude_known=not mon.imu_faulted or self.truth_state is not None)
                internals = None
            self._mode = action
            self._last_command = command
            self.recorder.control(state, command, internals)
            if self.truth_state is None:
                self.recorder.estimate(t_s, self.estimator.internals)
            return command

    def _take_off(self) -> None:
        if self._at_rest:
            self.calibration = self.estimator.calibrate_at_rest(np.vstack(self._at_rest))
        self._at_rest = None
        self._took_off = True

    def _gate_passed(self, t_s: float) -> None:
        if self.truth_state is None:
            self.estimator.on_gate_passed(t_s)
        self._gate = (self.controller.gates.index, t_s)
        if not self.racing:
            self.monitor.watch_camera = False  # the vision stops looking after the last gate

    def state(self) -> StateSample:
        """The state the controller flies on."""
        if self.truth_state is not None:
            return self.truth_state()
        with self.lock:
            return self.estimator.state()

    @property
    def failsafes(self) -> list[FailsafeEvent]:
        return list(self.monitor.history)

    def failsafe_summary(self) -> list[dict]:
        """One line per fault detected: kind, when the evidence starts, when it was detected,
        the strongest action taken, and when it cleared (None if never)."""
        out: list[dict] = []
        open_: dict[str, dict] = {}
        for ev in self.monitor.history:
            k = ev.kind.value
            if ev.cleared:
                if k in open_:
                    open_.pop(k)["t_cleared_s"] = ev.t_s
                continue
            if k in open_:
                if ev.action.severity > FailsafeAction(open_[k]["action"]).severity:
                    open_[k]["action"] = ev.action.value
                continue
            rec = {"kind": k, "t_fault_s": ev.t_fault_s, "t_detected_s": ev.t_s, "action": ev.action.value, "reason": ev.reason, "t_cleared_s": None}
            open_[k] = rec
            out.append(rec)
        return out


def _restamped(state: StateSample, t_s: float) -> StateSample:
    return StateSample(t_s, state.position_ned_m, state.velocity_ned_mps, state.attitude_world_from_body, state.rate_body_radps)
