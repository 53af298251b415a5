"""The frame log: a standard MCAP file through which the simulator publishes its run.

The log is the contract between ``sim`` (which writes it), ``monitor`` and ``replay`` (which
read it). It is a plain MCAP file (https://mcap.dev) that stock MCAP tools can open; its
layout is described in ``docs/log-format.md``. In short:

* a Header, then a Metadata record ``"slopewatch"`` (``format_version``, ``code_version``,
  ``scenario`` as JSON) and an Attachment ``scenario.json``, written before any message;
* channel ``/frames``: one message per frame, an Arrow IPC stream holding one row whose list
  columns are the particle and contact arrays of :mod:`sim.frame`;
* JSON channels with jsonschema schemas: ``/probe_e``, ``/plate``, ``/bond_breaks``,
  ``/bonds`` and the end-of-run marker ``/run_end``;
* ``log_time`` = ``publish_time`` = simulated time in integer ns (0 for t < 0); no wall clock
  anywhere, so the same records give the same bytes;
* one chunk per record, flushed at once: a live reader sees each record within a
  millisecond or so, and a killed writer loses nothing it has flushed.

Three ways to read:

* :func:`open_log` -- a finished file through its summary (chunk index: seek by time, one
  chunk in memory at a time) or a crashed/cut-off file by one sequential scan (reads up to
  the last complete record and warns with :class:`LogTruncatedWarning`);
* :func:`follow_log` -- a file still being written: each complete record once, as it lands;
* :func:`read_stream` -- a pipe or stdin.

The stock mcap readers cannot follow a growing file or resume at a partial record, so the
sequential modes use the small incremental record parser below (:class:`_Splitter`), which
never trusts a length field beyond a sane maximum or the bytes that are there.

This is the only module of slopewatch that imports ``mcap``; it never imports numba.

Examples
--------
>>> import io, numpy as np
>>> from sim.frame import Contacts, Frame, Particles, RunEnd
>>> p = Particles.from_arrays(id=[0, 1], x=[0.0, 0.003], y=[0.0, 0.0], vx=[0, 0], vy=[0, 0],
...                           omega=[0, 0], radius=[0.0015, 0.0015])
>>> c = Contacts.from_arrays(i=[0], j=[1], fn=[2.0], fn_contact=[2.0], fn_bond=[0.0],
...                          ft=[0.1], bonded=[1])
>>> buf = io.BytesIO()
>>> with LogWriter(buf, {"name": "doc"}, "0.1.0") as w:
...     w.write_frame(Frame(0, 0.0, p, c))
...     w.finish(RunEnd(t=0.0, frames=1, status="finished"))
>>> _ = buf.seek(0)
>>> [type(r).__name__ for r in read_stream(buf)]
['Frame', 'RunEnd']
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import errno
import fcntl
import functools
import io
import json
import math
import os
import stat
import struct
import sys
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Callable, Iterable, Iterator

import numpy as np
import pyarrow as pa
from mcap.opcode import Opcode
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer
from mcap.well_known import MessageEncoding, SchemaEncoding

from . import LOG_FORMAT_VERSION
from .outputs import atomic_output, refuse_overwriting_inputs
from .frame import (
    CONTACT_FIELDS,
    PARTICLE_FIELDS,
    BondBreak,
    BondCount,
    Contacts,
    Frame,
    Particles,
    PlateSample,
    ProbeSample,
    Record,
    RunEnd,
)

__all__ = [
    "LogFile",
    "LogFollower",
    "LogFormatError",
    "LogStream",
    "LogTruncatedWarning",
    "LogWarning",
    "LogDamageWarning",
    "LogWriter",
    "McapJsonWriter",
    "claim_log",
    "export_parquet",
    "follow_log",
    "open_log",
    "read_stream",
    "recover_log",
]

MAGIC = b"\x89MCAP0\r\n"
METADATA_NAME = "slopewatch"
SCENARIO_ATTACHMENT = "scenario.json"
FRAME_TOPIC = "/frames"
#: schema/message encoding of /frames: each message is a complete Arrow IPC stream
#: (schema + one record batch); the Schema record's data is the serialized Arrow schema.
ARROW_ENCODING = "arrow"
FRAME_SCHEMA_NAME = "slopewatch.Frame"
#: no record of ours comes near this; a larger length field means a corrupt file
MAX_RECORD_BYTES = 1 << 30
_READ_PIECE = 1 << 20

_OPCODES = {int(op) for op in Opcode}


class LogFormatError(ValueError):
    """A file is not a slopewatch log, or is corrupt; the message names the file and offset."""


class LogWarning(UserWarning):
    """Something in a readable log needs the user's attention (one line: file, offset)."""


class LogTruncatedWarning(LogWarning):
    """A log ends early (crashed or cut-off writer); says how many frames were read and where."""


class LogDamageWarning(LogWarning):
    """A log holds records it should not (an unknown record, bytes after its end): skipped."""


# --- scalar channels: topic, record class, field descriptions (units) for the jsonschema ---

_SCALARS: dict[type, tuple[str, dict[str, str]]] = {
    ProbeSample: ("/probe_e", {
        "t": "simulated time, s",
        "vx": "mean x velocity of the particles near point E, m/s",
        "vy": "mean y velocity of the particles near point E, m/s",
        "n": "number of particles averaged",
    }),
    PlateSample: ("/plate", {
        "t": "simulated time, s",
        "x": "x of the plate centre, m",
        "y": "y of the plate bottom, m",
        "fx": "x force of the soil on the plate, N",
        "fy": "y force of the soil on the plate, N (> 0 pushes the plate up)",
    }),
    BondBreak: ("/bond_breaks", {
        "t": "simulated time of the break, s",
        "i": "particle id (i < j)",
        "j": "particle id",
        "mode": "failure mode: tension or shear",
        "x": "x of the bond centre, m",
        "y": "y of the bond centre, m",
    }),
    BondCount: ("/bonds", {
        "t": "simulated time, s",
        "intact": "intact bonds",
        "broken_tension": "bonds broken in tension so far",
        "broken_shear": "bonds broken in shear so far",
    }),
    RunEnd: ("/run_end", {
        "t": "simulated time at the end of the run, s",
        "frames": "frames written",
        "status": "finished or error",
        "message": "why the run ended early (empty when finished)",
    }),
}
_TOPIC_CLASS = {topic: cls for cls, (topic, _) in _SCALARS.items()}
TOPICS = (FRAME_TOPIC, *(topic for topic, _ in _SCALARS.values()))
_JSON_TYPES = {"float": "number", "int": "integer", "str": "string"}
_CASTS: dict[str, Callable[[Any], Any]] = {"float": float, "int": int, "str": str}


def _json_schema(cls: type) -> dict[str, Any]:
    """jsonschema of a scalar record class (floats may be null: NaN/inf are stored as null)."""
    _, docs = _SCALARS[cls]
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = _JSON_TYPES[str(f.type)]
        prop: dict[str, Any] = {"type": [kind, "null"] if kind == "number" else kind,
                                "description": docs[f.name]}
        if cls is BondBreak and f.name == "mode":
            prop["enum"] = ["tension", "shear"]
        props[f.name] = prop
    return {"title": f"slopewatch.{cls.__name__}", "type": "object", "properties": props,
            "required": [f.name for f in dataclasses.fields(cls)]}


def _json_safe(value: Any) -> Any:
    # JSON has no NaN/inf (Foxglove rejects them): store them as null.
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _json_bytes(payload: Any) -> bytes:
    return json.dumps(_json_safe(payload), separators=(",", ":"), allow_nan=False).encode()


def _decode_scalar(cls: type, data: bytes | memoryview, where: str) -> Record:
    try:
        obj = json.loads(bytes(data))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogFormatError(f"{where}: invalid JSON ({exc.msg if hasattr(exc, 'msg') else exc})") from None
    if not isinstance(obj, dict):
        raise LogFormatError(f"{where}: JSON message is not an object")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in obj:
            if f.default is not dataclasses.MISSING:
                continue
            raise LogFormatError(f"{where}: {_SCALARS[cls][0]} message lacks field {f.name!r}")
        value = obj[f.name]
        kind = str(f.type)
        try:
            kwargs[f.name] = math.nan if (value is None and kind == "float") else _CASTS[kind](value)
        except (TypeError, ValueError):
            raise LogFormatError(f"{where}: {_SCALARS[cls][0]} field {f.name!r} = {value!r} "
                                 f"is not a {kind}") from None
    return cls(**kwargs)


# --- frames as Arrow IPC ----------------------------------------------------------------

_P_COLS = {f"p_{k}": (k, dt) for k, dt in PARTICLE_FIELDS.items()}
_C_COLS = {f"c_{k}": (k, dt) for k, dt in CONTACT_FIELDS.items()}
_RESERVED = {"index", "t", *_P_COLS, *_C_COLS}


def _frame_schema() -> pa.Schema:
    fields = [pa.field("index", pa.int64(), nullable=False), pa.field("t", pa.float64(), nullable=False)]
    for cols in (_P_COLS, _C_COLS):
        for name, (_, dt) in cols.items():
            fields.append(pa.field(name, pa.list_(pa.from_numpy_dtype(dt)), nullable=False))
    return pa.schema(fields)


_BASE_SCHEMA = _frame_schema()


def _list_column(values: np.ndarray) -> pa.ListArray:
    offsets = pa.array([0, values.shape[0]], pa.int32())
    return pa.ListArray.from_arrays(offsets, pa.array(values))


def _encode_frame(frame: Frame) -> pa.Buffer:
    """One Frame -> an Arrow IPC stream with one row (see the module docstring)."""
    arrays = [pa.array([int(frame.index)], pa.int64()), pa.array([float(frame.t)], pa.float64())]
    arrays += [_list_column(getattr(frame.particles, k)) for k, _ in _P_COLS.values()]
    arrays += [_list_column(getattr(frame.contacts, k)) for k, _ in _C_COLS.values()]
    schema = _BASE_SCHEMA
    for name, value in frame.extra.items():
        if name in _RESERVED:
            raise ValueError(f"frame.extra: {name!r} is a reserved column name")
        value = np.ascontiguousarray(value)
        if value.ndim != 1:
            raise ValueError(f"frame.extra[{name!r}] must be a 1-D array, got shape {value.shape}")
        column = _list_column(value)
        arrays.append(column)
        schema = schema.append(pa.field(name, column.type, nullable=False))
    batch = pa.RecordBatch.from_arrays(arrays, schema=schema)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, schema) as ipc:
        ipc.write_batch(batch)
    return sink.getvalue()


def _column_numpy(column: pa.Array) -> np.ndarray:
    if pa.types.is_list(column.type) or pa.types.is_large_list(column.type):
        # the values of the (one) row; reading the offsets ourselves is 5x cheaper than flatten()
        width = np.int32 if pa.types.is_list(column.type) else np.int64
        offsets = np.frombuffer(column.buffers()[1], width)
        start, stop = int(offsets[column.offset]), int(offsets[column.offset + len(column)])
        column = column.values.slice(start, stop - start)
    try:
        return column.to_numpy(zero_copy_only=True)
    except pa.ArrowInvalid:  # nulls or a type numpy cannot view (e.g. bool): copy
        return column.to_numpy(zero_copy_only=False)


def _decode_frame(data: bytes | memoryview, where: str) -> Frame:
    """Arrow IPC message -> Frame; arrays are read-only zero-copy views where possible."""
    view = memoryview(data)
    if np.frombuffer(view, np.uint8, count=min(1, len(view))).ctypes.data % 8:
        view = memoryview(bytes(view))  # Arrow buffers must be 8-byte aligned to view them
    try:
        batch = pa.ipc.open_stream(pa.py_buffer(view)).read_next_batch()
        if batch.num_rows != 1:
            raise LogFormatError(f"{where}: frame message has {batch.num_rows} rows, expected 1")
        names = batch.schema.names
        missing = [n for n in ("index", "t", *_P_COLS, *_C_COLS) if n not in names]
        if missing:
            raise LogFormatError(f"{where}: frame message lacks column(s) {', '.join(missing)}")
        columns = {n: batch.column(k) for k, n in enumerate(names)}
        particles = {field: _column_numpy(columns[n]) for n, (field, _) in _P_COLS.items()}
        contacts = {field: _column_numpy(columns[n]) for n, (field, _) in _C_COLS.items()}
        extra = {n: _column_numpy(c) for n, c in columns.items() if n not in _RESERVED}
        return Frame(index=int(columns["index"][0].as_py()), t=float(columns["t"][0].as_py()),
                     particles=Particles.from_arrays(**particles),
                     contacts=Contacts.from_arrays(**contacts), extra=extra).check()
    except (pa.ArrowException, ValueError, TypeError) as exc:
        if isinstance(exc, LogFormatError):
            raise
        raise LogFormatError(f"{where}: bad frame message ({str(exc).splitlines()[0]})") from None


# --- writing ----------------------------------------------------------------------------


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
        ns = _ns(t) if log_time is None else log_time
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


def _ns(t: float) -> int:
    """Simulated time -> MCAP log_time (uint64 ns); t < 0 (settling) clamps to 0."""
    if not math.isfinite(t):
        raise ValueError(f"record time must be finite, got {t!r}")
    return max(0, round(t * 1e9))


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
    compression : {"none", "lz4", "zstd"}
        Chunk compression (see ``docs/log-format.md`` for the measured trade-off).

    Every ``write_*`` call ends its own chunk and flushes it to the OS, so a reader in
    another process sees the record at once and a SIGKILL loses nothing written. Frames must
    come in non-decreasing ``t``.
    """

    def __init__(self, target: str | os.PathLike | IO[bytes], scenario: dict[str, Any],
                 code_version: str, *, compression: str = "none"):
        if hasattr(scenario, "to_dict"):  # a sim.scenario.Scenario
            scenario = scenario.to_dict()
        scenario_json = json.dumps(_json_safe(scenario), sort_keys=True, allow_nan=False)
        self._out = _McapOut(target, compression, flush_each=True)
        w = self._out.writer
        w.add_metadata(METADATA_NAME, {"format_version": LOG_FORMAT_VERSION,
                                       "code_version": str(code_version),
                                       "scenario": scenario_json})
        # create_time/log_time 0: no wall clock in the log (same records -> same bytes)
        w.add_attachment(create_time=0, log_time=0, name=SCENARIO_ATTACHMENT,
                         media_type="application/json", data=scenario_json.encode())
        self._frame_ch = self._out.channel(FRAME_TOPIC, FRAME_SCHEMA_NAME, ARROW_ENCODING,
                                           _BASE_SCHEMA.serialize().to_pybytes(), ARROW_ENCODING)
        self._scalar_ch = {cls: self._out.channel(topic, f"slopewatch.{cls.__name__}",
                                                  SchemaEncoding.JSONSchema,
                                                  _json_bytes(_json_schema(cls)), MessageEncoding.JSON)
                           for cls, (topic, _) in _SCALARS.items()}
        self._out.writer.flush()
        self.frames = 0
        self.t = 0.0  # s, time of the latest record
        self._last_frame_t = -math.inf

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
        self._out.write(self._frame_ch, frame.t, _encode_frame(frame))
        self._last_frame_t = frame.t
        self.frames += 1
        self.t = max(self.t, frame.t)

    def _write_scalar(self, record: Any, cls: type) -> None:
        if not isinstance(record, cls):
            raise TypeError(f"expected a {cls.__name__}, got {type(record).__name__}")
        self._out.write(self._scalar_ch[cls], record.t, _json_bytes(dataclasses.asdict(record)))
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

    def _write_raw(self, topic: str, log_time: int, data: bytes | memoryview) -> None:
        # Recovery copies messages byte for byte instead of decoding and re-encoding them.
        channel = self._frame_ch if topic == FRAME_TOPIC else self._scalar_ch[_TOPIC_CLASS[topic]]
        self._out.write(channel, 0.0, data, log_time=log_time)
        if topic == FRAME_TOPIC:
            self.frames += 1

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
                               _json_bytes(schema), MessageEncoding.JSON)
        self._out.write(ch, t, _json_bytes(payload))

    def flush(self) -> None:
        self._out.writer.flush()

    def close(self) -> None:
        self._out.finish()

    def __enter__(self) -> "McapJsonWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# --- record parsing (shared by the follow, stream and crashed-file modes) ------------------


class _Short(Exception):
    """A record body is shorter than its fields say."""


class _Cursor:
    """Bounds-checked little-endian reader over one record body."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: memoryview, pos: int = 0, end: int | None = None):
        self.buf, self.pos = buf, pos
        self.end = len(buf) if end is None else end

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > self.end:
            raise _Short
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def _unpack(self, fmt: str, n: int) -> int:
        if self.pos + n > self.end:
            raise _Short
        (value,) = struct.unpack_from(fmt, self.buf, self.pos)
        self.pos += n
        return value

    def u16(self) -> int:
        return self._unpack("<H", 2)

    def u32(self) -> int:
        return self._unpack("<I", 4)

    def u64(self) -> int:
        return self._unpack("<Q", 8)

    def records(self) -> Iterator[tuple[int, "_Cursor"]]:
        """(opcode, body) of each record from here to the end; _Short at a cut-off record."""
        while self.pos < self.end:
            op = self.take(1)[0]
            body = _Cursor(self.buf, self.pos + 8, self.pos + 8 + self.u64())
            if body.end > self.end:
                raise _Short
            self.pos = body.end
            yield op, body

    def string(self) -> str:
        try:
            return str(self.take(self.u32()), "utf-8")
        except UnicodeDecodeError:
            raise _Short from None

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        if end > self.end:
            raise _Short
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out


@dataclass(frozen=True)
class _Channel:
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str


@dataclass(frozen=True)
class _Message:
    channel: int
    log_time: int
    data: memoryview
    where: str  # "file: chunk at byte N" for error messages


@dataclass(frozen=True)
class _ChunkRef:
    """Where one chunk (or an unchunked message) is, and what it holds."""

    offset: int
    length: int
    start_ns: int
    end_ns: int
    channels: frozenset[int] | None  # None = unknown (no message index)


class _Splitter:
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


def _decompress(compression: str, data: memoryview, size: int, where: str) -> memoryview:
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
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise LogFormatError(f"{where}: corrupt zstd chunk ({exc})") from None
    else:
        raise LogFormatError(f"{where}: unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise LogFormatError(f"{where}: chunk holds {len(out)} bytes, its header says {size}")
    return memoryview(out)


class _Decoder:
    """Interprets MCAP records in file order: header, metadata, schemas, channels, messages.

    Shared by the sequential readers. ``consume`` returns the messages a record holds.
    """

    def __init__(self, name: str):
        self.name = name
        self.header = False
        self.meta: dict[str, str] | None = None
        self.schemas: dict[int, tuple[str, str]] = {}
        self.channels: dict[int, _Channel] = {}
        self.data_end = False
        #: the CRC-checked ``scenario.json`` attachment, bytes (None before it, or without one)
        self.scenario_attachment: bytes | None = None
        #: private/unknown records skipped after the slopewatch metadata
        self.unknown_records = 0

    def _corrupt(self, what: str, offset: int) -> LogFormatError:
        return LogFormatError(f"{self.name}: corrupt {what} record at byte {offset}")

    def consume(self, offset: int, opcode: int, body: bytes | memoryview) -> list[_Message]:
        view = memoryview(body)
        c = _Cursor(view)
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
                self._schema(c)
            elif opcode == Opcode.CHANNEL:
                self._channel(c)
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
        except _Short:
            raise self._corrupt(Opcode(opcode).name.lower() if opcode in _OPCODES else "private",
                                offset) from None
        return []

    def _attachment(self, c: _Cursor, offset: int) -> None:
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

    def _schema(self, c: _Cursor) -> None:
        sid = c.u16()
        name = c.string()
        encoding = c.string()
        c.take(c.u32())
        self.schemas[sid] = (name, encoding)

    def _channel(self, c: _Cursor) -> None:
        cid = c.u16()
        sid = c.u16()
        topic = c.string()
        encoding = c.string()
        c.string_map()
        schema_name, schema_encoding = self.schemas.get(sid, ("", ""))
        self.channels[cid] = _Channel(topic, encoding, schema_name, schema_encoding)

    def _message(self, c: _Cursor, where: str) -> _Message:
        cid = c.u16()
        c.u32()  # sequence
        log_time = c.u64()
        c.u64()  # publish_time
        return _Message(cid, log_time, c.take(c.end - c.pos), where)

    def _chunk(self, c: _Cursor, offset: int) -> list[_Message]:
        self._need_meta(offset)
        where = f"{self.name}: chunk at byte {offset}"
        c.u64(), c.u64()
        size = c.u64()
        crc = c.u32()
        compression = c.string()
        data = _decompress(compression, c.take(c.u64()), size, where)
        if c.pos != c.end:
            raise LogFormatError(f"{where}: the chunk record is {c.end - c.pos} bytes longer than its "
                                 "contents (a damaged length field)")
        if crc and zlib.crc32(data) != crc:
            raise LogFormatError(f"{where}: CRC mismatch (corrupt data)")
        out = []
        try:
            for op, body in _Cursor(data).records():
                if op == Opcode.SCHEMA:
                    self._schema(body)
                elif op == Opcode.CHANNEL:
                    self._channel(body)
                elif op == Opcode.MESSAGE:
                    out.append(self._message(body, where))
        except _Short:
            raise LogFormatError(f"{where}: corrupt record inside the chunk") from None
        return out

    def decode(self, msg: _Message) -> Record | None:
        """Message -> Record, or None for a topic this version does not know."""
        channel = self.channels.get(msg.channel)
        if channel is None:
            raise LogFormatError(f"{msg.where}: message on unknown channel {msg.channel}")
        if channel.topic == FRAME_TOPIC:
            return _decode_frame(msg.data, msg.where)
        cls = _TOPIC_CLASS.get(channel.topic)
        return None if cls is None else _decode_scalar(cls, msg.data, msg.where)


class _MetaView:
    """The slopewatch metadata as attributes (shared by every reader)."""

    def _set_meta(self, name: str, meta: dict[str, str], attachment: bytes | None = None) -> None:
        version = meta.get("format_version", "")
        if version.split(".")[0] != LOG_FORMAT_VERSION.split(".")[0]:
            raise LogFormatError(f"{name}: log format version {version!r} is not supported "
                                 f"(this reader knows {LOG_FORMAT_VERSION})")
        try:
            scenario = json.loads(meta.get("scenario", ""))
        except json.JSONDecodeError:
            raise LogFormatError(f"{name}: the scenario in the metadata is not valid JSON") from None
        if attachment is not None:
            # the metadata record has no CRC; the attachment has one: they must agree
            try:
                attached = json.loads(attachment)
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise LogFormatError(f"{name}: the {SCENARIO_ATTACHMENT} attachment is not valid JSON") from None
            if attached != scenario:
                raise LogFormatError(f"{name}: the scenario in the metadata differs from the CRC-checked "
                                     f"{SCENARIO_ATTACHMENT} attachment (corrupt metadata)")
        self.scenario: dict[str, Any] = scenario
        self.code_version: str = meta.get("code_version", "")
        self.format_version: str = version


def _truncation(name: str, frames: int, cut: int, partial: bool) -> str:
    where = f"cut inside a record at byte {cut}" if partial else f"ends at byte {cut} without its summary"
    return f"{name}: log {where}; read {frames} complete frame(s)"


class LogFollower(_MetaView):
    """Iterator over the records of a log still being written (see :func:`follow_log`).

    ``scenario``, ``code_version`` and ``format_version`` are set once the metadata has
    arrived, i.e. before the first record is yielded.
    """

    def __init__(self, path: str | os.PathLike, poll_interval: float, stall_timeout: float | None,
                 wait_timeout: float | None):
        if poll_interval <= 0:
            raise ValueError(f"poll_interval must be > 0, got {poll_interval}")
        self.path = Path(path)
        self.poll_interval = poll_interval
        self.stall_timeout = stall_timeout
        # a stall timeout also bounds the wait for a file that never appears or stays empty
        self.wait_timeout = stall_timeout if wait_timeout is None else wait_timeout
        self.frames = 0
        self.finished = False
        #: times a read ended inside a record (the follower then waited for the rest)
        self.partial_reads = 0
        self._iter = self._run()

    def __iter__(self) -> "LogFollower":
        return self

    def __next__(self) -> Record:
        return next(self._iter)

    def close(self) -> None:
        self._iter.close()

    def _open(self) -> int:
        start = time.monotonic()
        while True:
            try:
                return os.open(self.path, os.O_RDONLY | os.O_CLOEXEC)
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

    def _run(self) -> Iterator[Record]:
        name = str(self.path)
        fd = self._open()
        opened = time.monotonic()
        try:
            splitter, decoder = _Splitter(name), _Decoder(name)
            read_to = 0  # bytes read from the file so far
            last_growth = time.monotonic()
            while True:
                size = os.fstat(fd).st_size
                if size < read_to:
                    raise LogFormatError(f"{name}: the file shrank from {read_to} to {size} bytes "
                                         "(a new writer truncated it)")
                if size > read_to:
                    data = os.pread(fd, min(size - read_to, _READ_PIECE), read_to)
                    read_to += len(data)
                    splitter.feed(data)
                    last_growth = time.monotonic()
                    for offset, opcode, body in splitter.records():
                        for msg in decoder.consume(offset, opcode, body):
                            if not hasattr(self, "scenario"):
                                self._set_meta(name, decoder.meta or {}, decoder.scenario_attachment)
                            record = decoder.decode(msg)
                            if record is None:
                                continue
                            if isinstance(record, Frame):
                                self.frames += 1
                            yield record
                            if isinstance(record, RunEnd):
                                self.finished = True
                                return
                    if splitter.pending:
                        self.partial_reads += 1
                    if decoder.data_end or splitter.state == "done":
                        warnings.warn(LogTruncatedWarning(
                            f"{name}: log ended without an end-of-run marker; read {self.frames} frame(s)"),
                            stacklevel=2)
                        return
                    continue
                now = time.monotonic()
                if not self._writer_alive(fd):
                    if size == 0 and (self.wait_timeout is None or now - opened < self.wait_timeout):
                        time.sleep(self.poll_interval)  # created but not locked yet: wait
                        continue
                    if os.fstat(fd).st_size > read_to:
                        continue  # the writer's last bytes landed after our fstat
                    if size == 0:
                        raise LogFormatError(f"{name}: empty file and no writer after {self.wait_timeout:g} s "
                                             "(not a log)")
                    splitter.check_end()
                    warnings.warn(LogTruncatedWarning(
                        _truncation(name, self.frames, splitter.offset, splitter.pending > 0)
                        + " (the writer is gone)"), stacklevel=2)
                    return
                if self.stall_timeout is not None and now - last_growth > self.stall_timeout:
                    warnings.warn(LogTruncatedWarning(
                        f"{name}: no new data for {self.stall_timeout:g} s; stopped after "
                        f"{self.frames} frame(s) at byte {splitter.offset}"), stacklevel=2)
                    return
                time.sleep(self.poll_interval)
        finally:
            os.close(fd)


def follow_log(path: str | os.PathLike, poll_interval: float = 0.002,
               stall_timeout: float | None = None, wait_timeout: float | None = None) -> LogFollower:
    """Follow a log as it is written: each complete record once, in write order, as it lands.

    Parameters
    ----------
    path : path of the log
    poll_interval : float, s
        Sleep between looks at the file when no new bytes have come.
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


class LogStream(_MetaView):
    """Iterator over the records of a pipe or stdin (see :func:`read_stream`)."""

    def __init__(self, stream: IO[bytes]):
        self.stream = stream
        self.name = str(getattr(stream, "name", "<stream>"))
        self.frames = 0
        self.finished = False
        self._iter = self._run()

    def __iter__(self) -> "LogStream":
        return self

    def __next__(self) -> Record:
        return next(self._iter)

    def _run(self) -> Iterator[Record]:
        read = getattr(self.stream, "read1", self.stream.read)
        splitter, decoder = _Splitter(self.name), _Decoder(self.name)
        while True:
            data = read(_READ_PIECE)
            if not data:
                break
            splitter.feed(data)
            for offset, opcode, body in splitter.records():
                for msg in decoder.consume(offset, opcode, body):
                    if not hasattr(self, "scenario"):
                        self._set_meta(self.name, decoder.meta or {}, decoder.scenario_attachment)
                    record = decoder.decode(msg)
                    if record is None:
                        continue
                    if isinstance(record, Frame):
                        self.frames += 1
                    yield record
                    if isinstance(record, RunEnd):
                        self.finished = True
                        # Drain the summary so a writer on the other end of a pipe can finish.
                        while read(_READ_PIECE):
                            pass
                        return
        if splitter.offset == 0 and splitter.pending < 8:
            raise LogFormatError(f"{self.name}: empty stream (not a log)")
        splitter.check_end()
        warnings.warn(LogTruncatedWarning(
            _truncation(self.name, self.frames, splitter.offset, splitter.pending > 0)
            .replace("without its summary", "without an end-of-run marker")), stacklevel=2)


def read_stream(binary_file: IO[bytes]) -> Iterator[Record]:
    """Read a log from a pipe or stdin: records in write order, until RunEnd or EOF.

    At EOF without a RunEnd, warns with :class:`LogTruncatedWarning`. The returned iterator
    has ``scenario``/``code_version``/``format_version`` once the first record is out.
    """
    return LogStream(binary_file)


# --- finished and crashed files -----------------------------------------------------------


class LogFile(_MetaView):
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

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.name = str(self.path)
        try:
            self._file = open(self.path, "rb")
        except FileNotFoundError:
            raise FileNotFoundError(f"{self.name}: no such log file") from None
        try:
            self._size = os.fstat(self._file.fileno()).st_size
            self._decoder = _Decoder(self.name)
            self.truncated_at: int | None = None
            #: warning text when bytes follow the end of a finished log (scan only)
            self.trailing: str | None = None
            self._counts: dict[int, int] = {}
            if not self._read_summary():
                self._scan()
            if self._decoder.meta is None:
                raise LogFormatError(f"{self.name}: not a slopewatch log (no {METADATA_NAME!r} metadata)")
            self._set_meta(self.name, self._decoder.meta, self._decoder.scenario_attachment)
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
        head = _Splitter(self.name)
        offset = 0
        head_done = False
        while not head_done and offset < summary_start:
            head.feed(self._read_at(offset, min(_READ_PIECE, summary_start - offset)))
            offset += min(_READ_PIECE, summary_start - offset)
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
        refs: list[_ChunkRef] = []
        stats = False
        summary = memoryview(self._read_at(summary_start, footer_at - summary_start))
        try:
            for op, body in _Cursor(summary).records():
                if op == Opcode.SCHEMA:
                    d._schema(body)
                elif op == Opcode.CHANNEL:
                    d._channel(body)
                elif op == Opcode.CHUNK_INDEX:
                    start, end, chunk_at, chunk_len = body.u64(), body.u64(), body.u64(), body.u64()
                    offsets_end = body.pos + body.u32()
                    channels = set()
                    while body.pos < offsets_end:
                        channels.add(body.u16())
                        body.u64()
                    if chunk_at + chunk_len > summary_start:
                        return False
                    refs.append(_ChunkRef(chunk_at, chunk_len, start, end,
                                          frozenset(channels) if channels else None))
                elif op == Opcode.STATISTICS:
                    body.u64(), body.u16(), body.u32(), body.u32(), body.u32(), body.u32()
                    body.u64(), body.u64()
                    counts_end = body.pos + body.u32()
                    while body.pos < counts_end:
                        cid = body.u16()
                        self._counts[cid] = body.u64()
                    stats = True
        except _Short:
            return False
        if not stats:
            return False
        self._refs = sorted(refs, key=lambda r: r.offset)
        self.indexed = True
        self.run_end = None
        end_ch = {cid for cid, ch in d.channels.items() if ch.topic == _SCALARS[RunEnd][0]}
        for ref in reversed(self._refs):
            if ref.channels is None or ref.channels & end_ch:
                ends = [r for r in self._decode_ref(ref, end_ch) if isinstance(r, RunEnd)]
                if ends:
                    self.run_end = ends[-1]
                    break
        return True

    def _scan(self) -> None:
        """Sequential pass over a file without a usable summary (crashed or cut off)."""
        d = self._decoder = _Decoder(self.name)
        self._counts = {}
        splitter = _Splitter(self.name)
        refs: list[_ChunkRef] = []
        self.run_end = None
        self.indexed = False
        end_topic = _SCALARS[RunEnd][0]
        self._file.seek(0)
        while True:
            data = self._file.read(_READ_PIECE)
            if not data:
                break
            splitter.feed(data)
            for offset, opcode, body in splitter.records():
                msgs = d.consume(offset, opcode, body)
                if opcode not in (Opcode.CHUNK, Opcode.MESSAGE) or not msgs:
                    continue
                times = [m.log_time for m in msgs]
                refs.append(_ChunkRef(offset, 9 + len(body), min(times), max(times),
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
            self._cut_message = _truncation(self.name, frames, splitter.offset, splitter.pending > 0)

    # --- reading ----------------------------------------------------------------------
    def _messages(self, ref: _ChunkRef) -> list[_Message]:
        opcode, body = self._record_at(ref.offset, ref.length)
        if opcode not in (Opcode.CHUNK, Opcode.MESSAGE):
            raise LogFormatError(f"{self.name}: the index points at byte {ref.offset}, "
                                 "which holds no chunk (corrupt index)")
        return self._decoder.consume(ref.offset, opcode, body)

    def _decode_ref(self, ref: _ChunkRef, channels: set[int] | None = None) -> Iterator[Record]:
        for msg in self._messages(ref):
            if channels is None or msg.channel in channels:
                record = self._decoder.decode(msg)
                if record is not None:
                    yield record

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

    def frames(self) -> Iterator[Frame]:
        """Every frame in order (skips chunks that hold no frame)."""
        for ref in self._frame_refs:
            yield from self._decode_ref(ref, self._frame_ch)  # type: ignore[misc]

    def scalars(self, kind: type) -> list:
        """All records of one scalar kind, e.g. ``log.scalars(ProbeSample)``, in write order."""
        if kind not in _SCALARS:
            names = ", ".join(c.__name__ for c in _SCALARS)
            raise ValueError(f"{kind!r} is not a scalar record type ({names})")
        wanted = {cid for cid, ch in self._decoder.channels.items() if ch.topic == _SCALARS[kind][0]}
        return [r for ref in self._refs if ref.channels is None or ref.channels & wanted
                for r in self._decode_ref(ref, wanted)]

    def _frame_near(self, k: int, last: bool) -> Frame:
        frames = list(self._decode_ref(self._frame_refs[k], self._frame_ch))
        return frames[-1 if last else 0]  # type: ignore[return-value]

    @functools.cached_property
    def t_start(self) -> float | None:
        """Time of the first frame, s (None without frames)."""
        return self._frame_near(0, False).t if self._frame_refs else None

    @functools.cached_property
    def t_end(self) -> float | None:
        """Time of the last frame, s (None without frames)."""
        return self._frame_near(len(self._frame_refs) - 1, True).t if self._frame_refs else None

    def frame_at(self, t: float) -> Frame:
        """The last frame at or before ``t`` (s), found through the chunk index.

        A ``t`` before the first frame gives the first frame.
        """
        if not self._frame_refs:
            raise LookupError(f"{self.name}: the log holds no frames")
        if math.isnan(t):
            raise ValueError("frame_at: t is NaN")
        target = _ns(t) if 0 < t < math.inf else (0 if t <= 0 else math.inf)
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

    def __enter__(self) -> "LogFile":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def open_log(path: str | os.PathLike) -> LogFile:
    """Open a finished or crashed log (bounded memory: one chunk at a time).

    A file without a usable summary is scanned once; if it was cut off, a
    :class:`LogTruncatedWarning` says how many frames were read and the byte offset of the
    cut. A foreign or corrupt file raises :class:`LogFormatError` (one line: file, offset).
    """
    return LogFile(path)


# --- export and recovery -------------------------------------------------------------------

_PARTICLE_TABLE = ("id", "x", "y", "vx", "vy", "omega", "radius")
_CONTACT_TABLE = ("i", "j", "fn", "fn_contact", "fn_bond", "ft", "bonded")


def _table(frames: list[Frame], part: str, names: Iterable[str]) -> pa.Table:
    arrays = [getattr(f, part) for f in frames]
    lengths = [len(a) for a in arrays]
    columns = {"frame": np.repeat(np.array([f.index for f in frames], np.int64), lengths),
               "t": np.repeat(np.array([f.t for f in frames], np.float64), lengths)}
    for name in names:
        columns[name] = np.concatenate([getattr(a, name) for a in arrays]) if arrays else np.array([])
    return pa.table(columns)


def export_parquet(log: LogFile, out_dir: str | os.PathLike, every: int = 1,
                   progress: Callable[[int], None] | None = None, batch_frames: int = 32) -> dict[str, Any]:
    """Write ``particles.parquet`` and ``contacts.parquet`` (SI) from a log's frames.

    Parameters
    ----------
    log : LogFile
    out_dir : folder (created if missing)
    every : int
        Keep every ``every``-th frame (the 1st, the ``every+1``-th, ...).
    progress : callable, optional
        Called with the number of frames read since the last call.

    Returns
    -------
    dict with the two paths and their row and frame counts.
    """
    import pyarrow.parquet as pq

    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"particles": out / "particles.parquet", "contacts": out / "contacts.parquet"}
    schemas = {
        "particles": pa.schema([("frame", pa.int64()), ("t", pa.float64())] +
                               [(n, pa.from_numpy_dtype(PARTICLE_FIELDS[n])) for n in _PARTICLE_TABLE]),
        "contacts": pa.schema([("frame", pa.int64()), ("t", pa.float64())] +
                              [(n, pa.from_numpy_dtype(CONTACT_FIELDS[n])) for n in _CONTACT_TABLE]),
    }
    # written under temporary names and renamed at the end: a failed export (a corrupt
    # frame halfway) leaves the folder as it was, not with half tables
    with contextlib.ExitStack() as stack:
        temps = {k: stack.enter_context(atomic_output(paths[k])) for k in paths}
        counts = _export_frames(log, {k: pq.ParquetWriter(temps[k], schemas[k]) for k in paths}, schemas,
                                every, progress, batch_frames)
    return {"particles": str(paths["particles"]), "contacts": str(paths["contacts"]), **counts}


def _export_frames(log: LogFile, writers: dict[str, Any], schemas: dict[str, pa.Schema], every: int,
                   progress: Callable[[int], None] | None, batch_frames: int) -> dict[str, int]:
    """Write every ``every``-th frame of ``log`` through the two ParquetWriters; the counts."""
    rows = {"particles": 0, "contacts": 0}
    kept = 0
    batch: list[Frame] = []

    def flush() -> None:
        for key, part, names in (("particles", "particles", _PARTICLE_TABLE),
                                 ("contacts", "contacts", _CONTACT_TABLE)):
            table = _table(batch, part, names).cast(schemas[key])
            writers[key].write_table(table)
            rows[key] += table.num_rows
        batch.clear()

    try:
        for n, frame in enumerate(log.frames()):
            if n % every == 0:
                batch.append(frame)
                kept += 1
                if len(batch) >= batch_frames:
                    flush()
            if progress is not None:
                progress(1)
        if batch:
            flush()
    finally:
        for w in writers.values():
            w.close()
    return {"frames": kept, "particle_rows": rows["particles"], "contact_rows": rows["contacts"]}


def recover_log(source: str | os.PathLike, dest: str | os.PathLike) -> dict[str, Any]:
    """Rewrite a crashed log as a finished, indexed one (messages copied byte for byte).

    A log without an end-of-run marker gets ``RunEnd(status="error")`` whose message says
    where the original was cut. Returns the frame count, the cut offset and whether a
    marker was added. Warnings of the source (truncation) are the caller's to show.
    """
    refuse_overwriting_inputs([dest], [source])
    with open_log(source) as log, atomic_output(dest) as tmp:
        t_last = 0.0
        with LogWriter(tmp, log.scenario, log.code_version) as writer:
            for ref in log._refs:
                for msg in log._messages(ref):
                    topic = log._decoder.channels[msg.channel].topic
                    if topic == FRAME_TOPIC or (topic in _TOPIC_CLASS and topic != _SCALARS[RunEnd][0]):
                        writer._write_raw(topic, msg.log_time, msg.data)
            if log.run_end is not None:
                writer.finish(log.run_end)
            else:
                if log.frame_count:
                    t_last = log.t_end or 0.0
                writer.finish(RunEnd(t=t_last, frames=writer.frames, status="error",
                                     message=f"recovered: the log was cut at byte {log.truncated_at} "
                                             f"after {writer.frames} frame(s)"))
        return {"frames": writer.frames, "truncated_at": log.truncated_at,
                "added_run_end": log.run_end is None}
