"""The MCAP record layer the readers share: an incremental splitter and a record decoder.

The stock mcap readers cannot follow a growing file or resume at a partial record (see
``docs/log-format.md``, "Why a record parser of our own", for the measured attempt), so the
sequential readers feed bytes to a :class:`Splitter`, which hands out complete records and
waits at a partial one, and a :class:`Decoder` interprets them in file order. Neither trusts a
length field beyond :data:`~sim.log.format.MAX_RECORD_BYTES` or the bytes that are there; a
corrupt or foreign file is a one-line :class:`~sim.log.format.LogFormatError` naming the
file and byte offset.

Examples
--------
>>> s = Splitter("doc")
>>> s.feed(b"\\x89MCAP0\\r\\n" + bytes([0x01]) + (4).to_bytes(8, "little"))
>>> list(s.records()), s.offset, s.pending   # a record header without its body: wait
([], 8, 9)
"""

from __future__ import annotations

import struct
import threading
import warnings
import zlib
from dataclasses import dataclass
from typing import Iterator

from mcap.opcode import Opcode

from ..frame import Frame, Record
from .format import (
    FRAME_TOPIC,
    MAGIC,
    MAX_RECORD_BYTES,
    METADATA_NAME,
    SCENARIO_ATTACHMENT,
    TOPIC_CLASS,
    LogDamageWarning,
    LogFormatError,
    decode_frame,
    decode_scalar,
)

__all__ = ["Channel", "ChunkRef", "Cursor", "Decoder", "Message", "ShortRecord", "Splitter",
           "decompress"]

_OPCODES = {int(op) for op in Opcode}

class ShortRecord(Exception):
    """A record body is shorter than its fields say."""


class Cursor:
    """Bounds-checked little-endian reader over one record body."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: memoryview, pos: int = 0, end: int | None = None):
        self.buf, self.pos = buf, pos
        self.end = len(buf) if end is None else end

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > self.end:
            raise ShortRecord
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def _unpack(self, fmt: str, n: int) -> int:
        if self.pos + n > self.end:
            raise ShortRecord
        (value,) = struct.unpack_from(fmt, self.buf, self.pos)
        self.pos += n
        return value

    def u16(self) -> int:
        return self._unpack("<H", 2)

    def u32(self) -> int:
        return self._unpack("<I", 4)

    def u64(self) -> int:
        return self._unpack("<Q", 8)

    def records(self) -> Iterator[tuple[int, "Cursor"]]:
        """(opcode, body) of each record from here to the end; ShortRecord at a cut-off record."""
        while self.pos < self.end:
            op = self.take(1)[0]
            body = Cursor(self.buf, self.pos + 8, self.pos + 8 + self.u64())
            if body.end > self.end:
                raise ShortRecord
            self.pos = body.end
            yield op, body

    def string(self) -> str:
        try:
            return str(self.take(self.u32()), "utf-8")
        except UnicodeDecodeError:
            raise ShortRecord from None

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        if end > self.end:
            raise ShortRecord
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out


@dataclass(frozen=True)
class Channel:
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str


@dataclass(frozen=True)
class Message:
    channel: int
    log_time: int
    data: memoryview
    where: str  # "file: chunk at byte N" for error messages


@dataclass(frozen=True)
class ChunkRef:
    """Where one chunk (or an unchunked message) is, and what it holds."""

    offset: int
    length: int
    start_ns: int
    end_ns: int
    channels: frozenset[int] | None  # None = unknown (no message index)


class Splitter:
    """Incremental MCAP record splitter: feed bytes, take complete records.

    Waits at a partial record; never buffers more than one record plus the bytes fed; a
    length field above :data:`MAX_RECORD_BYTES` or an unknown opcode is a
    :class:`LogFormatError`. ``offset`` is the file offset of the first byte not yet
    consumed (after the last complete record).
    """

    def __init__(self, name: str):
        self.name = name
        self.buf = bytearray()
        self.offset = 0
        self.state = "magic"  # -> "records" -> (Footer) "tail" -> "done"

    @property
    def pending(self) -> int:
        return len(self.buf)

    def check_end(self) -> None:
        """At the end of the input: a partial record followed by the closing magic is not a
        cut-off log but a damaged length field; say so instead of reporting a cut."""
        if self.state == "records" and len(self.buf) >= 9 + 8 and bytes(self.buf[-8:]) == MAGIC:
            _, length = struct.unpack_from("<BQ", self.buf, 0)
            raise LogFormatError(f"{self.name}: corrupt file: the record at byte {self.offset} claims {length} "
                                 f"bytes, past the log's closing magic at byte {self.offset + len(self.buf) - 8} "
                                 "(a damaged length field)")

    def trailing(self) -> str | None:
        """A warning text when bytes follow the closing magic of a finished log."""
        if self.state == "done" and self.buf:
            return (f"{self.name}: {len(self.buf)} trailing byte(s) after the end of the log at byte "
                    f"{self.offset} ignored")
        return None

    def feed(self, data: bytes) -> None:
        self.buf += data

    def _consume(self, n: int) -> None:
        del self.buf[:n]
        self.offset += n

    def records(self) -> Iterator[tuple[int, int, memoryview]]:
        """Yield ``(offset, opcode, body)`` for each complete record buffered."""
        buf = self.buf
        while True:
            if self.state in ("magic", "tail"):
                have = bytes(buf[:8])
                if have != MAGIC[:len(have)]:
                    what = ("not an MCAP file (bad magic" if self.state == "magic"
                            else "corrupt file (bad closing magic")
                    raise LogFormatError(f"{self.name}: {what} at byte {self.offset})")
                if len(have) < 8:
                    return
                self._consume(8)
                self.state = "records" if self.state == "magic" else "done"
            elif self.state == "records":
                if len(buf) < 9:
                    return
                opcode, length = struct.unpack_from("<BQ", buf, 0)
                if opcode not in _OPCODES and opcode < 0x80:
                    raise LogFormatError(f"{self.name}: corrupt file: unknown record opcode "
                                         f"0x{opcode:02x} at byte {self.offset}")
                if length > MAX_RECORD_BYTES:
                    raise LogFormatError(f"{self.name}: corrupt file: record at byte {self.offset} "
                                         f"claims {length} bytes")
                if len(buf) < 9 + length:
                    return
                offset = self.offset
                # one copy, header included: the record starts on an aligned address, which
                # puts a chunk's first message data on an 8-byte boundary (Arrow views need it)
                body = memoryview(buf[:9 + length])[9:]
                self._consume(9 + length)
                if opcode == Opcode.FOOTER:
                    self.state = "tail"
                yield offset, opcode, body
            else:
                return


_local = threading.local()


def _zstd_decompressor():
    """This thread's zstd decompressor: making one costs 30 us, 15 times a small chunk's
    decompression (measured), and a live log has two chunks a frame (a decompressor serves one
    thread at a time, hence one per thread)."""
    import zstandard

    if getattr(_local, "zstd", None) is None:
        _local.zstd = zstandard.ZstdDecompressor()
    return _local.zstd


def decompress(compression: str, data: memoryview, size: int, where: str) -> memoryview:
    if size > MAX_RECORD_BYTES:
        raise LogFormatError(f"{where}: chunk claims {size} uncompressed bytes")
    if compression == "":
        out: bytes | memoryview = data
    elif compression == "lz4":
        import lz4.frame
        try:
            out = lz4.frame.decompress(data)
        except RuntimeError as exc:
            raise LogFormatError(f"{where}: corrupt lz4 chunk ({exc})") from None
    elif compression == "zstd":
        import zstandard
        try:
            out = _zstd_decompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise LogFormatError(f"{where}: corrupt zstd chunk ({exc})") from None
    else:
        raise LogFormatError(f"{where}: unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise LogFormatError(f"{where}: chunk holds {len(out)} bytes, its header says {size}")
    return memoryview(out)


class Decoder:
    """Interprets MCAP records in file order: header, metadata, schemas, channels, messages.

    Shared by the sequential readers. ``consume`` returns the messages a record holds.
    """

    def __init__(self, name: str):
        self.name = name
        self.header = False
        self.meta: dict[str, str] | None = None
        self.schemas: dict[int, tuple[str, str]] = {}
        self.channels: dict[int, Channel] = {}
        self.data_end = False
        #: the CRC-checked ``scenario.json`` attachment, bytes (None before it, or without one)
        self.scenario_attachment: bytes | None = None
        #: private/unknown records skipped after the slopewatch metadata
        self.unknown_records = 0
        #: the frame decoded last: a version-3 delta frame is decoded against it
        self.last_frame: Frame | None = None

    def _corrupt(self, what: str, offset: int) -> LogFormatError:
        return LogFormatError(f"{self.name}: corrupt {what} record at byte {offset}")

    def consume(self, offset: int, opcode: int, body: bytes | memoryview) -> list[Message]:
        view = memoryview(body)
        c = Cursor(view)
        try:
            if not self.header:
                if opcode != Opcode.HEADER:
                    raise LogFormatError(f"{self.name}: not an MCAP file (no Header at byte {offset})")
                c.string(), c.string()
                self.header = True
            elif opcode == Opcode.METADATA:
                name = c.string()
                data = c.string_map()
                if name == METADATA_NAME and self.meta is None:
                    self.meta = data
            elif opcode == Opcode.SCHEMA:
                self.read_schema(c)
            elif opcode == Opcode.CHANNEL:
                self.read_channel(c)
            elif opcode == Opcode.ATTACHMENT:
                self._attachment(c, offset)
            elif opcode == Opcode.CHUNK:
                return self._chunk(c, offset)
            elif opcode == Opcode.MESSAGE:
                self._need_meta(offset)
                return [self._message(c, f"{self.name}: message at byte {offset}")]
            elif opcode == Opcode.DATA_END:
                self.data_end = True
            elif opcode not in _OPCODES and self.meta is not None:
                # private records are legal MCAP, but slopewatch writes none: inside our log
                # this is most likely a damaged opcode, e.g. of a chunk (a frame lost)
                self.unknown_records += 1
                warnings.warn(LogDamageWarning(
                    f"{self.name}: unknown record (opcode 0x{opcode:02x}, {len(view)} bytes) at byte {offset} "
                    "skipped; slopewatch writes none, so the log may be damaged and a frame missing"),
                    stacklevel=4)
        except ShortRecord:
            raise self._corrupt(Opcode(opcode).name.lower() if opcode in _OPCODES else "private",
                                offset) from None
        return []

    def _attachment(self, c: Cursor, offset: int) -> None:
        c.u64(), c.u64()  # log_time, create_time
        name = c.string()
        c.string()  # media type
        data = c.take(c.u64())
        crc_end = c.pos
        crc = c.u32()
        if crc and zlib.crc32(c.buf[:crc_end]) != crc:
            raise LogFormatError(f"{self.name}: attachment {name!r} at byte {offset}: CRC mismatch (corrupt data)")
        if name == SCENARIO_ATTACHMENT and self.scenario_attachment is None:
            self.scenario_attachment = bytes(data)

    def _need_meta(self, offset: int) -> None:
        if self.meta is None:
            raise LogFormatError(f"{self.name}: not a slopewatch log (no {METADATA_NAME!r} "
                                 f"metadata before the first message at byte {offset})")

    def read_definition(self, opcode: int, c: Cursor) -> bool:
        """Take a Schema or Channel record (True), or leave any other record (False)."""
        if opcode == Opcode.SCHEMA:
            self.read_schema(c)
        elif opcode == Opcode.CHANNEL:
            self.read_channel(c)
        else:
            return False
        return True

    def read_schema(self, c: Cursor) -> None:
        sid = c.u16()
        name = c.string()
        encoding = c.string()
        c.take(c.u32())
        self.schemas[sid] = (name, encoding)

    def read_channel(self, c: Cursor) -> None:
        cid = c.u16()
        sid = c.u16()
        topic = c.string()
        encoding = c.string()
        c.string_map()
        schema_name, schema_encoding = self.schemas.get(sid, ("", ""))
        self.channels[cid] = Channel(topic, encoding, schema_name, schema_encoding)

    def _message(self, c: Cursor, where: str) -> Message:
        cid = c.u16()
        c.u32()  # sequence
        log_time = c.u64()
        c.u64()  # publish_time
        return Message(cid, log_time, c.take(c.end - c.pos), where)

    def _chunk(self, c: Cursor, offset: int) -> list[Message]:
        self._need_meta(offset)
        where = f"{self.name}: chunk at byte {offset}"
        c.u64(), c.u64()
        size = c.u64()
        crc = c.u32()
        compression = c.string()
        data = decompress(compression, c.take(c.u64()), size, where)
        if c.pos != c.end:
            raise LogFormatError(f"{where}: the chunk record is {c.end - c.pos} bytes longer than its "
                                 "contents (a damaged length field)")
        if crc and zlib.crc32(data) != crc:
            raise LogFormatError(f"{where}: CRC mismatch (corrupt data)")
        out = []
        try:
            for op, body in Cursor(data).records():
                if not self.read_definition(op, body) and op == Opcode.MESSAGE:
                    out.append(self._message(body, where))
        except ShortRecord:
            raise LogFormatError(f"{where}: corrupt record inside the chunk") from None
        return out

    def decode(self, msg: Message) -> Record | None:
        """Message -> Record, or None for a topic this version does not know."""
        channel = self.channels.get(msg.channel)
        if channel is None:
            raise LogFormatError(f"{msg.where}: message on unknown channel {msg.channel}")
        if channel.topic == FRAME_TOPIC:
            self.last_frame = decode_frame(msg.data, msg.where, self.last_frame)
            return self.last_frame
        cls = TOPIC_CLASS.get(channel.topic)
        return None if cls is None else decode_scalar(cls, msg.data, msg.where)


