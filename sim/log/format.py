"""The log format: names, record channels, their JSON schemas, and the Arrow frame codec.

Everything a reader and a writer must agree on lives here, and nothing else: no file, stream
or MCAP record handling (that is :mod:`sim.log.writer` and :mod:`sim.log.parser`). The
layout of a log is described in ``docs/log-format.md``; in short:

* a Header, then a Metadata record ``"slopewatch"`` (``format_version``, ``code_version``,
  ``scenario`` as JSON) and an Attachment ``scenario.json``, written before any message;
* channel ``/frames``: one message per frame, an Arrow IPC stream holding one row whose list
  columns are the particle and contact arrays of :mod:`sim.frame`;
* JSON channels with jsonschema schemas: ``/probe_e``, ``/plate``, ``/bond_breaks``,
  ``/bonds`` and the end-of-run marker ``/run_end``;
* ``log_time`` = ``publish_time`` = simulated time in integer ns (0 for t < 0); no wall clock
  anywhere, so the same records give the same bytes.

Examples
--------
>>> import numpy as np
>>> from sim.frame import Contacts, Frame, Particles
>>> p = Particles.from_arrays(id=[0, 1], x=[0.0, 0.003], y=[0.0, 0.0], vx=[0, 0], vy=[0, 0],
...                           omega=[0, 0], radius=[0.0015, 0.0015])
>>> c = Contacts.from_arrays(i=[0], j=[1], fn=[2.0], fn_contact=[2.0], fn_bond=[0.0],
...                          ft=[0.1], bonded=[1])
>>> frame = decode_frame(encode_frame(Frame(3, 0.25, p, c)), "doc")
>>> frame.index, frame.t, frame.contacts.fn.tolist()
(3, 0.25, [2.0])
>>> log_time_ns(-0.1), log_time_ns(0.25)
(0, 250000000)
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Callable

import numpy as np
import pyarrow as pa

from .. import LOG_FORMAT_VERSION, READABLE_LOG_FORMATS
from ..frame import (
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
    "ARROW_ENCODING", "FRAME_SCHEMA", "FRAME_SCHEMA_NAME", "FRAME_TOPIC", "LOG_FORMAT_VERSION",
    "READABLE_LOG_FORMATS", "FRAME_SCHEMA_V1", "FRAME_SCHEMA_V2", "FRAME_COMPRESSIONS", "FRAME_VERSIONS",
    "DEFAULT_FRAME_COMPRESSION",
    "MAGIC", "MAX_RECORD_BYTES", "METADATA_NAME", "READ_PIECE", "RUN_END_TOPIC", "SCALAR_CHANNELS",
    "SCENARIO_ATTACHMENT", "TOPICS", "TOPIC_CLASS", "LogFormatError", "LogTruncatedWarning",
    "LogWarning", "LogDamageWarning",
    "decode_frame", "decode_scalar", "encode_frame", "frame_follows", "frame_time", "can_follow", "KEY_EVERY",
    "MissingReference", "json_bytes", "json_safe", "json_schema",
    "log_time_ns", "scalar_schema_name", "RawMessage",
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
READ_PIECE = 1 << 20


class LogFormatError(ValueError):
    """A file is not a slopewatch log, or is corrupt; the message names the file and offset."""


class LogWarning(UserWarning):
    """Something in a readable log needs the user's attention (one line: file, offset)."""


class LogTruncatedWarning(LogWarning):
    """A log ends early (crashed or cut-off writer); says how many frames were read and where."""


class LogDamageWarning(LogWarning):
    """A log holds records it should not (an unknown record, bytes after its end): skipped."""


# --- scalar channels: topic, record class, field descriptions (units) for the jsonschema ---

SCALAR_CHANNELS: dict[type, tuple[str, dict[str, str]]] = {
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
TOPIC_CLASS = {topic: cls for cls, (topic, _) in SCALAR_CHANNELS.items()}
RUN_END_TOPIC = SCALAR_CHANNELS[RunEnd][0]
TOPICS = (FRAME_TOPIC, *(topic for topic, _ in SCALAR_CHANNELS.values()))
_JSON_TYPES = {"float": "number", "int": "integer", "str": "string"}
_CASTS: dict[str, Callable[[Any], Any]] = {"float": float, "int": int, "str": str}


def json_schema(cls: type) -> dict[str, Any]:
    """jsonschema of a scalar record class (floats may be null: NaN/inf are stored as null)."""
    _, docs = SCALAR_CHANNELS[cls]
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = _JSON_TYPES[str(f.type)]
        prop: dict[str, Any] = {"type": [kind, "null"] if kind == "number" else kind,
                                "description": docs[f.name]}
        if cls is BondBreak and f.name == "mode":
            prop["enum"] = ["tension", "shear"]
        props[f.name] = prop
    return {"title": scalar_schema_name(cls), "type": "object", "properties": props,
            "required": [f.name for f in dataclasses.fields(cls)]}


def json_safe(value: Any) -> Any:
    # JSON has no NaN/inf (Foxglove rejects them): store them as null.
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_bytes(payload: Any) -> bytes:
    return json.dumps(json_safe(payload), separators=(",", ":"), allow_nan=False).encode()


def decode_scalar(cls: type, data: bytes | memoryview, where: str) -> Record:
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
            raise LogFormatError(f"{where}: {SCALAR_CHANNELS[cls][0]} message lacks field {f.name!r}")
        value = obj[f.name]
        kind = str(f.type)
        try:
            kwargs[f.name] = math.nan if (value is None and kind == "float") else _CASTS[kind](value)
        except (TypeError, ValueError):
            raise LogFormatError(f"{where}: {SCALAR_CHANNELS[cls][0]} field {f.name!r} = {value!r} "
                                 f"is not a {kind}") from None
    return cls(**kwargs)


# --- frames as Arrow IPC ----------------------------------------------------------------

_P_COLS = {f"p_{k}": (k, dt) for k, dt in PARTICLE_FIELDS.items()}
_C_COLS = {f"c_{k}": (k, dt) for k, dt in CONTACT_FIELDS.items()}
_RESERVED = {"index", "t", *_P_COLS, *_C_COLS}


def _frame_schema_v1() -> pa.Schema:
    fields = [pa.field("index", pa.int64(), nullable=False), pa.field("t", pa.float64(), nullable=False)]
    for cols in (_P_COLS, _C_COLS):
        for name, (_, dt) in cols.items():
            fields.append(pa.field(name, pa.list_(pa.from_numpy_dtype(dt)), nullable=False))
    return pa.schema(fields)


#: version-1 frames: every array as stored in memory (float64), uncompressed
FRAME_SCHEMA_V1 = _frame_schema_v1()

# --- versions 2 and 3: the same frame in about a quarter of the bytes -------------------------
#
# * floats as float32 (positions: 7.5e-9 m steps anywhere in a box within 0.125 m of its
#   centre, 4.6e-10 m in the paper's +-8 mm overlap band around a grain -- against overlaps of
#   ~1 um and the bonds' 22 um stretch to failure; forces and speeds to 6e-8 of their value),
#   each array stored as its four byte planes (all first bytes, then all second bytes, ...) so
#   that the compressor sees the slowly varying sign/exponent bytes side by side;
# * rebuilt rather than stored: ``p_id`` when it is 0..n-1 (the simulator's), ``c_fn_contact``
#   (= fn - fn_bond); contact ``i`` as its differences along the sorted list, ``j`` as j - i;
# * version 2: every buffer compressed (Arrow IPC buffer compression, lz4 frame by default);
# * version 3 (written now): the contact differences in the narrowest signed integer that
#   holds them (int8, int16 or int32, per frame), the buffers left uncompressed, and the whole
#   message compressed with its MCAP chunk (zstd, :class:`sim.log.LogWriter`): one compressor
#   over the message sees the repeated schema and the buffers together (paper frames 57.3 ->
#   47.1 kB) and decodes in about half the time of the buffer-by-buffer lz4.
#
# The schema carries ``slopewatch.frame = 2`` or ``3``; a message without it is a version-1 frame.
_V2_FLOATS = ("p_x", "p_y", "p_vx", "p_vy", "p_omega", "p_radius", "c_fn", "c_fn_bond", "c_ft")
_FRAME_META = b"slopewatch.frame"
#: frame layouts a writer may choose (see docs/log-format.md)
FRAME_VERSIONS = (1, 2, 3)
#: frame buffer compressions a writer may choose (Arrow IPC codecs)
FRAME_COMPRESSIONS = ("lz4", "zstd", "none")
#: the in-message buffer compression of each compact version when none is named
DEFAULT_FRAME_COMPRESSION = {2: "lz4", 3: "none"}
_INT_WIDTHS = (np.int8, np.int16, np.int32)


def _frame_schema_v2(with_id: bool, version: int = 3, di: pa.DataType = pa.int32(),
                     dj: pa.DataType = pa.int32()) -> pa.Schema:
    fields = [pa.field("index", pa.int64(), nullable=False), pa.field("t", pa.float64(), nullable=False)]
    if with_id:
        fields.append(pa.field("p_id", pa.list_(pa.int32()), nullable=False))
    fields += [pa.field(n, pa.list_(pa.uint8()), nullable=False) for n in _V2_FLOATS[:6]]
    fields += [pa.field("c_di", pa.list_(di), nullable=False),
               pa.field("c_dj", pa.list_(dj), nullable=False)]
    fields += [pa.field(n, pa.list_(pa.uint8()), nullable=False) for n in _V2_FLOATS[6:]]
    fields.append(pa.field("c_bonded", pa.list_(pa.uint8()), nullable=False))
    return pa.schema(fields, metadata={_FRAME_META: str(version).encode()})


#: the version-2 schema (ids rebuilt), as version-2 writers put it in the Schema record
FRAME_SCHEMA_V2 = _frame_schema_v2(with_id=False, version=2)
#: the schema written now (version 3, ids rebuilt; the contact differences at their widest,
#: int32 -- a message may hold them narrower); see docs/log-format.md
FRAME_SCHEMA = _frame_schema_v2(with_id=False)
_V2_RESERVED = {"index", "t", "p_id", "c_di", "c_dj", "c_bonded", "c_kept", *_V2_FLOATS}


#: version 3: a key frame (stored whole) at least every this many frames; the frames between
#: are stored as differences from the frame before them (see :func:`encode_frame`)
KEY_EVERY = 32
_DELTA_META = b"slopewatch.delta"  # in a delta frame's schema: the index of the frame it follows
#: the columns a version-3 delta frame stores as differences (not the velocities and spins: they
#: change too fast for a difference to be much smaller -- 3 % for vx, vy, larger for omega,
#: measured -- and each difference costs decoding time on the alarm's path)
_DELTA_COLUMNS = ("p_x", "p_y", "p_radius", "c_fn", "c_fn_bond", "c_ft")


class MissingReference(LogFormatError):
    """A version-3 delta frame came without the frame it follows (random access, or a lost chunk)."""

    def __init__(self, where: str, index: int, ref: int):
        super().__init__(f"{where}: frame {index} is stored as a difference from frame {ref}, "
                         "which was not the frame read before it (a damaged or missing chunk)")
        self.ref = ref


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype="<f4").view("<u4")


def _zigzag(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """float32 bit patterns ``a`` minus ``b`` (mod 2^32) as zigzag uint32 (small either way ->
    small): a grain at rest gives 0, a slowly changing force a few units in the last place."""
    d = a - b
    return (d << np.uint32(1)) ^ (np.uint32(0) - (d >> np.uint32(31)))


def _unzigzag(z: np.ndarray, b: np.ndarray) -> np.ndarray:
    return b + ((z >> np.uint32(1)) ^ (np.uint32(0) - (z & np.uint32(1))))


_MERGE_META = b"slopewatch.contacts"  # "merge": the contact list as kept + added pairs


def _keys(i, j) -> np.ndarray:
    return (np.asarray(i, np.int64) << 32) | np.asarray(j, np.int64)


def _strictly_sorted(keys: np.ndarray) -> bool:
    return bool(np.all(keys[1:] > keys[:-1]))


def _contact_reference(ci, cj, previous: Frame) -> tuple[np.ndarray, np.ndarray]:
    """For each contact (ci, cj): its row in ``previous``'s contacts and whether it is there."""
    pk = _keys(previous.contacts.i, previous.contacts.j)
    keys = _keys(ci, cj)
    if not len(pk):
        return np.zeros(len(keys), np.int64), np.zeros(len(keys), bool)
    if _strictly_sorted(pk):  # the simulator's lists: no sort needed
        at = np.minimum(np.searchsorted(pk, keys), len(pk) - 1)
        return at, pk[at] == keys
    order = np.argsort(pk, kind="stable")
    at = np.minimum(np.searchsorted(pk[order], keys), len(pk) - 1)
    return order[at], pk[order][at] == keys


def _in_sorted(keys: np.ndarray, sorted_keys: np.ndarray) -> np.ndarray:
    """Which of ``keys`` are in the strictly sorted ``sorted_keys`` (binary search)."""
    if not len(sorted_keys):
        return np.zeros(len(keys), bool)
    at = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[at] == keys


def _reference_bits(name: str, previous: Frame, rows, found) -> np.ndarray:
    """The float32 bits a delta column is taken from: the same grain, or the same pair (0 for a
    pair the previous frame did not have)."""
    if name.startswith("p_"):
        return _bits(getattr(previous.particles, name[2:]))
    before = _bits(getattr(previous.contacts, name[2:]))
    if not len(before):
        return np.zeros(len(rows), np.uint32)
    out = before[rows]
    out[~found] = 0
    return out


def can_follow(frame: Frame, previous: Frame | None) -> bool:
    """Whether ``frame`` may be stored as a difference from ``previous``: the same grains."""
    return (previous is not None and len(previous.particles) == len(frame.particles)
            and np.array_equal(previous.particles.id, frame.particles.id))


def _narrowest(values: np.ndarray, version: int) -> np.ndarray:
    """``values`` as int32 (version 2) or the narrowest of int8/int16/int32 holding them (3)."""
    if version == 3 and len(values):
        lo, hi = int(values.min()), int(values.max())
        for dtype in _INT_WIDTHS:
            if np.iinfo(dtype).min <= lo and hi <= np.iinfo(dtype).max:
                return values.astype(dtype)
    return values.astype(np.int32)


def _list_column(values: np.ndarray) -> pa.ListArray:
    offsets = pa.array([0, values.shape[0]], pa.int32())
    return pa.ListArray.from_arrays(offsets, pa.array(values))


def _planes(values: np.ndarray) -> np.ndarray:
    """float32 bytes, plane by plane: (n,) float -> (4 n,) uint8."""
    b = np.ascontiguousarray(values, dtype="<f4").view(np.uint8).reshape(-1, 4)
    return np.ascontiguousarray(b.T).reshape(-1)


def _unplanes(planes: np.ndarray, where: str, name: str, as_float: bool = True) -> np.ndarray:
    """(4 n,) byte planes -> (n,) float64 values (or, ``as_float=False``, their uint32 bits)."""
    if planes.shape[0] % 4:
        raise LogFormatError(f"{where}: frame column {name} has {planes.shape[0]} bytes, not whole float32s")
    b = np.ascontiguousarray(planes.reshape(4, -1).T)
    return b.view("<f4").reshape(-1).astype(np.float64) if as_float else b.view("<u4").reshape(-1)


def _ipc(arrays: list, schema: pa.Schema, compression: str | None) -> pa.Buffer:
    batch = pa.RecordBatch.from_arrays(arrays, schema=schema)
    sink = pa.BufferOutputStream()
    options = pa.ipc.IpcWriteOptions(compression=compression) if compression else None
    with pa.ipc.new_stream(sink, schema, options=options) as ipc:
        ipc.write_batch(batch)
    return sink.getvalue()


def _with_extra(arrays: list, schema: pa.Schema, frame: Frame, reserved: set) -> pa.Schema:
    for name, value in frame.extra.items():
        if name in reserved:
            raise ValueError(f"frame.extra: {name!r} is a reserved column name")
        value = np.ascontiguousarray(value)
        if value.ndim != 1:
            raise ValueError(f"frame.extra[{name!r}] must be a 1-D array, got shape {value.shape}")
        column = _list_column(value)
        arrays.append(column)
        schema = schema.append(pa.field(name, column.type, nullable=False))
    return schema


def encode_frame(frame: Frame, version: int = 3, compression: str | None = None,
                 previous: Frame | None = None) -> pa.Buffer:
    """One Frame -> an Arrow IPC stream with one row (see the module docstring).

    ``version`` 3 (the default) and 2 are the compact layouts above, with ``compression`` of
    the buffers ("lz4", "zstd" or "none"; default none for 3, whose message the writer
    compresses as a whole, lz4 for 2); version 1 stores every array as it is, uncompressed.

    Version 3 with ``previous`` (the frame written just before, with the same grains:
    :func:`can_follow`): a *delta frame*, whose :data:`_DELTA_COLUMNS` hold the zigzag
    differences of the float32 bit patterns from the same grain / the same pair of
    ``previous`` (exact: the decoder adds them back), marked with the previous frame's index.
    """
    if version == 1:
        arrays = [pa.array([int(frame.index)], pa.int64()), pa.array([float(frame.t)], pa.float64())]
        arrays += [_list_column(getattr(frame.particles, k)) for k, _ in _P_COLS.values()]
        arrays += [_list_column(getattr(frame.contacts, k)) for k, _ in _C_COLS.values()]
        schema = _with_extra(arrays, FRAME_SCHEMA_V1, frame, _RESERVED)
        return _ipc(arrays, schema, None)
    if version not in FRAME_VERSIONS:
        raise ValueError(f"frame version must be one of {', '.join(map(str, FRAME_VERSIONS))}, got {version!r}")
    compression = DEFAULT_FRAME_COMPRESSION[version] if compression is None else compression
    if compression not in FRAME_COMPRESSIONS:
        raise ValueError(f"frame compression must be one of {', '.join(FRAME_COMPRESSIONS)}, got {compression!r}")
    if previous is not None and (version != 3 or not can_follow(frame, previous)):
        raise ValueError(f"frame {frame.index}: only a version-3 frame with the same grains as the "
                         "previous one can be stored as a difference")
    p, c = frame.particles, frame.contacts
    with_id = not np.array_equal(p.id, np.arange(len(p.id)))
    arrays = [pa.array([int(frame.index)], pa.int64()), pa.array([float(frame.t)], pa.float64())]
    if with_id:
        arrays.append(_list_column(p.id))
    rows, found = _contact_reference(c.i, c.j, previous) if previous is not None else (None, None)

    def floats(name: str, values: np.ndarray) -> pa.ListArray:
        if previous is None or name not in _DELTA_COLUMNS:
            return _list_column(_planes(values))
        z = _zigzag(_bits(values), _reference_bits(name, previous, rows, found))
        return _list_column(_planes(z.view("<f4")))

    arrays += [floats(n, getattr(p, n[2:])) for n in _V2_FLOATS[:6]]
    ci, cj = c.i.astype(np.int64), c.j.astype(np.int64)
    kept = None
    if previous is not None:
        keys, before = _keys(ci, cj), _keys(previous.contacts.i, previous.contacts.j)
        if _strictly_sorted(keys) and _strictly_sorted(before):
            # both lists sorted (the simulator's): store which of the previous pairs are kept
            # and the pairs added (a few a frame), not the whole list again
            kept = np.zeros(len(before), bool)
            kept[rows[found]] = True  # (rows, found: each pair's row in the previous list)
            added = keys[~found]
            ci, cj = added >> 32, added & np.int64(0xFFFFFFFF)
    di, dj = _narrowest(np.diff(ci, prepend=0), version), _narrowest(cj - ci, version)
    arrays += [_list_column(di), _list_column(dj)]
    arrays += [floats(n, getattr(c, n[2:])) for n in _V2_FLOATS[6:]]
    arrays.append(_list_column(c.bonded))
    schema = _frame_schema_v2(with_id, version, pa.from_numpy_dtype(di.dtype), pa.from_numpy_dtype(dj.dtype))
    if previous is not None:
        meta = {**schema.metadata, _DELTA_META: str(int(previous.index)).encode()}
        if kept is not None:
            arrays.append(_list_column(kept.astype(np.uint8)))
            schema = schema.append(pa.field("c_kept", pa.list_(pa.uint8()), nullable=False))
            meta[_MERGE_META] = b"merge"
        schema = schema.with_metadata(meta)
    schema = _with_extra(arrays, schema, frame, _V2_RESERVED)
    return _ipc(arrays, schema, None if compression == "none" else compression)


#: the offsets' width of each list type, by Arrow type id
_LIST_WIDTHS = {pa.list_(pa.int8()).id: np.int32, pa.large_list(pa.int8()).id: np.int64}


def _column_numpy(column: pa.Array) -> np.ndarray:
    kind = column.type.id  # (each .type makes a new Python object)
    if kind in _LIST_WIDTHS:
        # the values of the (one) row; reading the offsets ourselves is 5x cheaper than flatten()
        width = _LIST_WIDTHS[kind]
        offsets = np.frombuffer(column.buffers()[1], width)
        start, stop = int(offsets[column.offset]), int(offsets[column.offset + len(column)])
        column = column.values.slice(start, stop - start)
    try:
        return column.to_numpy(zero_copy_only=True)
    except pa.ArrowInvalid:  # nulls or a type numpy cannot view (e.g. bool): copy
        return column.to_numpy(zero_copy_only=False)


def _decode_v2(columns: dict, where: str, previous: Frame | None = None,
               merge: bool = False) -> tuple[dict, dict]:
    """The version-2/3 columns -> the particle and contact arrays of :mod:`sim.frame`
    (``previous``: the frame a delta frame follows, checked by the caller)."""
    ci = np.cumsum(_column_numpy(columns["c_di"]), dtype=np.int64)  # any integer width (v3: narrow)
    cj = ci + _column_numpy(columns["c_dj"])
    if merge:  # the previous frame's pairs that are kept, and the added ones, in key order
        before = _keys(previous.contacts.i, previous.contacts.j)
        kept = _column_numpy(columns["c_kept"]) if "c_kept" in columns else np.zeros(0, np.uint8)
        if len(kept) != len(before):
            raise LogFormatError(f"{where}: frame column c_kept has {len(kept)} values, the frame it "
                                 f"follows {len(before)} contacts")
        kept_rows = np.flatnonzero(kept)
        both = np.concatenate((before[kept_rows], _keys(ci, cj)))
        order = np.argsort(both, kind="stable")  # two sorted runs: a merge
        keys = both[order]
        ci, cj = keys >> 32, keys & np.int64(0xFFFFFFFF)
        found = order < len(kept_rows)  # a kept pair, and its row in the previous list
        rows = kept_rows[np.where(found, order, 0)] if len(kept_rows) else np.zeros(len(keys), np.int64)
    elif previous is not None:
        rows, found = _contact_reference(ci, cj, previous)
    else:
        rows = found = None
    f = {}
    for name in _V2_FLOATS:
        values = _unplanes(_column_numpy(columns[name]), where, name, as_float=False)
        if previous is not None and name in _DELTA_COLUMNS:
            ref = _reference_bits(name, previous, rows, found)
            if len(ref) != len(values):
                raise LogFormatError(f"{where}: frame column {name} has {len(values)} values, the "
                                     f"frame it follows {len(ref)}")
            values = _unzigzag(values, ref)
        f[name] = values.view("<f4").astype(np.float64)
    n = f["p_x"].shape[0]
    ids = _column_numpy(columns["p_id"]) if "p_id" in columns else np.arange(n, dtype=np.int32)
    particles = {"id": ids, **{k[2:]: f[k] for k in _V2_FLOATS[:6]}}
    contacts = {"i": ci, "j": cj, "fn": f["c_fn"], "fn_contact": f["c_fn"] - f["c_fn_bond"],
                "fn_bond": f["c_fn_bond"], "ft": f["c_ft"], "bonded": _column_numpy(columns["c_bonded"])}
    return particles, contacts


def _aligned(data: bytes | memoryview) -> memoryview:
    view = memoryview(data)
    if np.frombuffer(view, np.uint8, count=min(1, len(view))).ctypes.data % 8:
        view = memoryview(bytes(view))  # Arrow buffers must be 8-byte aligned to view them
    return view


def frame_follows(data: bytes | memoryview) -> int | None:
    """The index of the frame a version-3 delta frame follows (None for a whole frame), from the
    message's schema alone."""
    try:
        ref = (pa.ipc.open_stream(pa.py_buffer(_aligned(data))).schema.metadata or {}).get(_DELTA_META)
    except pa.ArrowException:
        return None  # decode_frame reports it
    return None if ref is None else int(ref)


def frame_time(data: bytes | memoryview, where: str) -> float:
    """A frame message's ``t`` (s), without decoding its arrays (any version: ``t`` is stored
    as it is, also in a delta frame)."""
    try:
        return float(pa.ipc.open_stream(pa.py_buffer(_aligned(data))).read_next_batch().column("t")[0].as_py())
    except (pa.ArrowException, KeyError, IndexError, TypeError) as exc:
        raise LogFormatError(f"{where}: bad frame message ({str(exc).splitlines()[0]})") from None


def decode_frame(data: bytes | memoryview, where: str, previous: Frame | None = None) -> Frame:
    """Arrow IPC message -> Frame; arrays are read-only zero-copy views where possible.

    A version-3 delta frame needs ``previous``, the frame read just before it (the one it
    follows); without it, or with another frame, :class:`MissingReference` is raised.
    """
    try:
        batch = pa.ipc.open_stream(pa.py_buffer(_aligned(data))).read_next_batch()
        if batch.num_rows != 1:
            raise LogFormatError(f"{where}: frame message has {batch.num_rows} rows, expected 1")
        schema = batch.schema
        names, meta = schema.names, schema.metadata or {}  # (each .metadata builds a new dict)
        v2 = meta.get(_FRAME_META) in (b"2", b"3")  # same columns
        need = ("index", "t", *_V2_FLOATS, "c_di", "c_dj", "c_bonded") if v2 else ("index", "t", *_P_COLS, *_C_COLS)
        missing = [n for n in need if n not in names]
        if missing:
            raise LogFormatError(f"{where}: frame message lacks column(s) {', '.join(missing)}")
        columns = dict(zip(names, batch.columns))
        ref = meta.get(_DELTA_META)
        if ref is not None:
            try:
                ref = int(ref)
            except ValueError:
                raise LogFormatError(f"{where}: bad frame reference {ref!r}") from None
            if previous is None or previous.index != ref:
                raise MissingReference(where, int(columns["index"][0].as_py()), ref)
        if v2:
            merge = meta.get(_MERGE_META) == b"merge" and ref is not None
            particles, contacts = _decode_v2(columns, where, previous if ref is not None else None, merge)
        else:
            particles = {field: _column_numpy(columns[n]) for n, (field, _) in _P_COLS.items()}
            contacts = {field: _column_numpy(columns[n]) for n, (field, _) in _C_COLS.items()}
        extra = {n: _column_numpy(c) for n, c in columns.items() if n not in (_V2_RESERVED if v2 else _RESERVED)}
        return Frame(index=int(columns["index"][0].as_py()), t=float(columns["t"][0].as_py()),
                     particles=Particles.from_arrays(**particles),
                     contacts=Contacts.from_arrays(**contacts), extra=extra).check()
    except (pa.ArrowException, ValueError, TypeError) as exc:
        if isinstance(exc, LogFormatError):
            raise
        raise LogFormatError(f"{where}: bad frame message ({str(exc).splitlines()[0]})") from None




def scalar_schema_name(cls: type) -> str:
    """Schema name of a scalar channel, e.g. ``slopewatch.ProbeSample``."""
    return f"slopewatch.{cls.__name__}"


def log_time_ns(t: float) -> int:
    """Simulated time (s) -> MCAP log_time (uint64 ns); t < 0 (settling) clamps to 0."""
    if not math.isfinite(t):
        raise ValueError(f"record time must be finite, got {t!r}")
    return max(0, round(t * 1e9))


@dataclasses.dataclass(frozen=True)
class RawMessage:
    """One message as stored: its topic, MCAP ``log_time`` (ns) and undecoded payload.

    :meth:`sim.log.LogFile.raw_messages` gives these and :meth:`sim.log.LogWriter.write_raw`
    copies them byte for byte (recovery), without decoding and re-encoding the frames.
    """

    topic: str
    log_time: int
    data: bytes | memoryview
