"""A small, fast MCAP writer (the format: mcap.dev/spec), for the flight log.

The `mcap` package's writer costs about 4 us a message in Python; the log writes some 1100
messages per simulated second, so that alone held lockstep on truth under 35x real time. This
one packs each message record with one struct call into the chunk's buffer (about 1 us) and
keeps the per-channel message index as plain lists. Files are read by the `mcap` package and by
Foxglove; tests/test_flight_log.py checks them against `mcap`'s reader with CRCs validated.

Layout: header, then schemas and channels outside any chunk (so that a file cut off at any
point still names every channel its messages use), then lz4 chunks each followed by its
message indexes, attachments and metadata as they come; `finish` writes the data end, the
summary (schemas, channels, chunk, attachment and metadata indexes, statistics), the summary
offsets and the footer.
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

import lz4.frame

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX = 1, 2, 3, 4, 5, 6, 7, 8
OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 9, 10, 11, 12, 13, 14, 15
_MSG = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time


def _str(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _map_str(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return struct.pack("<BQ", op, len(content)) + content


class McapWriter:
    def __init__(self, stream: BinaryIO, chunk_bytes: int = 1 << 20, compress: bool = True, profile: str = "", library: str = "racer") -> None:
        self._out = stream
        self._pos = 0
        self.chunk_bytes = chunk_bytes
        self.compress = compress
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._n_messages = 0
        self._n_attachments = 0
        self._n_metadata = 0
        self._n_chunks = 0
        self._t_min: int | None = None
        self._t_max = 0
        self._buf = bytearray()
        self._chunk_compressible = True
        self._index: dict[int, list[int]] = {}  # channel -> flat [log_time, offset, ...] of the open chunk
        self._chunk_t_min: int | None = None
        self._chunk_t_max = 0
        self._seq = 0
        self._finished = False
        self._write(MAGIC + _record(OP_HEADER, _str(profile) + _str(library)))

    def _write(self, data: bytes) -> None:
        self._out.write(data)
        self._pos += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _str(name) + _str(encoding) + struct.pack("<I", len(data)) + data)
        self._schemas.append(rec)
        self._write(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _str(topic) + _str(message_encoding) + _map_str(metadata or {}))
        self._channels.append(rec)
        self._counts[cid] = 0
        self._write(rec)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None, compressible: bool = True) -> None:
        """`compressible` False (a JPEG, say): the chunk holding it is stored as it is, since
        lz4 spends ~4 ms a MB on data it cannot shrink."""
        if not compressible:
            self._chunk_compressible = False
        buf = self._buf
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append(log_time)
        idx.append(len(buf))
        buf += _MSG.pack(OP_MESSAGE, 22 + len(data), channel_id, self._seq, log_time, log_time if publish_time is None else publish_time)
        buf += data
        self._seq += 1
        self._counts[channel_id] += 1
        self._added(log_time, log_time)

    def add_records(self, channel_id: int, records: bytes, index) -> None:  # noqa: ANN001 - (N, 2) uint64 array
        """Message records made elsewhere (racer._native.mcap_row_records) for one channel:
        `index` holds each record's log time and offset in `records`; their sequence numbers
        must start at `next_sequence`."""
        n = len(index)
        if n == 0:
            return
        buf = self._buf
        entries = index.copy()
        entries[:, 1] += len(buf)
        self._index.setdefault(channel_id, []).extend(entries.ravel().tolist())
        buf += records
        self._seq += n
        self._counts[channel_id] += n
        self._added(int(index[:, 0].min()), int(index[:, 0].max()))

    def _added(self, t_lo: int, t_hi: int) -> None:
        """Messages from t_lo to t_hi ns went into the open chunk: its time span, and closed once full."""
        if self._chunk_t_min is None or t_lo < self._chunk_t_min:
            self._chunk_t_min = t_lo
        if t_hi > self._chunk_t_max:
            self._chunk_t_max = t_hi
        if len(self._buf) >= self.chunk_bytes:
            self.close_chunk()

    @property
    def next_sequence(self) -> int:
        return self._seq

    def close_chunk(self) -> None:
        """Writes the open chunk (if it holds anything) and its message indexes."""
        if not self._buf:
            return
        raw = self._buf
        squeeze = self.compress and self._chunk_compressible
        data = lz4.frame.compress(raw) if squeeze else raw
        compression = "lz4" if squeeze else ""
        t0, t1 = self._chunk_t_min or 0, self._chunk_t_max
        head = struct.pack("<QQQI", t0, t1, len(raw), zlib.crc32(raw)) + _str(compression) + struct.pack("<Q", len(data))
        chunk_start = self._pos
        self._write(struct.pack("<BQ", OP_CHUNK, len(head) + len(data)) + head)
        self._write(data)  # the records as they are: no copy of megabytes of frames
        chunk_len = self._pos - chunk_start
        index_start = self._pos
        offsets = []
        parts = []
        pos = index_start
        for cid, flat in self._index.items():
            entries = struct.pack(f"<{len(flat)}Q", *flat)
            rec = _record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(entries)) + entries)
            offsets.append((cid, pos))
            parts.append(rec)
            pos += len(rec)
        self._write(b"".join(parts))
        offsets_map = b"".join(struct.pack("<HQ", c, o) for c, o in offsets)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", t0, t1, chunk_start, chunk_len) + struct.pack("<I", len(offsets_map)) + offsets_map
                                           + struct.pack("<Q", pos - index_start) + _str(compression) + struct.pack("<QQ", len(data), len(raw))))
        self._n_messages += sum(len(v) // 2 for v in self._index.values())
        self._t_min = t0 if self._t_min is None else min(self._t_min, t0)
        self._t_max = max(self._t_max, t1)
        self._n_chunks += 1
        self._buf = bytearray()
        self._index = {}
        self._chunk_t_min, self._chunk_t_max = None, 0
        self._chunk_compressible = True

    def flush(self) -> None:
        """Closes the open chunk and flushes the file: what was added so far survives a kill."""
        self.close_chunk()
        self._out.flush()

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0, create_time: int = 0) -> None:
        self.close_chunk()
        body = struct.pack("<QQ", log_time, create_time) + _str(name) + _str(media_type) + struct.pack("<Q", len(data)) + data
        rec = _record(OP_ATTACHMENT, body + struct.pack("<I", zlib.crc32(body)))
        start = self._pos
        self._write(rec)
        self._attachment_indexes.append(_record(OP_ATTACHMENT_INDEX, struct.pack("<QQQQQ", start, len(rec), log_time, create_time, len(data)) + _str(name) + _str(media_type)))
        self._n_attachments += 1

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        self.close_chunk()
        rec = _record(OP_METADATA, _str(name) + _map_str(values))
        start = self._pos
        self._write(rec)
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, struct.pack("<QQ", start, len(rec)) + _str(name)))
        self._n_metadata += 1

    def finish(self) -> None:
        if self._finished:
            return
        self.close_chunk()
        self._finished = True
        self._write(_record(OP_DATA_END, struct.pack("<I", 0)))  # 0: data section CRC not computed
        summary_start = self._pos
        groups: list[tuple[int, int, int]] = []
        for op, records in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels), (OP_CHUNK_INDEX, self._chunk_indexes),
                            (OP_ATTACHMENT_INDEX, self._attachment_indexes), (OP_METADATA_INDEX, self._metadata_indexes)):
            if records:
                start = self._pos
                self._write(b"".join(records))
                groups.append((op, start, self._pos - start))
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        stats = struct.pack("<QHIIIIQQ", self._n_messages, len(self._schemas), len(self._channels), self._n_attachments, self._n_metadata,
                            self._n_chunks, self._t_min or 0, self._t_max) + struct.pack("<I", len(counts)) + counts
        start = self._pos
        self._write(_record(OP_STATISTICS, stats))
        groups.append((OP_STATISTICS, start, self._pos - start))
        offsets_start = self._pos
        self._write(b"".join(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, s, n)) for op, s, n in groups))
        self._write(_record(OP_FOOTER, struct.pack("<QQI", summary_start, offsets_start, 0)) + MAGIC)
        self._out.flush()
