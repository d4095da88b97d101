"""The flight log: one MCAP file per flight, JSON messages with JSON schemas (Foxglove's
well-known ones where one fits, racer's own describing every field otherwise), stamped with
their sample time in ns on the flight clock (t = 0 at the start).

Crash-safe: the writer closes a chunk and flushes the file at least every `flush_s` (0.5 s
of wall time) and every CHUNK_SPAN_S of flight time, so after `kill -9` everything but about
the last second reads back, and a cut or damaged file loses about a second of the flight
(racer/flight/logread.py reads a truncated file and recovers it). In real time the writer is a
thread of its own behind a bounded queue (never an unbounded one; what does not fit is
counted as dropped); in lockstep it writes inline, which is cheaper than handing over. Camera
frames are JPEG-encoded in the vision-logging thread in both modes (cv2 releases the GIL).
The run's track, tuning, calibration, vehicle, estimator parameters and model go in as
attachments, the command and seed as metadata, so a flight can be re-flown from its log alone.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import orjson

from racer.errors import LogError
from racer.flight import foxglove as fg
from racer.flight.mcap_writer import McapWriter
from racer.flight.onboard import OnboardRecorder
from racer.priority import lower_thread_priority
from racer._native import RowLayout, mcap_row_records
from racer.messages import (
    MOTORS,
    ON_GROUND,
    POS,
    QUAT,
    RATE,
    SPECIFIC_FORCE,
    T,
    TRUTH_WIDTH,
    VEL,
    CameraFrame,
    FailsafeEvent,
    ImuSamples,
    RangeSamples,
    RateCommand,
    SensorPacket,
    StateSample,
    TruthSamples,
)
from racer.outputs import new_file
from racer.vision.pipeline import PerceptionResult

_NUM = {"type": "number"}
_NUMN = {"type": ["number", "null"]}
_INT = {"type": "integer"}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_OBJ = {"type": "object"}


def _vec(n: int, desc: str = "") -> dict:
    return {"type": "array", "items": _NUMN, "minItems": n, "maxItems": n, "description": desc}


_STATE = {"t_s": _NUM, "position_ned_m": _vec(3, "NED world, m"), "velocity_ned_mps": _vec(3, "NED world, m/s"),
          "attitude_world_from_body": _vec(4, "quaternion w, x, y, z, FRD body to NED world"), "rate_body_radps": _vec(3, "FRD body, rad/s")}

# topic: (schema name, properties or the Foxglove schema's name)
RACER_TOPICS: dict[str, tuple[str, dict]] = {
    "/truth/state": ("racer.TruthState", {**_STATE, "motor_thrust_n": _vec(4, "N"), "specific_force_body_mps2": _vec(3, "FRD body, m/s^2"), "on_ground": _BOOL}),
    "/sensors/imu": ("racer.ImuSample", {"t_s": _NUM, "accel_body_mps2": _vec(3, "specific force, FRD body, m/s^2"), "gyro_body_radps": _vec(3, "FRD body, rad/s")}),
    "/sensors/range": ("racer.RangeSample", {"t_s": _NUM, "range_m": _NUMN, "valid": _BOOL}),
    "/control/state_used": ("racer.StateSample", _STATE),
    "/control/command": ("racer.RateCommand", {"t_s": _NUM, "roll_rate_radps": _NUM, "pitch_rate_radps": _NUM, "yaw_rate_radps": _NUM, "throttle_frac": _NUM, "armed": _BOOL}),
    "/control/internals": ("racer.ControlInternals", {"t_s": _NUM, "phase": _STR, "gate_index": _INT, "target_ned_m": _vec(3), "speed_mode": _STR, "speed_cmd_mps": _NUM,
                                                     "lateral_cmd_mps": _NUM, "predicted_offset_m": _NUM, "tilt_cmd_rad": _vec(2, "flight-frame pitch, roll"),
                                                     "attitude_cmd_rad": _vec(3, "roll, pitch, yaw"), "bank_reduction_rad": _NUM, "throttle_saturated": _BOOL}),
    "/estimation/internals": ("racer.EstimatorInternals", {"t_s": _NUMN, "mhe_active": _BOOL, "mhe_buffer": _INT, "correction": {**_OBJ, "description": "per axis px, py, yaw: the MHE fit's offset, velocity, inliers, used"},
                                                          "gyro_bias_radps": _vec(3), "altitude": _OBJ, "counts": _OBJ,
                                                          "last_yaw_correction_rad": {**_NUM, "description": "the yaw added at the last gate passage: what the turn between passages had left"},
                                                          "yaw_applied_rad": {**_NUM, "description": "of the MHE's yaw fit, turned into the heading since the last passage"}}),
    "/vision/result": ("racer.PerceptionResult", {"t_s": _NUM, "camera": _STR, "frame_index": _INT, "reason": _STR, "timings_ms": {**_OBJ, "description": "per pipeline stage, ms"},
                                                 "corners_px": {"type": "array", "description": "8 corners after the gate-prior, full-frame pixels: outer TL TR BR BL, inner TL TR BR BL"},
                                                 "usable": {"type": "array", "items": _BOOL}, "pixels_read": _INT, "gatenet_finite": _BOOL,
                                                 "detected_bits": {**_INT, "description": "bit i: snake-gate found corner i"},
                                                 "accepted_bits": {**_INT, "description": "bit i: the gate-prior accepted corner i"},
                                                 "corrected_bits": {**_INT, "description": "bit i: the gate-prior replaced corner i from its shape"}}),
    "/vision/fix": ("racer.GateMeasurement", {"t_frame_s": _NUM, "t_arrival_s": _NUM, "gate_index": _INT, "position_ned_m": _vec(3), "yaw_rad": _NUM, "relative_yaw_rad": _NUM,
                                             "corners_used": _INT, "residual_px": _NUM, "plain_position_ned_m": {"type": ["array", "null"]}, "distance_m": _NUMN,
                                             "mount_yaw_rad": {**_NUMN, "description": "the believed camera mount's yaw error this frame shows, rad (null: not seen)"},
                                             "dropped_corner": {"type": ["integer", "null"], "description": "the corner the PnP left out as an outlier (0-7: outer TL TR BR BL, inner TL TR BR BL)"},
                                             "residual_all_px": {**_NUMN, "description": "where a corner was left out, the residual with every corner in"},
                                             "buffered": _BOOL}),
    "/failsafe/event": ("racer.FailsafeEvent", {"t_s": _NUM, "kind": _STR, "action": _STR, "reason": _STR, "t_fault_s": _NUMN, "cleared": _BOOL}),
    "/flight/threads": ("racer.ThreadTimings", {"thread": _STR, "t_wake_s": {"type": "array", "items": _NUM, "description": "flight-clock time of each wake-up"},
                                               "processing_ms": {"type": "array", "items": _NUM, "description": "time spent on each input"}, "dropped": _INT}),
    "/race/gate_passage": ("racer.GatePassage", {"t_s": _NUM, "gate_index": _INT, "gate_name": _STR, "offset_gate_m": _vec(2, "y right, z down in the gate frame"), "speed_mps": _NUM}),
    "/race/summary": ("racer.FlightSummary", {"finished": _BOOL, "end": _STR}),
}
FOXGLOVE_TOPICS: dict[str, str] = {
    "/tf": "FrameTransform",
    "/truth/pose": "PoseInFrame",
    "/estimate/pose": "PoseInFrame",
    "/track/believed": "SceneUpdate",
    "/track/true": "SceneUpdate",
    "/camera/image": "CompressedImage",
    "/camera/mask": "CompressedImage",
    "/camera/annotations": "ImageAnnotations",
    "/log": "Log",
}
# Topics logged straight from sample rows, one JSON object a row encoded natively (the
# sensors and the truth are 750 messages a simulated second, the control state and command
# 100 more: a dict and an encoder call each cost lockstep about 4 ms a simulated second
# a hundred). (key, first column, kind, count); keys as in RACER_TOPICS.
STATE_ROW_WIDTH = 14  # t, position 3, velocity 3, attitude 4, rate 3: StateSample.to_record's order
COMMAND_ROW_WIDTH = 6  # t, roll, pitch, yaw rate, throttle, armed
ROW_TOPICS: dict[str, tuple[int, list[tuple[str, int, str, int]]]] = {
    "/sensors/imu": (ImuSamples.WIDTH, [("t_s", 0, "number", 1), ("accel_body_mps2", 1, "array", 3), ("gyro_body_radps", 4, "array", 3)]),
    "/sensors/range": (RangeSamples.WIDTH, [("t_s", 0, "number", 1), ("range_m", 1, "number", 1), ("valid", 2, "bool", 1)]),
    "/truth/state": (TRUTH_WIDTH, [("t_s", T, "number", 1), ("position_ned_m", POS.start, "array", 3), ("velocity_ned_mps", VEL.start, "array", 3),
                                   ("attitude_world_from_body", QUAT.start, "array", 4), ("rate_body_radps", RATE.start, "array", 3),
                                   ("motor_thrust_n", MOTORS.start, "array", 4), ("specific_force_body_mps2", SPECIFIC_FORCE.start, "array", 3),
                                   ("on_ground", ON_GROUND, "bool", 1)]),
    "/control/state_used": (STATE_ROW_WIDTH, [("t_s", 0, "number", 1), ("position_ned_m", 1, "array", 3), ("velocity_ned_mps", 4, "array", 3),
                                              ("attitude_world_from_body", 7, "array", 4), ("rate_body_radps", 11, "array", 3)]),
    "/control/command": (COMMAND_ROW_WIDTH, [("t_s", 0, "number", 1), ("roll_rate_radps", 1, "number", 1), ("pitch_rate_radps", 2, "number", 1),
                                            ("yaw_rate_radps", 3, "number", 1), ("throttle_frac", 4, "number", 1), ("armed", 5, "bool", 1)]),
}
WRITER_BATCH_S = 0.01  # the threaded writer's wake-up period: ~25 records a batch in flight
CHUNK_SPAN_S = 1.0  # ours: a chunk holds at most about this much flight time, so a cut file (or a damaged chunk) loses about a second, also in lockstep's fast runs
PENDING_ROWS_MAX = 4096  # rows of a topic held for encoding in one call at the most (else at each flush)
POSE_EVERY_S = 0.02  # the pose and transform topics at 50 Hz (truth is 200 Hz in /truth/state)
JPEG_QUALITY = 80
# ours: GateNet's mask is logged at half the pipeline's 360 px, near the network's own 160 px
# output (the 360 px is its linear upsampling): a quarter of the PNG work (0.67 -> 0.2 ms)
MASK_LOG_PX = 180



_ORJSON = orjson.OPT_SERIALIZE_NUMPY


def dumps(record: dict) -> bytes:
    """Compact JSON; NaN and inf become null (orjson's rule), numpy arrays lists. orjson
    formats a float in a tenth of the time of json or %r: 200 Hz truth, 430 Hz IMU and the
    50 Hz topics cost the lockstep loop ~2 ms a simulated second instead of ~10."""
    return orjson.dumps(record, option=_ORJSON)


def _ns(t_s: float) -> int:
    """A sample time as log time in ns (0 for a time that is not finite or negative)."""
    return int(round(t_s * 1e9)) if math.isfinite(t_s) and 0 < t_s < 1e9 else 0


def _put_end(q: queue.Queue, thread: threading.Thread | None) -> None:
    """Asks a log thread to finish what it has and stop; never waits for ever."""
    try:
        q.put(None, timeout=10.0)
    except queue.Full:
        pass
    if thread is not None and thread.is_alive():
        thread.join(timeout=10.0)


class McapFlightLog(OnboardRecorder):
    """Writes every topic of a flight. Refuses to overwrite an existing file.

    `threaded`: the writer runs in its own thread behind a bounded queue (real time); else the
    callers write inline (lockstep). Images always go through the vision-logging thread;
    `block_images` makes their queue wait rather than drop (lockstep: the log keeps every
    frame)."""

    def __init__(self, path: Path, threaded: bool = False, block_images: bool = True, flush_s: float = 0.5,
                 queue_size: int = 20000, image_queue_size: int = 8, frame_scale: float = 1.0, images: bool = True) -> None:
        """`frame_scale`: camera frames are logged at this fraction of their size (1: as
        taken; 0.5 makes the log smaller and quarters the JPEG work: 7 -> 3.5 ms a frame here).
        `images` False: no frames, masks or annotations (a campaign's logs for the odometry
        study: a tenth of the size)."""
        if not 0.1 <= frame_scale <= 1.0:
            raise LogError(f"frame scale {frame_scale}: expected a fraction in [0.1, 1]")
        self.frame_scale = frame_scale
        self.images = images
        self.path = Path(path)
        new_file(self.path, command="racer")  # not a link, not there: the one rule for what racer writes
        try:
            self._file = open(self.path, "xb")  # noqa: SIM115 - closed in close(); x: never over a file made meanwhile
        except OSError as exc:
            raise LogError(f"{str(self.path)[:160]}: cannot create the log ({exc.strerror or exc.__class__.__name__})") from None
        self._writer = McapWriter(self._file, chunk_bytes=4 << 20)
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        for topic, (name, props) in RACER_TOPICS.items():
            sch = {"type": "object", "title": name, "properties": props}
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(sch).encode())
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        fox_ids: dict[str, int] = {}
        for topic, name in FOXGLOVE_TOPICS.items():
            if name not in fox_ids:
                fox_ids[name] = self._writer.register_schema(name=f"foxglove.{name}", encoding="jsonschema", data=fg.schema(name))
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=fox_ids[name])
        self._layouts = {topic: RowLayout(fields, width) for topic, (width, fields) in ROW_TOPICS.items()}
        self._pending: dict[str, list[np.ndarray]] = {topic: [] for topic in ROW_TOPICS}
        self._pending_n = dict.fromkeys(ROW_TOPICS, 0)
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self._n_since_check = 0
        self._last_t = 0.0
        self._flushed_t = 0.0  # flight time of the last flush
        self._next_pose_t = 0.0
        self.dropped = 0
        self.images_dropped = 0
        self._count_lock = threading.Lock()
        self.messages = 0
        self._closed = False
        self._queue: queue.Queue | None = None
        self._writer_thread: threading.Thread | None = None
        self._threaded = threaded  # real time: the log's threads run at idle priority (racer/priority.py)
        if threaded:
            self._queue = queue.Queue(maxsize=queue_size)
            self._writer_thread = threading.Thread(target=self._write_loop, name="log-writer", daemon=True)
            self._writer_thread.start()
        self.block_images = block_images
        self._images: queue.Queue = queue.Queue(maxsize=image_queue_size)
        self._image_thread = threading.Thread(target=self._image_loop, name="vision-log", daemon=True)
        self._image_thread.start()
        self.thread_timing: Callable[[str, float], None] | None = None  # (thread, processing s): set by the real-time runner
        self.write("/tf", 0.0, fg.map_transform(0.0))

    # ---- the writing core ---------------------------------------------------------------
    def _add(self, topic: str, t_s: float, data: bytes, compressible: bool = True) -> None:
        ns = _ns(t_s)
        with self._lock:
            if self._closed:
                return
            self._writer.add_message(self._channels[topic], ns, data, compressible=compressible)
            self.messages += 1
            if t_s > self._last_t:
                self._last_t = t_s
            self._maybe_flush_locked(1)

    def _add_rows(self, topic: str, rows: np.ndarray) -> None:
        """Sample rows of a ROW_TOPICS topic: held, and encoded together at the next flush
        (or once PENDING_ROWS_MAX are held), so a kill loses no more than it would anyway."""
        if not len(rows):
            return
        if rows.ndim != 2 or rows.shape[1] != self._layouts[topic].width:  # one bad record is dropped alone, never its topic's batch
            raise ValueError(f"{topic}: rows of {rows.shape}, expected (N, {self._layouts[topic].width})")
        with self._lock:
            if self._closed:
                return
            self._pending[topic].append(rows)
            self._pending_n[topic] += len(rows)
            t = float(rows[-1, 0])
            if t > self._last_t:
                self._last_t = t
            if self._pending_n[topic] >= PENDING_ROWS_MAX:
                self._encode_locked(topic)
            self._maybe_flush_locked(0)

    def _encode_locked(self, topic: str) -> None:
        blocks = self._pending[topic]
        if not blocks:
            return
        self._pending[topic], self._pending_n[topic] = [], 0
        try:
            rows = np.ascontiguousarray(blocks[0] if len(blocks) == 1 else np.concatenate(blocks), dtype=np.float64)
            cid = self._channels[topic]
            records, index = mcap_row_records(self._layouts[topic], rows, cid, self._writer.next_sequence)
        except Exception:  # noqa: BLE001 - rows that cannot be encoded are dropped (counted), never the others or the file
            self.dropped += sum(len(b) for b in blocks)
            return
        self._writer.add_records(cid, records, index)
        self.messages += len(index)

    def _maybe_flush_locked(self, n_added: int) -> None:
        """Every 64 messages (or row batches), look at the clock: a chunk closes and the file
        flushes every flush_s."""
        self._n_since_check += max(n_added, 1)
        if self._n_since_check >= 64:
            self._n_since_check = 0
            if time.monotonic() - self._last_flush >= self.flush_s or self._last_t - self._flushed_t >= CHUNK_SPAN_S:
                self._flush_locked()

    def _flush_locked(self) -> None:
        for topic in self._pending:
            self._encode_locked(topic)
        self._writer.flush()  # closes the chunk in progress and flushes the file
        self._last_flush = time.monotonic()
        self._flushed_t = self._last_t

    def _submit(self, fn: Callable[..., None], *args) -> None:  # noqa: ANN002
        """Inline (lockstep) or to the writer thread; a record that cannot be written or does
        not fit is counted as dropped, never raised into the flight."""
        q = self._queue
        if q is None:
            try:
                fn(*args)
            except Exception:  # noqa: BLE001 - the log never stops the flight
                self._drop()
            return
        try:
            q.put_nowait((fn, args))
        except queue.Full:
            self._drop()

    def _drop(self, images: bool = False) -> None:
        with self._count_lock:
            if images:
                self.images_dropped += 1
            else:
                self.dropped += 1

    def _write_loop(self) -> None:
        """Wakes every WRITER_BATCH_S and writes what came meanwhile: one wake-up (and one
        take of the GIL from the flight's threads) per batch, not per record."""
        lower_thread_priority(idle=self._threaded)
        q = self._queue
        assert q is not None
        while True:
            try:
                item = q.get(timeout=self.flush_s / 2)
            except queue.Empty:
                with self._lock:
                    if not self._closed and time.monotonic() - self._last_flush >= self.flush_s:
                        self._flush_locked()
                continue
            w0 = time.perf_counter()
            n = 0
            while item is not None:
                fn, args = item
                try:
                    fn(*args)
                except Exception:  # noqa: BLE001 - a record that cannot be written is dropped, never the flight
                    self._drop()
                n += 1
                try:
                    item = q.get_nowait()
                except queue.Empty:
                    break
            timing = self.thread_timing
            if timing is not None and n:
                timing("log", time.perf_counter() - w0)
            if item is None:
                return
            time.sleep(WRITER_BATCH_S)

    def write(self, topic: str, t_s: float, record: dict) -> None:
        self._submit(lambda: self._add(topic, t_s, dumps(record)))

    record = write

    # ---- topics -------------------------------------------------------------------------
    def sensors(self, packet: SensorPacket) -> None:
        self._submit(self._write_sensors, packet.imu.rows, packet.range.rows)

    def _write_sensors(self, imu: np.ndarray, rng: np.ndarray) -> None:
        self._add_rows("/sensors/imu", imu)
        self._add_rows("/sensors/range", rng)

    def truth(self, samples: TruthSamples) -> None:
        self._submit(self._write_truth, samples.rows)

    def _write_truth(self, rows: np.ndarray) -> None:
        self._add_rows("/truth/state", rows)
        if not len(rows):
            return
        last = rows[-1].tolist()
        t = last[0]
        if t >= self._next_pose_t and all(math.isfinite(x) for x in last[:11]):
            self._next_pose_t = t + POSE_EVERY_S - 1e-9
            self._add("/truth/pose", t, dumps(fg.pose_in_frame(t, last[POS], last[QUAT])))
            self._add("/tf", t, dumps(fg.frame_transform(t, "world_ned", "truth_body", last[POS], last[QUAT])))

    def control(self, state: StateSample, command: RateCommand, internals) -> None:  # noqa: ANN001
        self._submit(self._write_control, state, command, internals)

    def _write_control(self, state: StateSample, command: RateCommand, internals) -> None:  # noqa: ANN001
        t = state.t_s
        self._add_rows("/control/state_used", np.concatenate(((t,), state.position_ned_m, state.velocity_ned_mps, state.attitude_world_from_body, state.rate_body_radps))[None])
        c = command
        self._add_rows("/control/command", np.array([[c.t_s, c.roll_rate_radps, c.pitch_rate_radps, c.yaw_rate_radps, c.throttle_frac, float(c.armed)]]))
        if internals is not None:
            self._add("/control/internals", internals.t_s, dumps(internals.to_record()))
        if state.is_finite():
            self._add("/estimate/pose", t, dumps(fg.pose_in_frame(t, state.position_ned_m, state.attitude_world_from_body)))
            self._add("/tf", t, dumps(fg.frame_transform(t, "world_ned", "estimate_body", state.position_ned_m, state.attitude_world_from_body)))

    def estimate(self, t_s: float, internals: Callable[[], dict]) -> None:
        rec = internals()
        t = rec["t_s"] if rec.get("t_s") is not None else t_s  # stamped with the estimator's own sample time
        self._submit(lambda: self._add("/estimation/internals", t, dumps(rec)))

    def fix(self, t_s: float, result: PerceptionResult, buffered: bool) -> None:
        m = result.measurement
        if m is not None:
            self.write("/vision/fix", m.t_frame_s, m.to_record() | {"t_arrival_s": t_s, "buffered": bool(buffered)})

    def failsafe(self, event: FailsafeEvent) -> None:
        self.write("/failsafe/event", event.t_s, event.to_record())
        level = fg.LOG_INFO if event.cleared else fg.LOG_WARNING if event.action.value in ("continue", "level-and-slow") else fg.LOG_ERROR
        text = f"failsafe {event.kind.value}: {event.reason}" + ("" if event.cleared else f" -> {event.action.value}")
        self.write("/log", event.t_s, fg.log_line(event.t_s, level, text))

    def vision(self, frame: CameraFrame, result: PerceptionResult) -> None:
        rec = {"t_s": frame.t_exposure_s, "camera": frame.camera, "frame_index": frame.index, "reason": result.reason, "timings_ms": result.timings_ms,
               "corners_px": np.asarray(result.corners_px).tolist(), "usable": result.usable.tolist(), "pixels_read": result.pixels_read, "gatenet_finite": result.gatenet_finite,
               "detected_bits": result.detected_bits, "accepted_bits": result.accepted_bits, "corrected_bits": result.corrected_bits}
        self.write("/vision/result", frame.t_exposure_s, rec)
        item = (frame, result)
        if self._closed or not self.images:
            return
        try:
            if self.block_images:
                self._images.put(item, timeout=5.0)
            else:
                self._images.put_nowait(item)
        except queue.Full:
            self._drop(images=True)

    def _image_loop(self) -> None:
        lower_thread_priority(idle=self._threaded)
        while True:
            item = self._images.get()
            if item is None:
                return
            frame, result = item
            w0 = time.perf_counter()
            try:
                t = frame.t_exposure_s
                image = frame.image
                if self.frame_scale < 1.0:
                    image = cv2.resize(image, None, fx=self.frame_scale, fy=self.frame_scale, interpolation=cv2.INTER_AREA)
                ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                if ok:
                    self._add("/camera/image", t, dumps(fg.compressed_image(t, frame.camera, jpg.tobytes(), "jpeg")), compressible=False)
                if result.mask is not None and result.mask.size:
                    mask = result.mask
                    if mask.shape[0] > MASK_LOG_PX:
                        mask = cv2.resize(mask, (MASK_LOG_PX, MASK_LOG_PX), interpolation=cv2.INTER_AREA)
                    ok, png = cv2.imencode(".png", mask)
                    if ok:
                        self._add("/camera/mask", t, dumps(fg.compressed_image(t, frame.camera + "_mask", png.tobytes(), "png")))
                corners = np.asarray(result.corners_px) * self.frame_scale  # in the logged image's pixels
                self._add("/camera/annotations", t, dumps(fg.corner_annotations(t, corners, result.usable, result.measurement is not None)))
                timing = self.thread_timing
                if timing is not None:
                    timing("vision_log", time.perf_counter() - w0)
            except Exception:  # noqa: BLE001 - an image that cannot be logged is dropped, never the flight
                self._drop(images=True)

    def threads(self, name: str, t_wake_s: list[float], processing_ms: list[float], dropped: int) -> None:
        self.write("/flight/threads", t_wake_s[-1] if t_wake_s else self._last_t, {"thread": name, "t_wake_s": t_wake_s, "processing_ms": processing_ms, "dropped": dropped})

    # ---- the run ------------------------------------------------------------------------
    def scene(self, believed_gates, true_gates) -> None:  # noqa: ANN001
        self.write("/track/believed", 0.0, fg.gates_scene(0.0, believed_gates, "believed", (0.1, 0.4, 1.0, 0.8)))
        if true_gates is not None:
            self.write("/track/true", 0.0, fg.gates_scene(0.0, true_gates, "true", (1.0, 0.5, 0.0, 0.5)))

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        with self._lock:
            self._writer.add_attachment(name, media_type, data, log_time=0, create_time=time.time_ns())

    def metadata(self, name: str, values: dict[str, str]) -> None:
        with self._lock:
            self._writer.add_metadata(name, {k: str(v) for k, v in values.items()})

    def close(self, summary: dict | None = None) -> None:
        """Drains the threads, writes the summary and the index; the file is complete."""
        if self._closed:
            return
        _put_end(self._images, self._image_thread)
        q = self._queue
        if q is not None:
            _put_end(q, self._writer_thread)
            self._queue = None  # late records are now written inline, under the lock
        if summary is not None:
            self._add("/race/summary", self._last_t, dumps(summary | {"log_dropped": self.dropped, "log_images_dropped": self.images_dropped}))
        with self._lock:
            for topic in self._pending:
                self._encode_locked(topic)
            self._closed = True
            self._writer.finish()
            self._file.close()
