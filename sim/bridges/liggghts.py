"""LIGGGHTS bridge: atom and pair dumps of a LIGGGHTS 3.8 run -> a slopewatch frame log.

What it reads (one snapshot per file, ``*`` in the name being the step, as LIGGGHTS writes
``dump ... atoms.*.dump``; a file holding several snapshots is read too):

* **atom dumps**, ``dump custom`` with at least ``id x y z vx vy vz omegax omegay omegaz radius``
  (any order, more columns ignored);
* **pair dumps**, ``dump local`` of ``compute pair/gran/local id pos force``: its 12 columns
  ``c_<name>[1..12]`` are, as LIGGGHTS 3.8 writes them, pos1 xyz, pos2 xyz, id1, id2, the
  periodic flag, and the force on atom 1 xyz. Named columns ``x1 y1 z1 x2 y2 z2 id1 id2
  periodic fx fy fz`` (any order) are read too.

The column layout comes from each file's ``ITEM: ATOMS`` / ``ITEM: ENTRIES`` header, never
from fixed positions; a layout it cannot read is refused with one line naming the column.

Conversion (SI in, SI out):

* the slope lies in a vertical plane, ``--plane xz`` (gravity along -z, the default) or
  ``xy``: slopewatch's ``(x, y)`` are LIGGGHTS ``(x, z)`` (or ``(x, y)``), and ``omega`` is
  the spin about the axis out of that plane, ``-omegay`` (or ``omegaz``), so that it is
  counter-clockwise positive in the slopewatch plane;
* particle ids are mapped to 0..N-1 in the order of the first atom dump's rows (a grain that
  appears later gets the next id);
* ``t = step x timestep``; frames are numbered from 0 in step order;
* the force is split along the branch vector ``n = (pos1 - pos2) / |pos1 - pos2|`` (the
  minimum image across a periodic boundary when the periodic flag is set): ``fn = F . n`` is
  positive when atom 1 is pushed away from atom 2, i.e. in compression, which is the
  simulator's sign convention; ``ft = |F - fn n|``. The pair dump carries no bond state, so
  ``bonded = 0``, ``fn_contact = max(fn, 0)`` and a tensile (cohesive) remainder goes into
  ``fn_bond``, keeping ``fn = fn_contact + fn_bond`` and ``fn_contact >= 0``;
* a pair is kept when the spheres overlap (``r1 + r2 >= |pos1 - pos2|``) or its force is not
  zero; a pair written twice (by two processors) is kept once; pairs are written ``i < j``;
* probe E: the grains within ``probe_e.radius`` of point E in the first frame, as the
  simulator does (:func:`sim.run.probe_members`); their mean velocity is written per frame.

Geometry (regions and probe E come from it): ``scenario`` given (``--scenario``): its box,
pile and probe E, and the coordinates are used as LIGGGHTS has them (build the LIGGGHTS input
in the scenario's frame: origin at the box centre). Not given: :func:`infer_scenario` reads
the pile from the first frame (box from the dump's bounds, shifted so its centre is the
origin; grain diameter the median; flat top, crest and face angle from the surface profile).
The plate is not in the dumps; a foreign log has no plate channel.

Follow (``--follow``): a dump is complete when a dump of a later step exists (atoms and pairs
both), or when the run has ended; the run has ended when neither a dump nor the LIGGGHTS log
(``log.liggghts`` in the dump folder) has changed for ``idle`` seconds. The last dump is
converted then only if it parses whole; a cut one is dropped with a warning.
"""

from __future__ import annotations

import glob
import math
import os
import re
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..frame import Contacts, Frame, Particles, ProbeSample, RunEnd
from ..scenario import Box, Pile, ProbeE, Scenario

__all__ = ["DumpError", "Snapshot", "infer_scenario", "read_dump", "write_log"]

ATOM_COLUMNS = ("id", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz", "radius")
#: compute pair/gran/local "pos id force" in LIGGGHTS 3.8's order
PAIR_COLUMNS = ("x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz")
PLANES = ("xz", "xy")


class DumpError(ValueError):
    """A dump file cannot be read; the message names the file and the line or column."""


@dataclass(frozen=True)
class Snapshot:
    """One ``ITEM: TIMESTEP`` block of a dump: ``data`` is ``(rows, columns)`` float64.

    ``bounds`` is ``(3, 2)`` m (lo, hi per axis), ``periodic`` ``(3,)`` bool.
    """

    path: str
    step: int
    bounds: np.ndarray
    periodic: np.ndarray
    columns: tuple[str, ...]
    data: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


class _Incomplete(DumpError):
    """The file ends inside a snapshot (still being written, or cut)."""


def read_dump(path: str | os.PathLike) -> list[Snapshot]:
    """Every snapshot of one LAMMPS/LIGGGHTS text dump, in file order."""
    path = str(path)
    with open(path, encoding="ascii", errors="replace") as f:
        lines = f.read().splitlines()
    out: list[Snapshot] = []
    k = 0

    def need(tag: str) -> None:
        if k >= len(lines):
            raise _Incomplete(f"{path}: ends before ITEM: {tag} (line {k + 1}): still being written or cut")
        if not lines[k].startswith(f"ITEM: {tag}"):
            raise DumpError(f"{path}: line {k + 1}: expected 'ITEM: {tag}', got {lines[k][:40]!r}")

    while k < len(lines):
        if not lines[k].strip():
            k += 1
            continue
        need("TIMESTEP")
        try:
            step = int(lines[k + 1])
            k += 2
            need("NUMBER OF")
            rows = int(lines[k + 1])
            k += 2
            need("BOX BOUNDS")
            flags = lines[k].split()[3:6]
            bounds = np.array([[float(v) for v in lines[k + 1 + a].split()[:2]] for a in range(3)])
            k += 4
        except IndexError:
            raise _Incomplete(f"{path}: ends inside a header (line {k + 1})") from None
        except ValueError:
            raise DumpError(f"{path}: line {k + 2}: not a number in the header") from None
        if k >= len(lines):
            raise _Incomplete(f"{path}: ends before the column header (line {k + 1})")
        head = lines[k].split()
        if head[:2] not in (["ITEM:", "ATOMS"], ["ITEM:", "ENTRIES"]):
            raise DumpError(f"{path}: line {k + 1}: expected 'ITEM: ATOMS ...' or 'ITEM: ENTRIES ...'")
        columns = tuple(head[2:])
        body = lines[k + 1:k + 1 + rows]
        if len(body) < rows:
            raise _Incomplete(f"{path}: step {step}: {len(body)} of {rows} rows (still being written or cut)")
        try:
            data = np.array([[float(v) for v in line.split()] for line in body], dtype=np.float64)
        except ValueError:
            raise DumpError(f"{path}: step {step}: a row that is not numbers") from None
        data = data.reshape(rows, -1) if rows else np.zeros((0, len(columns)))
        if data.shape[1] != len(columns):
            raise DumpError(f"{path}: step {step}: rows have {data.shape[1]} values, "
                            f"the header names {len(columns)} columns")
        out.append(Snapshot(path, step, bounds, np.array([f == "pp" for f in flags] + [False] * (3 - len(flags))),
                            columns, data))
        k += 1 + rows
    return out


def _atom_columns(s: Snapshot) -> None:
    for name in ATOM_COLUMNS:
        if name not in s.columns:
            hint = next((c for c in s.columns if c.rstrip("su") == name and c != name), None)
            why = f"column {hint!r} (scaled or unwrapped) cannot be read" if hint else f"no column {name!r}"
            raise DumpError(f"{s.path}: atom dump: {why}; dump custom ... {' '.join(ATOM_COLUMNS)}")


def _pair_layout(s: Snapshot) -> Snapshot:
    """The pair snapshot with its columns renamed to :data:`PAIR_COLUMNS` (from the header)."""
    if set(PAIR_COLUMNS) <= set(s.columns):
        return s
    what = ("compute pair/gran/local 'pos id force' writes 12 columns c_NAME[1..12]: "
            "pos1 xyz, pos2 xyz, id1 id2 periodic, force xyz")
    names: list[str] = []
    compute = None
    for k, col in enumerate(s.columns):
        m = re.fullmatch(r"c_([^\[\]]+)\[(\d+)\]", col)
        if m is None or int(m.group(2)) != k + 1 or (compute is not None and m.group(1) != compute):
            raise DumpError(f"{s.path}: pair dump column {col!r} cannot be read: {what}")
        compute = m.group(1)
        if k >= len(PAIR_COLUMNS):
            raise DumpError(f"{s.path}: pair dump column {col!r} cannot be read: {what} "
                            "(more keywords than id pos force?)")
        names.append(PAIR_COLUMNS[k])
    if len(names) < len(PAIR_COLUMNS):
        missing = f"c_{compute}[{len(names) + 1}]" if compute else PAIR_COLUMNS[0]
        raise DumpError(f"{s.path}: pair dump has no column {missing!r}: {what}")
    return replace(s, columns=tuple(names))


class _Converter:
    """Turns (atom snapshot, pair snapshot) pairs into frames; holds the id map and probe E."""

    def __init__(self, timestep: float, plane: str, scenario: Scenario | None):
        if not timestep > 0 or not math.isfinite(timestep):
            raise ValueError(f"timestep must be a positive number of seconds, got {timestep}")
        if plane not in PLANES:
            raise ValueError(f"plane must be one of {', '.join(PLANES)}, got {plane!r}")
        self.timestep = timestep
        self.axes = ("x", "z") if plane == "xz" else ("x", "y")
        self.spin = ("omegay", -1.0) if plane == "xz" else ("omegaz", 1.0)
        self.scenario = scenario
        self.shift = np.zeros(2)
        self.ids: dict[int, int] = {}
        self.probe: np.ndarray | None = None
        self.index = 0

    def _map(self, raw: np.ndarray, path: str, what: str, grow: bool) -> np.ndarray:
        out = np.empty(len(raw), dtype=np.int64)
        for k, v in enumerate(raw.astype(np.int64).tolist()):
            if v not in self.ids:
                if not grow:
                    raise DumpError(f"{path}: {what} names atom id {v}, which no atom dump of that step has")
                self.ids[v] = len(self.ids)
            out[k] = self.ids[v]
        return out

    def frame(self, atoms: Snapshot, pairs: Snapshot) -> tuple[Frame, ProbeSample]:
        _atom_columns(atoms)
        pairs = _pair_layout(pairs)
        a, b = self.axes
        col = atoms.column
        first = self.index == 0
        if first and self.scenario is None:
            centre = atoms.bounds.mean(axis=1)
            self.shift = np.array([centre["xyz".index(a)], centre["xyz".index(b)]])
        gid = self._map(col("id"), atoms.path, "atom dump", grow=True)
        order = np.argsort(gid)
        gid = gid[order]
        x, y = col(a)[order] - self.shift[0], col(b)[order] - self.shift[1]
        particles = Particles.from_arrays(
            id=gid, x=x, y=y, vx=col("v" + a)[order], vy=col("v" + b)[order],
            omega=self.spin[1] * col(self.spin[0])[order], radius=col("radius")[order])
        if first:
            if self.scenario is None:
                self.scenario = infer_scenario(particles, atoms, self.axes, self.shift)
            from ..run import probe_members

            self.probe = particles.id[probe_members(self.scenario, x, y)]
        t = atoms.step * self.timestep
        frame = Frame(self.index, t, particles, self._contacts(pairs, particles, atoms))
        self.index += 1
        row = np.full(int(gid.max()) + 1, -1, dtype=np.int64)
        row[gid] = np.arange(len(gid))
        members = row[self.probe]
        members = members[members >= 0]
        probe = ProbeSample(t=t, vx=float(particles.vx[members].mean()) if len(members) else math.nan,
                            vy=float(particles.vy[members].mean()) if len(members) else math.nan,
                            n=int(len(members)))
        return frame, probe

    def _contacts(self, pairs: Snapshot, particles: Particles, atoms: Snapshot) -> Contacts:
        col = pairs.column
        i = self._map(col("id1"), pairs.path, "pair dump", grow=False)
        j = self._map(col("id2"), pairs.path, "pair dump", grow=False)
        branch = np.column_stack([col(c + "1") - col(c + "2") for c in "xyz"])
        periodic = col("periodic") != 0
        if periodic.any():
            length = atoms.bounds[:, 1] - atoms.bounds[:, 0]
            wrap = np.where(atoms.periodic, length, np.inf)
            branch[periodic] -= np.round(branch[periodic] / wrap) * np.where(np.isfinite(wrap), wrap, 0)
        dist = np.linalg.norm(branch, axis=1)
        force = np.column_stack([col("f" + c) for c in "xyz"])
        radius = np.zeros(int(particles.id.max()) + 1)
        radius[particles.id] = particles.radius
        touching = (radius[i] + radius[j] >= dist) | (np.abs(force).sum(axis=1) > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = branch / dist[:, None]
        fn = np.einsum("ij,ij->i", force, n)
        ft = np.linalg.norm(force - fn[:, None] * n, axis=1)
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        keep = touching & (lo != hi) & np.isfinite(fn)
        key = lo[keep] * (len(radius) + 1) + hi[keep]
        _, first = np.unique(key, return_index=True)  # sorted by (i, j), each pair once
        sel = np.flatnonzero(keep)[first]
        fn, ft = fn[sel], ft[sel]
        fn_contact = np.maximum(fn, 0.0)
        return Contacts.from_arrays(i=lo[sel], j=hi[sel], fn=fn, fn_contact=fn_contact,
                                    fn_bond=fn - fn_contact, ft=ft, bonded=np.zeros(len(sel)))


def infer_scenario(particles: Particles, atoms: Snapshot, axes: tuple[str, str] = ("x", "z"),
                   shift: np.ndarray | None = None) -> Scenario:
    """A scenario whose geometry is the first frame's pile (for regions and probe E).

    Box: the dump's bounds in the slope plane (centred). Grain diameter: the median. Surface
    profile: per column one grain diameter wide, the highest grain top. Flat top: the highest
    top; crest: the right end of the columns within one diameter of it (the face falls to the
    right, as in the paper); face angle: the least-squares slope of the profile from the crest
    down to one diameter above the floor. Probe E: at the crest, radius two grain diameters.
    """
    shift = np.zeros(2) if shift is None else shift
    ka, kb = "xyz".index(axes[0]), "xyz".index(axes[1])
    (x0, x1), (y0, y1) = atoms.bounds[ka] - shift[0], atoms.bounds[kb] - shift[1]
    box = Box(width=float(x1 - x0), height=float(y1 - y0))
    x, y, r = particles.x, particles.y, particles.radius
    if len(x) < 3:
        raise DumpError(f"{atoms.path}: {len(x)} grains: too few to read a pile from")
    d = float(np.median(2 * r))
    floor = box.y_floor
    cols = np.floor((x - x.min()) / d).astype(np.int64)
    tops = np.full(cols.max() + 1, -np.inf)
    np.maximum.at(tops, cols, y + r)
    centres = x.min() + (np.arange(len(tops)) + 0.5) * d
    filled = np.isfinite(tops)
    top = float(tops[filled].max())
    flat = np.flatnonzero(filled & (tops >= top - d))
    crest_col = int(flat.max())
    crest_x = float(centres[crest_col] + d / 2)
    face = np.flatnonzero(filled & (np.arange(len(tops)) > crest_col) & (tops > floor + d))
    angle = 90.0
    if len(face) >= 2:
        slope = np.polyfit(centres[face], tops[face], 1)[0]
        angle = float(np.degrees(np.arctan(-slope))) if slope < 0 else 90.0
    angle = min(max(angle, 1.0), 89.0)
    pile = Pile(particle_diameter=d, height=top - floor, crest_x=min(crest_x, box.x_max - d),
                slope_angle_deg=angle)
    # the plate is not in the dumps: no named position, at rest, at the crest
    plate = replace(Scenario().plate, position=None, x=pile.crest_x, speed=0.0)
    return Scenario(name="liggghts", box=box, pile=pile, plate=plate, probe_e=ProbeE(radius=2 * d))


def _with_run(scenario: Scenario, steps: list[int], timestep: float) -> dict:
    """The scenario as the log stores it: the run's time step and frame interval from the dumps."""
    d = scenario.to_dict()
    d["run"]["dt"] = timestep
    gaps = np.diff(sorted(set(steps)))
    if len(gaps):
        d["run"]["frame_interval"] = float(gaps.min()) * timestep
        d["run"]["duration"] = float(max(steps) - min(steps)) * timestep
    return d


def _step_of(path: str, pattern: str) -> int:
    """The number the ``*`` of ``pattern`` stands for in ``path`` (files sort by it)."""
    head, _, tail = os.path.basename(pattern).partition("*")
    name = os.path.basename(path)
    middle = name[len(head):len(name) - len(tail) if tail else None]
    return int(middle) if middle.isdigit() else -1


def _files(folder: Path, pattern: str) -> list[str]:
    paths = glob.glob(str(folder / pattern))
    return sorted(paths, key=lambda p: (_step_of(p, pattern), p))


def _snapshots(paths: list[str]) -> dict[int, Snapshot]:
    out: dict[int, Snapshot] = {}
    for p in paths:
        for s in read_dump(p):
            out[s.step] = s
    return out


def write_log(source: str | os.PathLike, out: str | os.PathLike, scenario: Scenario | None = None, *,
              timestep: float, atoms: str = "atoms.*.dump", pairs: str = "pairs.*.dump",
              plane: str = "xz", follow: bool = False, idle: float = 30.0, poll: float = 0.2,
              code_version: str = "liggghts-bridge",
              on_frame: Callable[[Frame], None] | None = None) -> int:
    """Convert the LIGGGHTS dumps in folder ``source`` into the frame log ``out``.

    Parameters
    ----------
    source : folder holding the dumps
    out : path of the log (written as the dumps are converted; a live monitor can follow it)
    scenario : Scenario, optional
        Geometry for regions and probe E; default :func:`infer_scenario` of the first frame.
    timestep : float, s
        LIGGGHTS's ``timestep``; ``t = step x timestep``.
    atoms, pairs : glob patterns inside ``source``
    plane : {"xz", "xy"}
        The vertical plane the slope lies in.
    follow : bool
        Keep converting dumps as they appear (the rule is in the module docstring).
    idle : float, s
        With ``follow``: the run has ended after this long without a new dump or log line.
    on_frame : callable, optional
        Called with each frame written.

    Returns
    -------
    int, frames written.
    """
    from ..log import LogWriter

    folder = Path(source)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder of LIGGGHTS dumps")
    conv = _Converter(timestep, plane, scenario)
    done: set[int] = set()
    writer: LogWriter | None = None
    last_change = time.monotonic()
    seen: tuple = ()
    status, message = "finished", ""

    steps: list[int] = []  # the steps known when the first frame is written

    def emit(a: Snapshot, p: Snapshot) -> None:
        nonlocal writer
        frame, probe = conv.frame(a, p)
        if writer is None:
            writer = LogWriter(out, _with_run(conv.scenario, steps, timestep), code_version)
        writer.write_frame(frame)
        writer.write_probe(probe)
        if on_frame is not None:
            on_frame(frame)

    def ready(atom_paths, pair_paths, final: bool) -> Iterator[tuple[Snapshot, Snapshot]]:
        a_steps = {_step_of(q, atoms): q for q in atom_paths}
        p_steps = {_step_of(q, pairs): q for q in pair_paths}
        both = sorted(set(a_steps) & set(p_steps) - done)
        latest = max(both) if both else None
        for step in both:
            if step == latest and not final:
                return  # complete only once a later dump exists or the run has ended
            try:
                a_snaps, p_snaps = _snapshots([a_steps[step]]), _snapshots([p_steps[step]])
            except _Incomplete as exc:
                if final:
                    warnings.warn(f"{exc}; dropped", UserWarning, stacklevel=2)
                    done.add(step)
                    continue
                return
            done.add(step)
            for s in sorted(set(a_snaps) & set(p_snaps)):
                yield a_snaps[s], p_snaps[s]

    try:
        if not follow:
            atom_paths, pair_paths = _files(folder, atoms), _files(folder, pairs)
            if not atom_paths:
                raise ValueError(f"{folder}: no atom dumps match {atoms!r}")
            if not pair_paths:
                raise ValueError(f"{folder}: no pair dumps match {pairs!r}")
            a_all, p_all = _snapshots(atom_paths), _snapshots(pair_paths)
            steps[:] = sorted(a_all)
            for step in sorted(set(a_all) | set(p_all)):
                if step not in p_all:
                    raise DumpError(f"{a_all[step].path}: step {step} has no pair dump ({pairs})")
                if step not in a_all:
                    raise DumpError(f"{p_all[step].path}: step {step} has no atom dump ({atoms})")
                emit(a_all[step], p_all[step])
        else:
            log_file = folder / "log.liggghts"
            while True:
                atom_paths, pair_paths = _files(folder, atoms), _files(folder, pairs)
                state = (tuple(atom_paths), tuple(pair_paths),
                         log_file.stat().st_size if log_file.exists() else -1)
                if state != seen:
                    seen, last_change = state, time.monotonic()
                final = time.monotonic() - last_change >= idle
                steps[:] = sorted(_step_of(q, atoms) for q in atom_paths)
                for a, p in ready(atom_paths, pair_paths, final):
                    emit(a, p)
                if final:
                    break
                time.sleep(poll)
        if writer is None:
            raise ValueError(f"{folder}: no dump pair to convert ({atoms}, {pairs})")
    except BaseException as exc:
        status, message = "error", f"{type(exc).__name__}: {exc}".splitlines()[0]
        if writer is not None:
            writer.finish(RunEnd(t=writer.t, frames=writer.frames, status=status, message=message))
        raise
    writer.finish(RunEnd(t=writer.t, frames=writer.frames, status=status, message=message))
    return writer.frames
