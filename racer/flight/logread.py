"""Reading flight logs, whole or truncated: `log_info` (topics, counts, duration, whether the
file was cut off) and `recover` (a complete copy of what survived a crash).

A log cut short (the flight was killed) has no summary; it is then read record by record from
the start, up to the first record that is incomplete.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from racer.errors import LogError
from racer.inputs import special
from racer.outputs import new_file


@dataclass(frozen=True)
class LogInfo:
    path: str
    topics: dict[str, int]
    duration_s: float
    messages: int
    truncated: bool
    attachments: list[str]

    def to_dict(self) -> dict:
        return {"path": self.path, "topics": self.topics, "messages": self.messages, "duration_s": self.duration_s,
                "truncated": self.truncated, "attachments": self.attachments}


def _open(path: Path):  # noqa: ANN202
    try:
        if special(path):
            raise LogError(f"{path}: not a regular file (a pipe or a device would never end)")
        return open(path, "rb")  # noqa: SIM115 - the caller closes it
    except FileNotFoundError:
        raise LogError(f"{path}: no such log") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder, not a log") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None


def _stream(path: Path):  # noqa: ANN202
    """Every readable record from the start, in order; stops quietly at the first damaged or
    incomplete one. Yields (record, None) and at the end (None, reason or None)."""
    with _open(path) as f:
        head = f.read(8)
        if head != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not a readable MCAP log (its first bytes are not the MCAP magic)")
        f.seek(0)
        reader = StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True)
        try:
            for record in reader.records:
                yield record, None
        except Exception as exc:  # noqa: BLE001 - a cut or damaged record ends the readable part (mcap, lz4 and struct raise their own kinds)
            yield None, exc.__class__.__name__
            return
        yield None, None


def log_info(path: Path) -> LogInfo:
    path = Path(path)
    with _open(path) as f:
        try:
            summary = make_reader(f).get_summary()
        except Exception:  # noqa: BLE001 - mcap raises many kinds on a damaged file; read it as a stream below
            summary = None
    # Every record is read with its CRC checked, also when the file has a summary: a summary
    # says what was written, not that it is still there (a byte flipped in a chunk).
    channels: dict[int, str] = {}
    counts: dict[str, int] = {}
    t_min, t_max, n = None, None, 0
    names: list[str] = []
    complete = False
    for record, _ in _stream(path):
        if record is None:
            break
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id, f"channel {record.channel_id}")
            counts[topic] = counts.get(topic, 0) + 1
            n += 1
            t_min = record.log_time if t_min is None else min(t_min, record.log_time)
            t_max = record.log_time if t_max is None else max(t_max, record.log_time)
        elif isinstance(record, Attachment):
            names.append(record.name)
        elif record.__class__.__name__ == "Footer":
            complete = True
    if n == 0 and not channels:
        raise LogError(f"{path}: no readable records (the flight was cut off before anything was written)")
    if complete and summary is not None and summary.statistics is not None:
        stats = summary.statistics  # every record read back: the summary's figures hold
        topics = {summary.channels[cid].topic: c for cid, c in stats.channel_message_counts.items()}
        duration = (stats.message_end_time - stats.message_start_time) / 1e9 if stats.message_count else 0.0
        return LogInfo(str(path), dict(sorted(topics.items())), duration, stats.message_count, False, names)
    duration = (t_max - t_min) / 1e9 if n else 0.0
    return LogInfo(str(path), dict(sorted(counts.items())), duration, n, not complete, names)


def recover(path: Path, out: Path) -> LogInfo:
    """Writes to `out` a complete MCAP holding every schema, channel, message, attachment and
    metadata record that `path` still holds. Never overwrites `out`."""
    path, out = Path(path), Path(out)
    with _open(path) as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise LogError(f"{path}: not a readable MCAP log (its first bytes are not the MCAP magic)")
    new_file(out, command="racer")
    try:
        fo = open(out, "xb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise LogError(f"{out}: cannot create ({exc.strerror})") from None
    try:
        w = Writer(fo, compression=CompressionType.LZ4)
        w.start(profile="", library="racer log recover")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        pending: dict[int, Channel] = {}
        n = 0
        for record, _ in _stream(path):
            if record is None:
                break
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = w.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    if record.schema_id in schema_ids or record.schema_id == 0:
                        channel_ids[record.id] = w.register_channel(record.topic, record.message_encoding, schema_ids.get(record.schema_id, 0), dict(record.metadata))
                    else:
                        pending[record.id] = record
            elif isinstance(record, Message):
                cid = channel_ids.get(record.channel_id)
                if cid is not None:
                    w.add_message(cid, log_time=record.log_time, publish_time=record.publish_time, data=record.data, sequence=record.sequence)
                    n += 1
            elif isinstance(record, Attachment):
                w.add_attachment(create_time=record.create_time, log_time=record.log_time, name=record.name, media_type=record.media_type, data=record.data)
            elif isinstance(record, Metadata):
                w.add_metadata(record.name, dict(record.metadata))
        if n == 0 and not channel_ids:
            raise LogError(f"{path}: no readable records to recover (the flight was cut off before anything was written)")
        w.add_metadata("racer.recovered", {"from": str(path), "messages": str(n), "channels_without_schema": str(len(pending))})
        w.finish()
    except BaseException:
        fo.close()
        out.unlink(missing_ok=True)
        raise
    fo.close()
    return log_info(out)


def attachment(path: Path, name: str) -> bytes | None:
    """The data of the first attachment called `name` that the log (complete or cut) holds."""
    for record, _ in _stream(Path(path)):
        if record is None:
            return None
        if isinstance(record, Attachment) and record.name == name:
            return record.data
    return None


def read_topics(path: Path, topics: list[str]) -> dict[str, list[dict]]:
    """The JSON messages of `topics`, in file order, from a complete or a truncated log."""
    import orjson

    out: dict[str, list[dict]] = {t: [] for t in topics}
    channels: dict[int, str] = {}
    for record, _ in _stream(Path(path)):
        if record is None:
            break
        if isinstance(record, Channel):
            channels[record.id] = record.topic
        elif isinstance(record, Message):
            topic = channels.get(record.channel_id)
            if topic in out:
                try:
                    out[topic].append(orjson.loads(record.data))
                except orjson.JSONDecodeError:
                    raise LogError(f"{path}: {topic}: a message is not JSON") from None
    return out
