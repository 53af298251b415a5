"""ParaView export: grains and contacts of every N-th frame as VTK XML files and a ``.pvd`` series.

Written with meshio (the well-kept writer the house agreed on): per kept frame ``k``

* ``grains_<k>.vtu``: one vertex cell per grain at ``(x, y, 0)`` m, point data ``id``,
  ``radius`` (m), ``velocity`` (3-vector, m/s), ``speed`` (m/s), ``displacement``
  (3-vector from the first frame, m), ``region`` (index into the region names, -1 none);
* ``contacts_<k>.vtu``: the same points, one line cell per contact ``i-j``, cell data ``fn``
  (N, + compression), ``fn_contact``, ``fn_bond``, ``ft`` (N) and ``bonded`` (0/1);
* ``<name>.pvd``: the time series (``timestep`` = t in s, part 0 grains, part 1 contacts),
  which ParaView opens in one step; the region names are in a comment at its top.

meshio writes unstructured grids, not polydata; ParaView treats them alike (Glyph with
``radius`` for the grains, Tube for the contacts). The ``.pvd`` collection is five lines of
XML that meshio has no writer for, so it is written here.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable
from xml.sax.saxutils import quoteattr

import numpy as np

from monitor.regions import RegionLayout
from sim.log import LogFile

from .frames import FrameView, frame_views

__all__ = ["export_vtk", "grains_mesh", "contacts_mesh"]


def _xyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.column_stack((a, b, np.zeros_like(a)))


def grains_mesh(view: FrameView):
    """The grains of one frame as a ``meshio.Mesh`` of vertex cells (fields: module docstring)."""
    import meshio

    p = view.frame.particles
    n = len(p)
    return meshio.Mesh(
        _xyz(p.x, p.y), [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
        point_data={"id": p.id.astype(np.int32), "radius": p.radius,
                    "velocity": _xyz(p.vx, p.vy), "speed": view.speed,
                    "displacement": _xyz(view.displacement[:, 0], view.displacement[:, 1]),
                    "region": view.region})


def contacts_mesh(view: FrameView):
    """The contacts of one frame as a ``meshio.Mesh`` of line cells over the grain points."""
    import meshio

    p, c = view.frame.particles, view.frame.contacts
    # contacts name ids; the points are in frame order
    row = np.full(int(p.id.max()) + 1 if len(p) else 0, -1, dtype=np.int64)
    row[p.id] = np.arange(len(p))
    lines = np.column_stack((row[c.i], row[c.j])) if len(c) else np.zeros((0, 2), np.int64)
    if (lines < 0).any():
        raise ValueError(f"frame {view.frame.index}: a contact names a particle id the frame does not have")
    return meshio.Mesh(
        _xyz(p.x, p.y), [("line", lines)],
        cell_data={"fn": [c.fn], "fn_contact": [c.fn_contact], "fn_bond": [c.fn_bond],
                   "ft": [c.ft], "bonded": [c.bonded.astype(np.int32)]})


def export_vtk(log: LogFile, layout: RegionLayout, out_dir: str | os.PathLike, every: int = 1,
               progress: Callable[[int], None] | None = None, binary: bool = True) -> dict[str, Any]:
    """Write the VTK series of a log's frames into ``out_dir``.

    Parameters
    ----------
    log : LogFile
    layout : RegionLayout
        The regions the ``region`` field indexes (the monitor's default for the log's scenario).
    out_dir : folder (created if missing)
    every : int
        Keep every ``every``-th frame.
    progress : callable, optional
        Called with 1 per frame read.
    binary : bool
        Compressed binary (smaller) or ASCII (readable) data arrays.

    Returns
    -------
    dict: ``pvd`` path, ``frames`` kept, ``bytes`` written, ``seconds`` taken, ``regions``.
    """
    import meshio

    started = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(getattr(log, "path", "frames")).stem or "frames"
    entries: list[str] = []
    size = 0

    def counted(frames):
        for f in frames:
            if progress is not None:
                progress(1)
            yield f

    for view in frame_views(counted(log.frames()), layout, every):
        k = view.frame.index
        for part, (name, mesh) in enumerate((("grains", grains_mesh(view)), ("contacts", contacts_mesh(view)))):
            fname = f"{name}_{k:06d}.vtu"
            meshio.write(out / fname, mesh, file_format="vtu", binary=binary)
            size += (out / fname).stat().st_size
            entries.append(f'    <DataSet timestep="{view.frame.t!r}" part="{part}" file={quoteattr(fname)}/>')
    names = ", ".join(f"{k}={n}" for k, n in enumerate(layout.names))
    pvd = out / f"{stem}.pvd"
    pvd.write_text('<?xml version="1.0"?>\n'
                   f"<!-- slopewatch: part 0 grains, part 1 contacts; region {names}, -1 none -->\n"
                   '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                   "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    size += pvd.stat().st_size
    return {"pvd": str(pvd), "frames": len(entries) // 2, "bytes": size,
            "seconds": time.perf_counter() - started, "regions": list(layout.names)}
