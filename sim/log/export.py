"""Exporting a log's frames as Parquet tables (particles and contacts, SI units)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import pyarrow as pa

from ..frame import CONTACT_FIELDS, PARTICLE_FIELDS, Frame
from .logfile import LogFile

__all__ = ["export_parquet"]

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
    writers = {k: pq.ParquetWriter(paths[k], schemas[k]) for k in paths}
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
    return {"particles": str(paths["particles"]), "contacts": str(paths["contacts"]),
            "frames": kept, "particle_rows": rows["particles"], "contact_rows": rows["contacts"]}
