"""Reading a finished or crashed log file: :class:`LogFile` through :func:`open_log`.

A complete file is read through its summary: the chunk index gives seek by time
(:meth:`LogFile.frame_at`) and one chunk in memory at a time. A file without a usable summary
(its writer crashed or it was cut off) is scanned once, up to its last complete record, with
a :class:`~sim.log.format.LogTruncatedWarning` naming the byte offset of the cut.

Examples
--------
>>> import io, os, tempfile
>>> from sim.frame import ProbeSample
>>> from sim.log import LogWriter
>>> path = os.path.join(tempfile.mkdtemp(), "doc.mcap")
>>> with LogWriter(path, {"name": "doc"}, "0.1.0") as w:
...     w.write_probe(ProbeSample(t=0.001, vx=0.0, vy=-0.002, n=4))
>>> with open_log(path) as log:
...     log.indexed, log.finished, [s.vy for s in log.scalars(ProbeSample)]
(True, True, [-0.002])
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import math
import os
import struct
import warnings
from pathlib import Path
from typing import Any, Iterator

from mcap.opcode import Opcode

from ..frame import Frame, Record, RunEnd
from .format import (
    FRAME_TOPIC,
    MAGIC,
    MAX_RECORD_BYTES,
    METADATA_NAME,
    READ_PIECE,
    RUN_END_TOPIC,
    SCALAR_CHANNELS,
    TOPIC_CLASS,
    LogFormatError,
    LogDamageWarning,
    LogTruncatedWarning,
    LogWarning,
    MissingReference,
    RawMessage,
    frame_follows,
    frame_time,
    log_time_ns,
)
from .parser import ChunkRef, Cursor, Decoder, Message, ShortRecord, Splitter
from .readers import ReaderBase, open_regular_file, truncation_message

__all__ = ["LogFile", "open_log"]


class LogFile(ReaderBase):
    """An open log file (finished or crashed); build with :func:`open_log`.

    Attributes
    ----------
    scenario : dict
        ``Scenario.to_dict()`` form (SI).
    code_version, format_version : str
    finished : bool
        The log has an end-of-run marker.
    run_end : RunEnd or None
    frame_count : int
    indexed : bool
        Read through the summary's chunk index (a complete file); False after a scan.
    truncated_at : int or None
        Byte offset where a crashed/cut file ends (after its last complete record).
    """

    #: offset of the chunk whose last frame the decoder holds (a delta frame may follow it)
    _last_frame_chunk = -1

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.name = str(self.path)
        try:
            self._file = os.fdopen(open_regular_file(self.path, self.name), "rb")
        except FileNotFoundError:
            raise FileNotFoundError(f"{self.name}: no such log file") from None
        try:
            self._size = os.fstat(self._file.fileno()).st_size
            self._decoder = Decoder(self.name)
            self.truncated_at: int | None = None
            #: warning text when bytes follow the end of a finished log (scan only)
            self.trailing: str | None = None
            self._counts: dict[int, int] = {}
            if not self._read_summary():
                self._scan()
            if self._decoder.meta is None:
                raise LogFormatError(f"{self.name}: not a slopewatch log (no {METADATA_NAME!r} metadata)")
            self._set_meta(self._decoder.meta, self._decoder.scenario_attachment)
            self._frame_ch = {cid for cid, ch in self._decoder.channels.items() if ch.topic == FRAME_TOPIC}
            self.frame_count = sum(self._counts.get(cid, 0) for cid in self._frame_ch)
            self._frame_refs = [r for r in self._refs if r.channels is None or r.channels & self._frame_ch]
            self._frame_starts = [r.start_ns for r in self._frame_refs]
        except BaseException:
            self._file.close()
            raise
        if self.truncated_at is not None:
            warnings.warn(LogTruncatedWarning(self._cut_message), stacklevel=3)

    # --- opening ----------------------------------------------------------------------
    def _read_at(self, offset: int, length: int) -> bytes:
        self._file.seek(offset)
        data = self._file.read(length)
        if len(data) != length:
            raise LogFormatError(f"{self.name}: record at byte {offset} runs past the end of the file")
        return data

    def _record_at(self, offset: int, length: int | None = None) -> tuple[int, memoryview]:
        if length is None:
            opcode, length = struct.unpack("<BQ", self._read_at(offset, 9))
            if length > min(MAX_RECORD_BYTES, self._size):
                raise LogFormatError(f"{self.name}: corrupt record length at byte {offset}")
            length += 9
        data = memoryview(self._read_at(offset, length))
        return data[0], data[9:]

    def _read_summary(self) -> bool:
        """Use the footer/summary of a complete file; False (scan instead) if it is not there."""
        d = self._decoder
        if self._size < 8 + 9 + 20 + 8 or self._read_at(self._size - 8, 8) != MAGIC:
            return False
        footer_at = self._size - 8 - 29
        opcode, length, summary_start = struct.unpack("<BQQ", self._read_at(footer_at, 17))
        if opcode != Opcode.FOOTER or length != 20:
            return False
        if not 8 < summary_start < footer_at:
            return False
        # the head of the file: Header, then the slopewatch Metadata before any chunk
        head = Splitter(self.name)
        offset = 0
        head_done = False  # after the metadata and the scenario attachment
        while not head_done and offset < summary_start:
            head.feed(self._read_at(offset, min(READ_PIECE, summary_start - offset)))
            offset += min(READ_PIECE, summary_start - offset)
            for off, op, rec in head.records():
                if op in (Opcode.CHUNK, Opcode.MESSAGE, Opcode.DATA_END):
                    if d.meta is None:
                        return False  # no metadata first: let the scan report it
                    head_done = True
                    break
                d.consume(off, op, rec)
                if d.meta is not None and d.scenario_attachment is not None:
                    head_done = True
                    break
        refs: list[ChunkRef] = []
        stats = False
        summary = memoryview(self._read_at(summary_start, footer_at - summary_start))
        try:
            for op, body in Cursor(summary).records():
                if d.read_definition(op, body):
                    continue
                if op == Opcode.CHUNK_INDEX:
                    start, end, chunk_at, chunk_len = body.u64(), body.u64(), body.u64(), body.u64()
                    offsets_end = body.pos + body.u32()
                    channels = set()
                    while body.pos < offsets_end:
                        channels.add(body.u16())
                        body.u64()
                    if chunk_at + chunk_len > summary_start:
                        return False
                    refs.append(ChunkRef(chunk_at, chunk_len, start, end,
                                          frozenset(channels) if channels else None))
                elif op == Opcode.STATISTICS:
                    body.u64(), body.u16(), body.u32(), body.u32(), body.u32(), body.u32()
                    body.u64(), body.u64()
                    counts_end = body.pos + body.u32()
                    while body.pos < counts_end:
                        cid = body.u16()
                        self._counts[cid] = body.u64()
                    stats = True
        except ShortRecord:
            return False
        if not stats:
            return False
        self._refs = sorted(refs, key=lambda r: r.offset)
        self.indexed = True
        self.run_end = None
        end_ch = {cid for cid, ch in d.channels.items() if ch.topic == RUN_END_TOPIC}
        for ref in reversed(self._refs):
            if ref.channels is None or ref.channels & end_ch:
                ends = [r for r in self._decode_ref(ref, end_ch) if isinstance(r, RunEnd)]
                if ends:
                    self.run_end = ends[-1]
                    break
        return True

    def _scan(self) -> None:
        """Sequential pass over a file without a usable summary (crashed or cut off)."""
        d = self._decoder = Decoder(self.name)
        self._counts = {}
        splitter = Splitter(self.name)
        refs: list[ChunkRef] = []
        self.run_end = None
        self.indexed = False
        end_topic = RUN_END_TOPIC
        self._file.seek(0)
        while True:
            data = self._file.read(READ_PIECE)
            if not data:
                break
            splitter.feed(data)
            for offset, opcode, body in splitter.records():
                msgs = d.consume(offset, opcode, body)
                if opcode not in (Opcode.CHUNK, Opcode.MESSAGE) or not msgs:
                    continue
                times = [m.log_time for m in msgs]
                refs.append(ChunkRef(offset, 9 + len(body), min(times), max(times),
                                      frozenset(m.channel for m in msgs)))
                for m in msgs:
                    self._counts[m.channel] = self._counts.get(m.channel, 0) + 1
                    if d.channels[m.channel].topic == end_topic:
                        self.run_end = d.decode(m)
        if d.meta is None:
            if splitter.offset == 0 and splitter.pending < 8 and splitter.state == "magic":
                raise LogFormatError(f"{self.name}: empty or cut before the MCAP magic at byte 8 (not a log)")
            raise LogFormatError(f"{self.name}: cut at byte {splitter.offset} before the "
                                 f"{METADATA_NAME!r} metadata (no scenario; nothing to read)")
        self._refs = refs
        splitter.check_end()
        self.trailing = splitter.trailing()
        if self.trailing:
            warnings.warn(LogDamageWarning(self.trailing), stacklevel=4)
        if splitter.state != "done":
            self.truncated_at = splitter.offset
            frames = sum(self._counts.get(cid, 0) for cid, ch in d.channels.items()
                         if ch.topic == FRAME_TOPIC)
            self._cut_message = truncation_message(self.name, frames, splitter.offset, splitter.pending > 0,
                                            "without its summary")

    # --- reading ----------------------------------------------------------------------
    def _messages(self, ref: ChunkRef) -> list[Message]:
        opcode, body = self._record_at(ref.offset, ref.length)
        if opcode not in (Opcode.CHUNK, Opcode.MESSAGE):
            raise LogFormatError(f"{self.name}: the index points at byte {ref.offset}, "
                                 "which holds no chunk (corrupt index)")
        return self._decoder.consume(ref.offset, opcode, body)

    def _decode_ref(self, ref: ChunkRef, channels: set[int] | None = None) -> Iterator[Record]:
        msgs = self._messages(ref)
        frame_ch = getattr(self, "_frame_ch", ())  # (not known yet while the file is opened)
        last_frame_msg = max((n for n, m in enumerate(msgs) if m.channel in frame_ch), default=-1)
        for n, msg in enumerate(msgs):
            if channels is None or msg.channel in channels:
                try:
                    record = self._decoder.decode(msg)
                except MissingReference as exc:  # read out of order (frame_at, a second iterator)
                    self._decoder.last_frame = self._frame_before(ref, exc)
                    record = self._decoder.decode(msg)
                if n == last_frame_msg:  # the decoder now holds this chunk's last frame
                    self._last_frame_chunk = ref.offset
                if record is not None:
                    yield record

    @functools.cached_property
    def _frame_pos(self) -> dict[int, int]:
        return {r.offset: k for k, r in enumerate(self._frame_refs)}

    def _frame_before(self, ref: ChunkRef, missing: MissingReference) -> Frame:
        """The frame a delta frame at the start of chunk ``ref`` follows: decoded forward from
        the last whole (key) frame before it, at most :data:`~sim.log.format.KEY_EVERY` frames,
        or from the frame decoded last when that lies between (frame_at moving forward)."""
        k = self._frame_pos.get(ref.offset, 0)
        held = self._frame_pos.get(self._last_frame_chunk, -1) if self._decoder.last_frame is not None else -1
        first = k - 1
        while first >= 0:
            if first == held:  # continue from the frame the decoder holds
                first += 1
                break
            msgs = [m for m in self._messages(self._frame_refs[first]) if m.channel in self._frame_ch]
            if msgs and frame_follows(msgs[0].data) is None:
                self._decoder.last_frame = None
                break
            first -= 1
        for r in self._frame_refs[max(first, 0):k]:
            for msg in self._messages(r):
                if msg.channel in self._frame_ch:
                    self._decoder.decode(msg)
            self._last_frame_chunk = r.offset
        last = self._decoder.last_frame
        if last is None or last.index != missing.ref:
            raise missing
        return last

    @property
    def finished(self) -> bool:
        return self.run_end is not None

    @property
    def channels(self) -> dict[str, dict[str, Any]]:
        """topic -> {message_encoding, schema_name, schema_encoding, messages}."""
        out: dict[str, dict[str, Any]] = {}
        for cid, ch in sorted(self._decoder.channels.items()):
            entry = out.setdefault(ch.topic, {"message_encoding": ch.message_encoding,
                                              "schema_name": ch.schema_name,
                                              "schema_encoding": ch.schema_encoding, "messages": 0})
            entry["messages"] += self._counts.get(cid, 0)
        return out

    def records(self) -> Iterator[Record]:
        """Every record in write order (one chunk in memory at a time)."""
        for ref in self._refs:
            yield from self._decode_ref(ref)

    def raw_messages(self) -> Iterator[RawMessage]:
        """Every frame and scalar message in write order, undecoded (for byte-exact copies).

        The end-of-run marker is left out (it is :attr:`run_end`), and so are topics this
        version does not know.
        """
        for ref in self._refs:
            for msg in self._messages(ref):
                topic = self._decoder.channels[msg.channel].topic
                if topic == FRAME_TOPIC or (topic in TOPIC_CLASS and topic != RUN_END_TOPIC):
                    yield RawMessage(topic, msg.log_time, msg.data)

    def frames(self) -> Iterator[Frame]:
        """Every frame in order (skips chunks that hold no frame)."""
        for ref in self._frame_refs:
            yield from self._decode_ref(ref, self._frame_ch)  # type: ignore[misc]

    def scalars(self, kind: type) -> list:
        """All records of one scalar kind, e.g. ``log.scalars(ProbeSample)``, in write order."""
        if kind not in SCALAR_CHANNELS:
            names = ", ".join(c.__name__ for c in SCALAR_CHANNELS)
            raise ValueError(f"{kind!r} is not a scalar record type ({names})")
        wanted = {cid for cid, ch in self._decoder.channels.items() if ch.topic == SCALAR_CHANNELS[kind][0]}
        return [r for ref in self._refs if ref.channels is None or ref.channels & wanted
                for r in self._decode_ref(ref, wanted)]

    def _frame_time(self, k: int, last: bool) -> float:
        """``t`` of the first or last frame of frame chunk k, read without decoding the frame
        (a delta frame would need the frames before it)."""
        msgs = [m for m in self._messages(self._frame_refs[k]) if m.channel in self._frame_ch]
        return frame_time(msgs[-1 if last else 0].data, msgs[-1 if last else 0].where)

    @functools.cached_property
    def t_start(self) -> float | None:
        """Time of the first frame, s (None without frames)."""
        return self._frame_time(0, False) if self._frame_refs else None

    @functools.cached_property
    def t_end(self) -> float | None:
        """Time of the last frame, s (None without frames)."""
        return self._frame_time(len(self._frame_refs) - 1, True) if self._frame_refs else None

    def frame_at(self, t: float) -> Frame:
        """The last frame at or before ``t`` (s), found through the chunk index.

        A ``t`` before the first frame gives the first frame.
        """
        if not self._frame_refs:
            raise LookupError(f"{self.name}: the log holds no frames")
        if math.isnan(t):
            raise ValueError("frame_at: t is NaN")
        target = log_time_ns(t) if 0 < t < math.inf else (0 if t <= 0 else math.inf)
        k = max(0, bisect.bisect_right(self._frame_starts, target) - 1)
        while True:
            frames = [f for f in self._decode_ref(self._frame_refs[k], self._frame_ch)]
            before = [f for f in frames if f.t <= t]
            if before:
                return before[-1]  # type: ignore[return-value]
            if k == 0:
                return frames[0]  # type: ignore[return-value]
            k -= 1  # t fell between ns-rounded chunk times: look one chunk back

    def verify(self) -> list[str]:
        """Read every chunk and check its CRC; one line per damaged chunk (empty: all good).

        Reading through the index checks only the chunks a reader asks for; this reads them
        all (the whole file, one chunk at a time).
        """
        problems = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogWarning)
            for ref in self._refs:
                try:
                    self._messages(ref)  # parses the chunk and checks its CRC
                except LogFormatError as exc:
                    problems.append(str(exc))
        return problems

    def info(self) -> dict[str, Any]:
        """Summary for ``slopewatch log info`` (JSON-able); reads every chunk (:meth:`verify`)."""
        return {
            "damaged": self.verify(),
            "unknown_records": self._decoder.unknown_records,
            "trailing": self.trailing,
            "path": self.name,
            "bytes": self._size,
            "frames": self.frame_count,
            "finished": self.finished,
            "status": self.run_end.status if self.run_end else None,
            "run_end": dataclasses.asdict(self.run_end) if self.run_end else None,
            "indexed": self.indexed,
            "truncated_at": self.truncated_at,
            "t_start_s": self.t_start,
            "t_end_s": self.t_end,
            "channels": self.channels,
            "format_version": self.format_version,
            "code_version": self.code_version,
            "scenario": self.scenario,
        }

    def close(self) -> None:
        self._file.close()


def open_log(path: str | os.PathLike) -> LogFile:
    """Open a finished or crashed log (bounded memory: one chunk at a time).

    A file without a usable summary is scanned once; if it was cut off, a
    :class:`LogTruncatedWarning` says how many frames were read and the byte offset of the
    cut. A foreign or corrupt file raises :class:`LogFormatError` (one line: file, offset).
    """
    return LogFile(path)
