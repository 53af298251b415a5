"""Writing logs: :class:`LogWriter` (a run's frame log) and :class:`McapJsonWriter` (generic JSON channels).

Both are context managers over one mcap ``Writer`` that registers each schema and channel once
and writes one message per call; ``finish()``/``close()`` is safe to call twice. A
:class:`LogWriter` ends a chunk after every record and flushes it to the OS, so a live reader
sees each record within a millisecond or so and a killed writer loses nothing it has flushed.
A path target is held under an exclusive ``flock`` while writing: that lock is how a
follower tells a live writer from a dead one.

Examples
--------
>>> import io
>>> from sim.frame import RunEnd
>>> buf = io.BytesIO()
>>> with LogWriter(buf, {"name": "doc"}, "0.1.0") as w:
...     w.finish(RunEnd(t=0.0, frames=0, status="finished"))
>>> buf.getvalue()[:8] == MAGIC
True
"""

from __future__ import annotations

import dataclasses
import errno
import fcntl
import io
import json
import math
import os
import stat
import sys
import time
from typing import IO, Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from ..frame import BondBreak, BondCount, Frame, PlateSample, ProbeSample, Record, RunEnd
from .format import (
    ARROW_ENCODING,
    DEFAULT_FRAME_COMPRESSION,
    FRAME_COMPRESSIONS,
    FRAME_SCHEMA,
    FRAME_SCHEMA_V1,
    FRAME_SCHEMA_V2,
    FRAME_VERSIONS,
    FRAME_SCHEMA_NAME,
    FRAME_TOPIC,
    LOG_FORMAT_VERSION,
    MAGIC,
    METADATA_NAME,
    RUN_END_TOPIC,
    SCALAR_CHANNELS,
    SCENARIO_ATTACHMENT,
    TOPIC_CLASS,
    KEY_EVERY,
    RawMessage,
    can_follow,
    encode_frame,
    json_bytes,
    json_safe,
    json_schema,
    log_time_ns,
    scalar_schema_name,
)

__all__ = ["LogWriter", "McapJsonWriter", "claim_log"]

class _CountingStream:
    """Write-only wrapper that counts bytes so ``tell()`` works on pipes and stdout.

    Deliberately not an ``io.RawIOBase``: mcap's Writer would wrap that in a BufferedWriter
    that it never flushes at ``finish()``.
    """

    def __init__(self, raw: IO[bytes]):
        self._raw = raw
        self._count = 0

    def write(self, data: Any) -> int:
        view = memoryview(data)
        while view.nbytes:  # raw files may write partially
            n = self._raw.write(view)
            if n is None:
                n = 0
            view = view[n:] if n else view
            self._count += n
            if not n:
                time.sleep(0.0005)
        return len(data)

    def tell(self) -> int:
        return self._count

    def flush(self) -> None:
        self._raw.flush()


def _lock(fd: int, name: str) -> None:
    # A follower detects a dead writer by this exclusive lock (SIGKILL releases it). Retry
    # briefly: a follower's own probe takes a shared lock for a microsecond.
    for _ in range(200):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            time.sleep(0.001)
    raise BlockingIOError(errno.EAGAIN, "another process is writing this log", name)


def claim_log(path: str | os.PathLike, empty: bool = True) -> None:
    """Check that no other process writes the log file ``path``; with ``empty``, empty it.

    For ``sim run``, before packing: a log that a live simulator still writes (it holds the
    lock) is refused at once, not after the pile is built, and never lost. With
    ``--monitor`` the file is emptied, so the monitor, started before the run writes its
    first byte, does not attach to an older run's log. Raises ``OSError`` naming the file.
    """
    if not empty and not os.path.exists(path):
        return
    fd = os.open(path, (os.O_WRONLY | os.O_CREAT if empty else os.O_RDONLY) | os.O_CLOEXEC, 0o644)
    try:
        if stat.S_ISREG(os.fstat(fd).st_mode):
            _lock(fd, str(path))
            if empty:
                os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the lock; the run takes it again when it starts writing


class _Target:
    """Opened output: a counting stream, plus what to unlock/close at the end."""

    def __init__(self, target: str | os.PathLike | IO[bytes]):
        self.owned: IO[bytes] | None = None
        self.lock_fd: int | None = None
        if isinstance(target, (str, os.PathLike)) and str(target) == "-":
            raw: IO[bytes] = sys.stdout.buffer
            self.name = "<stdout>"
        elif isinstance(target, (str, os.PathLike)):
            self.name = str(target)
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                _lock(fd, self.name)
                os.ftruncate(fd, 0)  # only after locking: never clobber a live writer's file
            except BaseException:
                os.close(fd)
                raise
            raw = self.owned = io.FileIO(fd, "w", closefd=True)
            self.lock_fd = fd
        else:
            raw = target
            self.name = str(getattr(target, "name", "<stream>"))
        if self.lock_fd is None:
            try:
                fd = raw.fileno()
                if stat.S_ISREG(os.fstat(fd).st_mode):  # e.g. stdout redirected to a file
                    _lock(fd, self.name)
                    self.lock_fd = fd
            except (AttributeError, OSError, io.UnsupportedOperation, ValueError):
                pass
        self.stream = _CountingStream(raw)

    def close(self) -> None:
        self.stream.flush()
        if self.lock_fd is not None:
            try:
                fcntl.flock(self.lock_fd, fcntl.LOCK_UN)
            except OSError:
                pass
            self.lock_fd = None
        if self.owned is not None:
            self.owned.close()
            self.owned = None


class _McapOut:
    """An mcap Writer on a :class:`_Target`; one schema and channel per topic, registered once."""

    def __init__(self, target: str | os.PathLike | IO[bytes], compression: str, flush_each: bool):
        kinds = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
        if compression not in kinds:
            raise ValueError(f"compression must be one of {', '.join(kinds)}, got {compression!r}")
        self.target = _Target(target)
        self.flush_each = flush_each
        # Chunks are closed by flush() after each record when flush_each; otherwise 1 MiB.
        self.writer = Writer(self.target.stream, chunk_size=(1 << 40) if flush_each else (1 << 20),
                             compression=kinds[compression], index_types=IndexType.ALL,
                             enable_crcs=True)
        self.writer.start(profile="", library=f"slopewatch sim.log; {LIBRARY_IDENTIFIER}")
        self.channels: dict[str, int] = {}
        self.sequence: dict[int, int] = {}
        self.done = False

    def channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                message_encoding: str) -> int:
        if topic not in self.channels:
            schema_id = self.writer.register_schema(schema_name, schema_encoding, schema_data)
            ch = self.writer.register_channel(topic, message_encoding, schema_id)
            self.channels[topic] = ch
            self.sequence[ch] = 0
        return self.channels[topic]

    def write(self, channel: int, t: float, data: Any, log_time: int | None = None) -> None:
        if self.done:
            raise ValueError(f"{self.target.name}: log already finished")
        ns = log_time_ns(t) if log_time is None else log_time
        self.writer.add_message(channel, log_time=ns, data=data, publish_time=ns,
                                sequence=self.sequence[channel])
        self.sequence[channel] += 1
        if self.flush_each:
            self.writer.flush()

    def finish(self) -> None:
        if self.done:
            return
        self.done = True
        try:
            self.writer.finish()
        finally:
            self.target.close()


class LogWriter:
    """Writes one run's frame log (used by the simulator).

    Parameters
    ----------
    target : path, ``"-"`` (stdout) or a binary file object
        A path is created/truncated and held under an exclusive ``flock`` until
        :meth:`finish`, so a follower can tell a live writer from a dead one.
    scenario : dict or Scenario
        ``Scenario.to_dict()`` (SI), written first as metadata and as ``scenario.json``.
    code_version : str
        Version of the code that produced the run.
    compression : {"zstd", "lz4", "none"}
        MCAP chunk compression, zstd by default: with version-3 frames it is what makes them
        small (see ``docs/log-format.md`` for the measured trade-off).
    frame_version : {3, 2, 1}
        Log format version: 3 (compact frames, :func:`sim.log.format.encode_frame`), 2 (the
        same with lz4 buffers, as version-2 readers expect) or 1 (float64).
    frame_compression : {"lz4", "zstd", "none"}, optional
        Versions 2 and 3: compression of each frame's buffers inside the message (default lz4
        for 2, none for 3).

    Every ``write_*`` call ends its own chunk and flushes it to the OS, so a reader in
    another process sees the record at once and a SIGKILL loses nothing written. Frames must
    come in non-decreasing ``t``.
    """

    def __init__(self, target: str | os.PathLike | IO[bytes], scenario: dict[str, Any],
                 code_version: str, *, compression: str = "zstd", frame_version: int = 3,
                 frame_compression: str | None = None):
        if frame_version not in FRAME_VERSIONS:
            raise ValueError(f"frame_version must be one of {', '.join(map(str, FRAME_VERSIONS))}, "
                             f"got {frame_version!r}")
        if frame_compression is None:
            frame_compression = DEFAULT_FRAME_COMPRESSION.get(frame_version, "none")
        if frame_compression not in FRAME_COMPRESSIONS:
            raise ValueError(f"frame_compression must be one of {', '.join(FRAME_COMPRESSIONS)}, "
                             f"got {frame_compression!r}")
        self._frame_version, self._frame_compression = frame_version, frame_compression
        if hasattr(scenario, "to_dict"):  # a sim.scenario.Scenario
            scenario = scenario.to_dict()
        scenario_json = json.dumps(json_safe(scenario), sort_keys=True, allow_nan=False)
        self._out = _McapOut(target, compression, flush_each=True)
        w = self._out.writer
        w.add_metadata(METADATA_NAME, {"format_version": LOG_FORMAT_VERSION if frame_version == 3
                                       else str(frame_version),
                                       "code_version": str(code_version),
                                       "scenario": scenario_json})
        # create_time/log_time 0: no wall clock in the log (same records -> same bytes)
        w.add_attachment(create_time=0, log_time=0, name=SCENARIO_ATTACHMENT,
                         media_type="application/json", data=scenario_json.encode())
        self._frame_ch = self._out.channel(FRAME_TOPIC, FRAME_SCHEMA_NAME, ARROW_ENCODING,
                                           (FRAME_SCHEMA_V1 if frame_version == 1 else
                                            FRAME_SCHEMA_V2 if frame_version == 2 else FRAME_SCHEMA)
                                           .serialize().to_pybytes(), ARROW_ENCODING)
        self._scalar_ch = {cls: self._out.channel(topic, scalar_schema_name(cls),
                                                  SchemaEncoding.JSONSchema,
                                                  json_bytes(json_schema(cls)), MessageEncoding.JSON)
                           for cls, (topic, _) in SCALAR_CHANNELS.items()}
        self._out.writer.flush()
        self.frames = 0
        self.t = 0.0  # s, time of the latest record
        self._last_frame_t = -math.inf
        # version 3: the frame written last, which the next one is stored as a difference
        # from, and the frames since the last whole (key) frame
        self._previous: Frame | None = None
        self._since_key = 0

    @property
    def finished(self) -> bool:
        return self._out.done

    def write_frame(self, frame: Frame) -> None:
        """Append one frame (flushed before returning)."""
        if not isinstance(frame, Frame):
            raise TypeError(f"write_frame needs a sim.frame.Frame, got {type(frame).__name__}")
        if not frame.t >= self._last_frame_t:
            raise ValueError(f"frame {frame.index}: t = {frame.t} s is before the previous frame "
                             f"({self._last_frame_t} s); frames must be in time order")
        previous = self._previous if self._since_key < KEY_EVERY - 1 and can_follow(frame, self._previous) else None
        self._out.write(self._frame_ch, frame.t,
                        encode_frame(frame, self._frame_version, self._frame_compression, previous))
        if self._frame_version == 3:
            self._previous, self._since_key = frame, (self._since_key + 1 if previous is not None else 0)
        self._last_frame_t = frame.t
        self.frames += 1
        self.t = max(self.t, frame.t)

    def _write_scalar(self, record: Any, cls: type) -> None:
        if not isinstance(record, cls):
            raise TypeError(f"expected a {cls.__name__}, got {type(record).__name__}")
        self._out.write(self._scalar_ch[cls], record.t, json_bytes(dataclasses.asdict(record)))
        self.t = max(self.t, record.t)

    def write_probe(self, sample: ProbeSample) -> None:
        """Append a probe-E sample to ``/probe_e``."""
        self._write_scalar(sample, ProbeSample)

    def write_plate(self, sample: PlateSample) -> None:
        """Append a plate sample to ``/plate``."""
        self._write_scalar(sample, PlateSample)

    def write_bond_break(self, event: BondBreak) -> None:
        """Append a bond-break event to ``/bond_breaks``."""
        self._write_scalar(event, BondBreak)

    def write_bond_count(self, count: BondCount) -> None:
        """Append a bond tally to ``/bonds``."""
        self._write_scalar(count, BondCount)

    def write_record(self, record: Record) -> None:
        """Append any record (dispatch on its type); a RunEnd finishes the log."""
        if isinstance(record, Frame):
            self.write_frame(record)
        elif isinstance(record, RunEnd):
            self.finish(record)
        else:
            self._write_scalar(record, type(record))

    def write_raw(self, message: RawMessage) -> None:
        """Append a message read from another log (:meth:`LogFile.raw_messages`) byte for byte.

        Frames and scalar records only; the end-of-run marker goes through :meth:`finish`.
        """
        if message.topic == FRAME_TOPIC:
            channel = self._frame_ch
        elif message.topic in TOPIC_CLASS and message.topic != RUN_END_TOPIC:
            channel = self._scalar_ch[TOPIC_CLASS[message.topic]]
        else:
            raise ValueError(f"write_raw: cannot copy a message on {message.topic!r}")
        self._out.write(channel, 0.0, message.data, log_time=message.log_time)
        if message.topic == FRAME_TOPIC:
            self.frames += 1
            self._previous = None  # a frame written after a copied one starts whole

    def finish(self, run_end: RunEnd | None = None) -> None:
        """Write the end-of-run marker and the summary (index); safe to call twice.

        Without ``run_end``, a ``RunEnd(status="finished")`` at the latest time is written.
        """
        if self._out.done:
            return
        if run_end is None:
            run_end = RunEnd(t=self.t, frames=self.frames, status="finished")
        try:
            self._write_scalar(run_end, RunEnd)
        finally:
            self._out.finish()

    def close(self) -> None:
        """Same as :meth:`finish` with no argument."""
        self.finish()

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> bool:
        if exc is None:
            self.finish()
        elif not self._out.done:
            try:
                self.finish(RunEnd(t=self.t, frames=self.frames, status="error",
                                   message=str(exc) or type(exc).__name__))
            except Exception:  # e.g. a broken pipe: keep the original exception
                self._out.done = True
                self._out.target.close()
        return False


class McapJsonWriter:
    """A generic MCAP writer of JSON channels (the monitor's ``--mcap-out``).

    Parameters
    ----------
    path : path, ``"-"`` or a binary file object
    metadata : dict of str, optional
        Written as a Metadata record named ``"slopewatch"`` before any message.

    Each ``write(topic, t, payload, schema)`` registers the jsonschema ``schema`` and the
    channel the first time ``topic`` appears; ``t`` (s) becomes log/publish time in ns. NaN
    and inf are stored as null. Chunks of 1 MiB, flushed on :meth:`flush` and at close.
    """

    def __init__(self, path: str | os.PathLike | IO[bytes], metadata: dict[str, str] | None = None):
        self._out = _McapOut(path, "none", flush_each=False)
        if metadata:
            self._out.writer.add_metadata(METADATA_NAME, {str(k): str(v) for k, v in metadata.items()})

    def write(self, topic: str, t: float, payload: dict[str, Any], schema: dict[str, Any]) -> None:
        ch = self._out.channel(topic, str(schema.get("title", topic)), SchemaEncoding.JSONSchema,
                               json_bytes(schema), MessageEncoding.JSON)
        self._out.write(ch, t, json_bytes(payload))

    def flush(self) -> None:
        self._out.writer.flush()

    def close(self) -> None:
        self._out.finish()

    def __enter__(self) -> "McapJsonWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


