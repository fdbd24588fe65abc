"""One MCAP log segment: the summary and chunk indexes through the official `mcap` reader,
chunks read and walked here (one read and one decompression per chunk, no Python object per
record), and a log cut short (no summary) read with `mcap.reader.NonSeekingReader`.
"""
from __future__ import annotations

import io
import struct
from dataclasses import dataclass

from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.descriptor_pool import DescriptorPool
from google.protobuf.message_factory import GetMessageClass
from mcap.reader import NonSeekingReader, SeekingReader

from . import _wire

# Topics kept whole (small): raw message bytes, in file order.
SMALL_TOPICS = ("/specimen", "/stress", "/cracks", "/run", "/segment")
# Topics indexed only (large frames), loaded one at a time.
FRAME_TOPICS = ("/particles", "/bonds")

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07


@dataclass(frozen=True)
class FrameRef:
    """Where one large frame is: its step, log time, and either the chunk (index into the
    summary's chunk indexes) and offset in the uncompressed chunk, or its ordinal on its topic
    (a log without summary, reloaded by streaming)."""

    step: int | None
    log_time: int
    chunk: int = -1
    offset: int = -1
    ordinal: int = -1


class Schemas:
    """Message classes and descriptors built once from a schema's FileDescriptorSet."""

    def __init__(self):
        self._pools: dict[bytes, DescriptorPool] = {}

    def descriptor(self, name: str, fds_bytes: bytes):
        pool = self._pools.get(fds_bytes)
        if pool is None:
            pool = DescriptorPool()
            fds = FileDescriptorSet.FromString(fds_bytes)
            by_name = {f.name: f for f in fds.file}

            def add(fd):
                for dep in fd.dependency:
                    if dep in by_name:
                        add(by_name.pop(dep))
                pool.Add(fd)

            while by_name:
                add(by_name.popitem()[1])
            self._pools[fds_bytes] = pool
        return pool.FindMessageTypeByName(name)

    def message_class(self, name: str, fds_bytes: bytes):
        return GetMessageClass(self.descriptor(name, fds_bytes))


def _decompress(compression: str, data: bytes, size: int, prefix: int | None = None) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        if prefix is None or prefix >= size:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data))
        parts, got = [], 0
        while got < prefix:
            b = reader.read(prefix - got)
            if not b:
                break
            parts.append(b)
            got += len(b)
        return b"".join(parts)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


class Segment:
    """One log file (`run.mcap` or a resumed `run.K.mcap`)."""

    def __init__(self, path, schemas: Schemas):
        self.path = str(path)
        self._schemas = schemas
        self.truncated: str | None = None
        self.summary = None
        self.small: dict[str, list[bytes]] | None = None
        self._frames: dict[str, list[FrameRef]] = {}
        self._steps: dict[tuple[int, int], int] = {}
        self.topic_schema: dict[str, tuple[str, bytes]] = {}
        self.counts: dict[str, int] = {}
        self._last_chunk = None
        with open(self.path, "rb") as f:
            self.size = f.seek(0, io.SEEK_END)
            f.seek(0)
            try:
                summary = SeekingReader(f).get_summary()
            except Exception as e:  # noqa: BLE001 - any failure: read it as a stream
                summary = None
                self.truncated = f"no readable summary ({type(e).__name__}: {e})"
            if summary is not None and summary.chunk_indexes:
                self.summary = summary
                self._cids = {c.topic: cid for cid, c in summary.channels.items()}
                for cid, c in summary.channels.items():
                    s = summary.schemas.get(c.schema_id)
                    if s is not None:
                        self.topic_schema[c.topic] = (s.name, s.data)
                if summary.statistics is not None:
                    self.counts = {
                        summary.channels[cid].topic: n
                        for cid, n in summary.statistics.channel_message_counts.items()
                    }
            else:
                if self.truncated is None:
                    self.truncated = "no summary"
                self._stream_all()

    # -- the streaming path (no summary) ----------------------------------------------------

    def _stream(self, f):
        """(channel topic, schema, message) of every message up to where the file ends; sets
        `truncated` to why it ended, if it ended with an error."""
        reader = NonSeekingReader(f, record_size_limit=1 << 30)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                yield schema, channel, message
        except Exception as e:  # noqa: BLE001 - a cut file ends with an error
            return f"{type(e).__name__}: {e}"
        return None

    def _stream_all(self):
        small = {t: [] for t in SMALL_TOPICS}
        frames = {t: [] for t in FRAME_TOPICS}
        n = 0
        with open(self.path, "rb") as f:
            gen = self._stream(f)
            while True:
                try:
                    schema, channel, m = next(gen)
                except StopIteration as stop:
                    err = stop.value
                    break
                n += 1
                t = channel.topic
                self.counts[t] = self.counts.get(t, 0) + 1
                if t not in self.topic_schema and schema is not None:
                    self.topic_schema[t] = (schema.name, schema.data)
                if t in small:
                    small[t].append(m.data)
                elif t in frames:
                    step = _wire.first_uint_field(m.data, 0, len(m.data))
                    frames[t].append(FrameRef(step, m.log_time, ordinal=len(frames[t])))
        self.truncated = f"file ends after {n} messages ({self.truncated}" + (
            f"; {err})" if err else ")"
        )
        self.small = small
        self._frames = frames

    def _stream_frame(self, topic: str, ordinal: int) -> bytes:
        k = 0
        with open(self.path, "rb") as f:
            for _s, channel, m in self._stream(f):
                if channel.topic == topic:
                    if k == ordinal:
                        return m.data
                    k += 1
        raise IndexError(f"{self.path}: {topic} frame {ordinal} not found")

    # -- the indexed path -------------------------------------------------------------------

    def _read_chunk(self, f, k: int, prefix: int | None = None) -> bytes:
        ci = self.summary.chunk_indexes[k]
        f.seek(ci.chunk_start_offset)
        rec = f.read(ci.chunk_length)
        op, _ln = _REC.unpack_from(rec, 0)
        if op != _OP_CHUNK:
            raise ValueError(f"{self.path}: no chunk at offset {ci.chunk_start_offset}")
        pos = 9 + _CHUNK_HEAD.size
        (clen,) = struct.unpack_from("<I", rec, pos)
        compression = rec[pos + 4 : pos + 4 + clen].decode()
        pos += 4 + clen
        (rlen,) = struct.unpack_from("<Q", rec, pos)
        pos += 8
        data = memoryview(rec)[pos : pos + rlen]
        return _decompress(compression, data, ci.uncompressed_size, prefix)

    def _chunks_with(self, topics) -> list[int]:
        cids = {self._cids[t] for t in topics if t in self._cids}
        return [
            k
            for k, ci in enumerate(self.summary.chunk_indexes)
            if not ci.message_index_offsets or cids.intersection(ci.message_index_offsets)
        ]

    def _walk(self, k: int, buf: bytes, small: dict):
        """Files the small messages of chunk `k` and notes the step of each frame in it."""
        topic_of = {cid: c.topic for cid, c in self.summary.channels.items()}
        frame_cids = {self._cids[t] for t in FRAME_TOPICS if t in self._cids}
        pos, end = 0, len(buf)
        rec, msg = _REC.unpack_from, _MSG.unpack_from
        while pos < end:
            op, ln = rec(buf, pos)
            body = pos + 9
            pos = body + ln
            if op != _OP_MESSAGE:
                continue
            cid = msg(buf, body)[0]
            if cid in frame_cids:
                a = body + _MSG.size
                self._steps[(k, body - 9)] = _wire.first_uint_field(buf, a, pos)
                continue
            lst = small.get(topic_of.get(cid))
            if lst is not None:
                lst.append(buf[body + _MSG.size : pos])

    def load_small(self):
        """Reads every small message (each chunk holding one once)."""
        if self.small is not None:
            return self.small
        small = {t: [] for t in SMALL_TOPICS}
        with open(self.path, "rb") as f:
            for k in self._chunks_with(SMALL_TOPICS):
                self._walk(k, self._read_chunk(f, k), small)
        self.small = small
        return small

    def small_messages(self, topic: str) -> list[bytes]:
        return self.load_small()[topic]

    def first_small(self, topic: str) -> bytes | None:
        """The first message of a small topic, reading only the chunks that hold it."""
        if self.small is not None:
            lst = self.small.get(topic)
            return lst[0] if lst else None
        if topic not in self._cids:
            return None
        cid = self._cids[topic]
        with open(self.path, "rb") as f:
            for k, ci in enumerate(self.summary.chunk_indexes):
                if cid not in ci.message_index_offsets:
                    continue
                buf = self._read_chunk(f, k)
                got = {topic: []}
                self._walk(k, buf, got)
                if got[topic]:
                    return got[topic][0]
        return None

    def _message_index(self, f, k: int, cid: int) -> list[tuple[int, int]]:
        ci = self.summary.chunk_indexes[k]
        f.seek(ci.message_index_offsets[cid])
        head = f.read(9 + 2 + 4)
        op, _ln = _REC.unpack_from(head, 0)
        if op != _OP_MESSAGE_INDEX:
            raise ValueError(f"{self.path}: no message index at {ci.message_index_offsets[cid]}")
        (n,) = struct.unpack_from("<I", head, 11)
        raw = f.read(n)
        return [struct.unpack_from("<QQ", raw, 16 * i) for i in range(n // 16)]

    def frames(self, topic: str) -> list[FrameRef]:
        """The frames of `topic` in file order; `step` is None where not known yet (see
        `step_of`): listing them reads only the message indexes."""
        got = self._frames.get(topic)
        if got is not None:
            return got
        out: list[FrameRef] = []
        cid = self._cids.get(topic)
        if cid is not None:
            with open(self.path, "rb") as f:
                for k, ci in enumerate(self.summary.chunk_indexes):
                    if cid not in ci.message_index_offsets:
                        continue
                    for t, o in sorted(self._message_index(f, k, cid), key=lambda e: e[1]):
                        out.append(FrameRef(self._steps.get((k, o)), t, chunk=k, offset=o))
        self._frames[topic] = out
        return out

    def step_of(self, topic: str, i: int) -> int:
        """The step of frame `i` of `topic` (decompresses its chunk up to the step field the
        first time; the chunk is kept for a following `frame_bytes`)."""
        frames = self.frames(topic)
        ref = frames[i]
        if ref.step is None:
            key = (ref.chunk, ref.offset)
            if key not in self._steps:
                need = ref.offset + 9 + _MSG.size + 11
                buf = self._chunk_cached(ref.chunk, prefix=need)
                a = ref.offset + 9 + _MSG.size
                self._steps[key] = _wire.first_uint_field(buf, a, min(len(buf), a + 11))
            ref = FrameRef(self._steps[key], ref.log_time, ref.chunk, ref.offset, ref.ordinal)
            frames[i] = ref
        return ref.step

    def steps(self, topic: str) -> list[int]:
        return [self.step_of(topic, i) for i in range(len(self.frames(topic)))]

    def find_step(self, topic: str, step: int) -> list[int]:
        """Indices of the frames of `topic` at `step` (steps rise in file order, so this
        bisects: a few chunk reads, not one per frame)."""
        lo, hi = 0, len(self.frames(topic))
        while lo < hi:
            mid = (lo + hi) // 2
            if self.step_of(topic, mid) < step:
                lo = mid + 1
            else:
                hi = mid
        out = []
        n = len(self.frames(topic))
        while lo < n and self.step_of(topic, lo) == step:
            out.append(lo)
            lo += 1
        return out

    def _chunk_cached(self, k: int, prefix: int | None = None) -> bytes:
        c = self._last_chunk
        if c is not None and c[0] == k and (c[2] or (prefix is not None and len(c[1]) >= prefix)):
            return c[1]
        with open(self.path, "rb") as f:
            buf = self._read_chunk(f, k, prefix)
        full = len(buf) >= self.summary.chunk_indexes[k].uncompressed_size
        self._last_chunk = (k, buf, full)
        return buf

    def frame_bytes(self, topic: str, ref: FrameRef):
        """(buffer, start, end) of one frame's message data."""
        if ref.ordinal >= 0:
            data = self._stream_frame(topic, ref.ordinal)
            return data, 0, len(data)
        buf = self._chunk_cached(ref.chunk)
        _op, ln = _REC.unpack_from(buf, ref.offset)
        body = ref.offset + 9
        return buf, body + _MSG.size, body + ln

    def descriptor(self, topic: str):
        name, data = self.topic_schema[topic]
        return self._schemas.descriptor(name, data)

    def message_class(self, topic: str):
        name, data = self.topic_schema[topic]
        return self._schemas.message_class(name, data)
