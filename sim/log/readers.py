"""Reading logs: the reader protocol, and the sequential readers with their one record loop.

Every reader is a context manager with the same face (:class:`LogReader`): ``records()``
(and iteration) gives the records in write order, ``scenario``/``code_version``/
``format_version`` come from the log's metadata, ``finished`` says whether the end-of-run
marker was read, and ``close()`` releases the file.

* :func:`~sim.log.logfile.open_log` -- a finished file through its summary (chunk index: seek by time, one
  chunk in memory at a time), or a crashed/cut-off file by one sequential scan (reads up to
  the last complete record and warns with :class:`LogTruncatedWarning`);
* :func:`follow_log` -- a file still being written: each complete record once, as it lands;
* :func:`read_stream` -- a pipe or stdin;
* :func:`~sim.log.source.open_records` -- any of the three from a command-line source (``"-"``, a path,
  ``follow=True``) with the scenario, as the monitor and the demo need them.

The follower and the stream share one record loop (:class:`SequentialReader`): byte pieces
in, complete records out; they differ only in where the pieces come from and what the end
of the bytes means.

Examples
--------
>>> import io
>>> from sim.frame import RunEnd
>>> from sim.log import LogWriter
>>> buf = io.BytesIO()
>>> with LogWriter(buf, {"name": "doc"}, "0.1.0") as w:
...     w.finish(RunEnd(t=0.0, frames=0, status="finished"))
>>> _ = buf.seek(0)
>>> with read_stream(buf) as reader:
...     [type(r).__name__ for r in reader], reader.finished, reader.scenario
(['RunEnd'], True, {'name': 'doc'})
"""

from __future__ import annotations

import fcntl
import itertools
import json
import os
import stat
import time
import warnings
from pathlib import Path
from typing import IO, Any, Iterator, Protocol, runtime_checkable

from ..frame import Frame, Record, RunEnd
from .format import (
    READABLE_LOG_FORMATS,
    READ_PIECE,
    SCENARIO_ATTACHMENT,
    LogDamageWarning,
    LogFormatError,
    LogTruncatedWarning,
    MissingReference,
)
from .parser import Decoder, Splitter

__all__ = ["LogFollower", "LogReader", "LogStream", "follow_log", "read_stream"]


@runtime_checkable
class LogReader(Protocol):
    """What every reader offers.

    ``scenario`` (``Scenario.to_dict()`` form, SI), ``code_version`` and ``format_version``
    are known at once for a :class:`~sim.log.LogFile` and once the first record is out for a follower
    or a stream (None before). ``frame_count`` is the frames read so far (a ``LogFile``: all of them).
    """

    name: str
    scenario: dict[str, Any]
    code_version: str
    format_version: str
    frame_count: int

    @property
    def finished(self) -> bool: ...
    def records(self) -> Iterator[Record]: ...
    def __iter__(self) -> Iterator[Record]: ...
    def close(self) -> None: ...
    def __enter__(self) -> "LogReader": ...
    def __exit__(self, *exc: Any) -> None: ...


class ReaderBase:
    """The shared part of every reader: metadata as attributes, iteration, context manager."""

    name: str

    def _set_meta(self, meta: dict[str, str], attachment: bytes | None = None) -> None:
        version = meta.get("format_version", "")
        if version.split(".")[0] not in READABLE_LOG_FORMATS:
            raise LogFormatError(f"{self.name}: log format version {version!r} is not supported "
                                 f"(this reader knows {', '.join(READABLE_LOG_FORMATS)})")
        try:
            scenario = json.loads(meta.get("scenario", ""))
        except json.JSONDecodeError:
            raise LogFormatError(f"{self.name}: the scenario in the metadata is not valid JSON") from None
        if attachment is not None:
            # the metadata record has no CRC; the attachment has one: they must agree
            try:
                attached = json.loads(attachment)
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise LogFormatError(f"{self.name}: the {SCENARIO_ATTACHMENT} attachment is not valid JSON") from None
            if attached != scenario:
                raise LogFormatError(f"{self.name}: the scenario in the metadata differs from the CRC-checked "
                                     f"{SCENARIO_ATTACHMENT} attachment (corrupt metadata)")
        self.scenario: dict[str, Any] = scenario
        self.code_version: str = meta.get("code_version", "")
        self.format_version: str = version

    def records(self) -> Iterator[Record]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Record]:
        return self.records()

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def open_regular_file(path: str | os.PathLike, name: str) -> int:
    """A read-only file descriptor of the log file ``path`` (``name`` in messages).

    A FIFO, socket or device is refused with a one-line :class:`LogFormatError`. The open is
    non-blocking, so that a FIFO's open does not wait for a writer for ever (the flag changes
    nothing for a regular file's reads); ``FileNotFoundError`` passes through.
    """
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NONBLOCK)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise LogFormatError(f"{name}: not a regular file (read a pipe or stdin as -)")
    return fd


def truncation_message(name: str, frames: int, cut: int, partial: bool, unfinished: str) -> str:
    where = f"cut inside a record at byte {cut}" if partial else f"ends at byte {cut} {unfinished}"
    return f"{name}: log {where}; read {frames} complete frame(s)"


# --- sequential readers: the one record loop --------------------------------------------------


class SequentialReader(ReaderBase):
    """Byte pieces in, complete records out, in write order, until the end-of-run marker.

    Subclasses give :meth:`_pieces` (where the bytes come from) and :meth:`_at_end` (what
    running out of bytes means). Iterating the reader itself continues where it stopped, so
    ``next(reader)`` and a later ``for record in reader`` see each record once.
    """

    def __init__(self, name: str):
        self.name = name
        self.frame_count = 0
        self.finished = False
        # None until the metadata has been read (before the first record is out)
        self.scenario: dict[str, Any] | None = None
        self.code_version: str | None = None
        self.format_version: str | None = None
        self._splitter, self._decoder = Splitter(name), Decoder(name)
        self._ahead: list[Record] = []  # at most one record, taken by peek()
        self._iter = self._loop()

    def _pieces(self) -> Iterator[bytes]:
        raise NotImplementedError

    def _at_end(self) -> None:
        """The pieces ran out before the end-of-run marker."""
        raise NotImplementedError

    def _after_end(self) -> None:
        """Called once the end-of-run marker is out."""

    def _cut_message(self, unfinished: str) -> str:
        s = self._splitter
        return truncation_message(self.name, self.frame_count, s.offset, s.pending > 0, unfinished)

    def _loop(self) -> Iterator[Record]:
        splitter, decoder = self._splitter, self._decoder
        gap = False  # inside a run of delta frames whose reference was lost
        for data in self._pieces():
            splitter.feed(data)
            for offset, opcode, body in splitter.records():
                for msg in decoder.consume(offset, opcode, body):
                    if self.scenario is None:
                        self._set_meta(decoder.meta or {}, decoder.scenario_attachment)
                    try:
                        record = decoder.decode(msg)
                    except MissingReference as exc:  # the frame it follows was lost (damage)
                        if not gap:
                            warnings.warn(LogDamageWarning(f"{exc}; frames skipped up to the next "
                                                           "whole frame"), stacklevel=3)
                        gap = True
                        continue
                    if record is None:
                        continue
                    if isinstance(record, Frame):
                        self.frame_count += 1
                        gap = False
                    yield record
                    if isinstance(record, RunEnd):
                        self.finished = True
                        self._after_end()
                        return
            if decoder.data_end or splitter.state == "done":
                warnings.warn(LogTruncatedWarning(
                    f"{self.name}: log ended without an end-of-run marker; read "
                    f"{self.frame_count} frame(s)"), stacklevel=3)
                return
            self._after_piece()
        self._at_end()

    def _after_piece(self) -> None:
        """Called after the records of each piece are out (and the log goes on)."""

    def peek(self) -> Record | None:
        """The next record without taking it (None at the end); learns the metadata."""
        if not self._ahead:
            self._ahead.extend(itertools.islice(self._iter, 1))
        return self._ahead[0] if self._ahead else None

    def records(self) -> Iterator[Record]:
        return self

    def __iter__(self) -> Iterator[Record]:
        return self

    def __next__(self) -> Record:
        if self._ahead:
            return self._ahead.pop()
        return next(self._iter)

    def close(self) -> None:
        self._iter.close()


class LogFollower(SequentialReader):
    """The records of a log still being written (see :func:`follow_log`)."""

    def __init__(self, path: str | os.PathLike, poll_interval: float, stall_timeout: float | None,
                 wait_timeout: float | None):
        if poll_interval <= 0:
            raise ValueError(f"poll_interval must be > 0, got {poll_interval}")
        self.path = Path(path)
        self.poll_interval = poll_interval
        self.stall_timeout = stall_timeout
        # a stall timeout also bounds the wait for a file that never appears or stays empty
        self.wait_timeout = stall_timeout if wait_timeout is None else wait_timeout
        #: times a read ended inside a record (the follower then waited for the rest)
        self.partial_reads = 0
        self._stopped = ""  # why the pieces ended early: "gone" or "stalled"
        super().__init__(str(self.path))

    def _open(self) -> int:
        start = time.monotonic()
        while True:
            try:
                return open_regular_file(self.path, self.name)
            except FileNotFoundError:
                if self.wait_timeout is not None and time.monotonic() - start > self.wait_timeout:
                    raise FileNotFoundError(f"{self.path}: no such log after waiting "
                                            f"{self.wait_timeout:g} s") from None
                time.sleep(self.poll_interval)

    @staticmethod
    def _writer_alive(fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False

    def _pieces(self) -> Iterator[bytes]:
        fd = self._open()
        opened = last_growth = time.monotonic()
        read_to = 0  # bytes read from the file so far
        try:
            while True:
                size = os.fstat(fd).st_size
                if size < read_to:
                    raise LogFormatError(f"{self.name}: the file shrank from {read_to} to {size} bytes "
                                         "(a new writer truncated it)")
                if size > read_to:
                    data = os.pread(fd, min(size - read_to, READ_PIECE), read_to)
                    read_to += len(data)
                    last_growth = time.monotonic()
                    yield data
                    continue
                now = time.monotonic()
                if not self._writer_alive(fd):
                    if size == 0 and (self.wait_timeout is None or now - opened < self.wait_timeout):
                        time.sleep(self.poll_interval)  # created but not locked yet: wait
                        continue
                    if os.fstat(fd).st_size > read_to:
                        continue  # the writer's last bytes landed after our fstat
                    if size == 0:
                        raise LogFormatError(f"{self.name}: empty file and no writer after "
                                             f"{self.wait_timeout:g} s (not a log)")
                    self._stopped = "gone"
                    return
                if self.stall_timeout is not None and now - last_growth > self.stall_timeout:
                    self._stopped = "stalled"
                    return
                idle = now - last_growth > FOLLOW_IDLE_AFTER
                time.sleep(max(self.poll_interval, FOLLOW_IDLE_POLL) if idle else self.poll_interval)
        finally:
            os.close(fd)

    def _after_piece(self) -> None:
        if self._splitter.pending:
            self.partial_reads += 1

    def _at_end(self) -> None:
        if self._stopped == "stalled":
            message = (f"{self.name}: no new data for {self.stall_timeout:g} s; stopped after "
                       f"{self.frame_count} frame(s) at byte {self._splitter.offset}")
        else:
            self._splitter.check_end()
            message = self._cut_message("without its summary") + " (the writer is gone)"
        warnings.warn(LogTruncatedWarning(message), stacklevel=4)


#: how long a follower sleeps between looks at a file that has not grown, s: 0.5 ms adds at most
#: that (a quarter on average) to a record's latency, for a few 10-us system calls per look
FOLLOW_POLL = 0.0005
#: after this long without growth (the simulator packing, say) the follower looks every 2 ms
FOLLOW_IDLE_AFTER, FOLLOW_IDLE_POLL = 1.0, 0.002


def follow_log(path: str | os.PathLike, poll_interval: float = FOLLOW_POLL,
               stall_timeout: float | None = None, wait_timeout: float | None = None) -> LogFollower:
    """Follow a log as it is written: each complete record once, in write order, as it lands.

    Parameters
    ----------
    path : path of the log
    poll_interval : float, s
        Sleep between looks at the file when no new bytes have come (after
        :data:`FOLLOW_IDLE_AFTER` s without any, at least :data:`FOLLOW_IDLE_POLL`).
    stall_timeout : float, s, optional
        Give up (with :class:`LogTruncatedWarning`) when the file has not grown for this long,
        even though its writer still holds the lock.
    wait_timeout : float, s, optional
        How long to wait for the file to appear (and for its writer to start);
        ``FileNotFoundError`` after that. None waits for ever.

    Stops after the end-of-run marker (:class:`~sim.frame.RunEnd`). When the writer is gone
    (it holds an ``flock`` on the file while writing; SIGKILL releases it) and no more bytes
    come, stops with a :class:`LogTruncatedWarning` saying how many frames were read and
    where the file was cut. Raises :class:`LogFormatError` for a foreign or corrupt file.
    """
    return LogFollower(path, poll_interval, stall_timeout, wait_timeout)


class LogStream(SequentialReader):
    """The records of a pipe or stdin (see :func:`read_stream`)."""

    def __init__(self, stream: IO[bytes]):
        self.stream = stream
        self._read = getattr(stream, "read1", stream.read)
        super().__init__(str(getattr(stream, "name", "<stream>")))

    def _pieces(self) -> Iterator[bytes]:
        while data := self._read(READ_PIECE):
            yield data

    def _after_end(self) -> None:
        # Drain the summary so a writer on the other end of a pipe can finish.
        while self._read(READ_PIECE):
            pass

    def _at_end(self) -> None:
        if self._splitter.offset == 0 and self._splitter.pending < 8:
            raise LogFormatError(f"{self.name}: empty stream (not a log)")
        self._splitter.check_end()
        warnings.warn(LogTruncatedWarning(self._cut_message("without an end-of-run marker")),
                      stacklevel=4)

    def close(self) -> None:
        """Stop reading (the stream itself belongs to the caller and stays open)."""
        super().close()


def read_stream(binary_file: IO[bytes]) -> LogStream:
    """Read a log from a pipe or stdin: records in write order, until RunEnd or EOF.

    At EOF without a RunEnd, warns with :class:`LogTruncatedWarning`. The reader has
    ``scenario``/``code_version``/``format_version`` once the first record is out.
    """
    return LogStream(binary_file)
