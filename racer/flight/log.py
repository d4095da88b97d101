"""The flight log: an MCAP file with one channel per topic, each message JSON (with a JSON
schema, so viewers such as Foxglove read it) and stamped with its sample time.

JSON grows without breaking readers: later topics (camera frames, masks) add channels with
their own schemas. Sample times are nanoseconds on the flight clock (t = 0 at the start).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from racer.errors import LogError
from racer.flight.lockstep import FlightRecorder
from racer.sim.drone import MOTORS, ON_GROUND, POS, QUAT, RATE, SPECIFIC_FORCE, T, VEL
from racer.sim.referee import GatePassage

_NUM = {"type": "number"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_VEC4 = {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4}

TOPICS: dict[str, tuple[str, dict]] = {
    "/truth/state": ("racer.TruthState", {"t_s": _NUM, "position_ned_m": _VEC3, "velocity_ned_mps": _VEC3, "attitude_world_from_body": _VEC4, "rate_body_radps": _VEC3, "motor_thrust_n": _VEC4, "specific_force_body_mps2": _VEC3, "on_ground": {"type": "boolean"}}),
    "/sensors/imu": ("racer.ImuSample", {"t_s": _NUM, "accel_body_mps2": _VEC3, "gyro_body_radps": _VEC3}),
    "/sensors/range": ("racer.RangeSample", {"t_s": _NUM, "range_m": {"type": ["number", "null"]}, "valid": {"type": "boolean"}}),
    "/control/state_used": ("racer.StateSample", {"t_s": _NUM, "position_ned_m": _VEC3, "velocity_ned_mps": _VEC3, "attitude_world_from_body": _VEC4, "rate_body_radps": _VEC3}),
    "/control/command": ("racer.RateCommand", {"t_s": _NUM, "roll_rate_radps": _NUM, "pitch_rate_radps": _NUM, "yaw_rate_radps": _NUM, "throttle_frac": _NUM}),
    "/control/internals": ("racer.ControlInternals", {"t_s": _NUM, "phase": {"type": "string"}, "gate_index": {"type": "integer"}}),
    "/estimation/internals": ("racer.EstimatorInternals", {"t_s": {"type": ["number", "null"]}, "mhe_active": {"type": "boolean"}, "mhe_buffer": {"type": "integer"}, "correction": {"type": "object"}, "counts": {"type": "object"}}),
    "/race/gate_passage": ("racer.GatePassage", {"t_s": _NUM, "gate_index": {"type": "integer"}, "gate_name": {"type": "string"}}),
    "/race/summary": ("racer.FlightSummary", {"finished": {"type": "boolean"}, "end": {"type": "string"}}),
}


def _ns(t_s: float) -> int:
    return max(0, int(round(t_s * 1e9)))


class McapFlightLog(FlightRecorder):
    """Writes every topic of a flight. Refuses to overwrite an existing file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if path.exists():
            raise LogError(f"{path}: a file is already there; choose another --log path (racer never overwrites a log)")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, "xb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise LogError(f"{path}: cannot create the log ({exc.strerror})") from None
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="racer")
        self._channels: dict[str, int] = {}
        for topic, (name, props) in TOPICS.items():
            schema = {"type": "object", "properties": props}
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._last_t = 0.0

    def write(self, topic: str, t_s: float, record: dict) -> None:
        ns = _ns(t_s)
        self._last_t = max(self._last_t, t_s)
        self._writer.add_message(self._channels[topic], log_time=ns, publish_time=ns, data=json.dumps(record, separators=(",", ":")).encode())

    def sensors(self, imu: np.ndarray, rng: np.ndarray, truth: np.ndarray) -> None:
        for row in imu.tolist():
            self.write("/sensors/imu", row[0], {"t_s": row[0], "accel_body_mps2": row[1:4], "gyro_body_radps": row[4:7]})
        for row in rng.tolist():
            valid = bool(row[2])
            rm = row[1] if np.isfinite(row[1]) else None
            self.write("/sensors/range", row[0], {"t_s": row[0], "range_m": rm, "valid": valid})
        for row in truth:
            self.write(
                "/truth/state",
                float(row[T]),
                {
                    "t_s": float(row[T]),
                    "position_ned_m": row[POS].tolist(),
                    "velocity_ned_mps": row[VEL].tolist(),
                    "attitude_world_from_body": row[QUAT].tolist(),
                    "rate_body_radps": row[RATE].tolist(),
                    "motor_thrust_n": row[MOTORS].tolist(),
                    "specific_force_body_mps2": row[SPECIFIC_FORCE].tolist(),
                    "on_ground": bool(row[ON_GROUND]),
                },
            )

    def control(self, state, command, internals) -> None:  # noqa: ANN001
        self.write("/control/state_used", state.t_s, state.to_record())
        self.write("/control/command", command.t_s, command.to_record())
        if internals is not None:
            self.write("/control/internals", internals.t_s, internals.to_record())

    def passage(self, passage: GatePassage) -> None:
        rec = {"t_s": passage.t_s, "gate_index": passage.gate_index, "gate_name": passage.gate_name, "offset_gate_m": list(passage.offset_gate_m), "speed_mps": passage.speed_mps}
        self.write("/race/gate_passage", passage.t_s, rec)

    def estimate(self, t_s: float, internals) -> None:  # noqa: ANN001 - Callable[[], dict]
        self.write("/estimation/internals", t_s, internals())

    def close(self, summary: dict | None = None) -> None:
        if summary is not None:
            self.write("/race/summary", self._last_t, summary)
        self._writer.finish()
        self._file.close()


@dataclass(frozen=True)
class LogInfo:
    path: str
    topics: dict[str, int]
    duration_s: float
    messages: int

    def to_dict(self) -> dict:
        return {"path": self.path, "topics": self.topics, "messages": self.messages, "duration_s": self.duration_s}


def log_info(path: Path) -> LogInfo:
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except FileNotFoundError:
        raise LogError(f"{path}: no such log") from None
    except Exception as exc:  # noqa: BLE001 - mcap raises many kinds on a damaged file
        raise LogError(f"{path}: not a readable MCAP log ({exc.__class__.__name__})") from None
    if summary is None or summary.statistics is None:
        raise LogError(f"{path}: MCAP log without a summary (was the flight interrupted?)")
    stats = summary.statistics
    topics = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    duration = (stats.message_end_time - stats.message_start_time) / 1e9 if stats.message_count else 0.0
    return LogInfo(str(path), dict(sorted(topics.items())), duration, stats.message_count)
