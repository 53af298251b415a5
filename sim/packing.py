"""Natural accumulation: the settled, bonded slope pile every run starts from.

The pile is made as the paper's EDEM model was (section 3.1, "natural accumulation"), in two
stages, each cached on disk as an ``.npz`` (read with ``allow_pickle=False``):

1. **bed** -- grains rain in batches from loose, jittered lattices (seeded by ``scenario.seed``
   with numpy's ``default_rng``) into the box across its whole width and settle under gravity
   for ``packing.settle_time`` (or until at rest). The bed is filled a few grain layers higher
   than ``pile.height`` so the carved flat top is a cut through packed grains everywhere.
2. **pile** -- the bed is carved to the designed profile (:meth:`Scenario.surface_y`: flat top
   from the left wall to the crest, face at ``pile.slope_angle_deg`` down to the floor): a grain
   is kept when its centre lies at least one radius inside the profile, so the profile is the
   outer envelope of the grains. The grains within ``pile.fixed_boundary`` of the left, right
   and bottom walls (centre-to-wall distance) are fixed -- the paper's "fixed end constraints";
   without them the bonded body slides and bounces on the floor's contact springs. Pairs within
   ``pile.bond_gap`` of touching are bonded at once (EDEM's bond time, Bonding V2), before the
   unbonded carved face could slump, then the bonded pile settles until its mean grain speed is
   below ``packing.rest_speed`` (at most ``packing.rest_time``).

The strength-reduction factor ``k`` is *not* part of the pile: the pile is packed with the
soil's own strength (k = 1) and ``k`` is applied when a run loads the pile, which is what the
strength reduction method means -- the same slope, its strength divided by k.

Cache keys hash only the fields that change the pile (stage 1: box, grains, pile height,
material, gravity, time-step safety, settling and the seed; stage 2 adds the profile, the fixed
layer, the bond parameters and the rest criterion) plus a fingerprint of the simulator's source,
so plate position, duration, frame interval or ``k`` never force a re-pack and any change to
the physics code does. The packing always uses the automatic time step, so ``run.dt`` (a
per-run choice, e.g. to probe stability) does not enter the key either.

Examples
--------
>>> import numpy as np
>>> from sim.scenario import load_scenario
>>> s = load_scenario("quick")
>>> x = np.array([s.pile.crest_x - 0.01, s.toe_x + 0.01]); y = np.full(2, s.box.y_floor + 0.003)
>>> inside_profile(s, x, y, np.full(2, 0.0015)).tolist()
[True, False]
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import time
import warnings
import zipfile
import zlib
from dataclasses import asdict, dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np

from .scenario import Scenario

#: Bumped when the packing procedure changes in a way the source fingerprint cannot see.
PACKING_FORMAT = 1

#: Grain layers the bed is filled above ``pile.height`` before carving.
BED_EXTRA_LAYERS = 2.0
#: Area fraction the settled bed is assumed to reach when choosing how many grains to drop
#: (measured on settled beds of 3 mm grains: 0.85-0.87; the lower bound keeps the bed tall).
BED_AREA_FRACTION_GUESS = 0.84
#: Lattice spacing of the dropped grains, in diameters (loose: they must not touch).
DROP_SPACING = 1.15
#: Rain starts at most this many box heights above the floor.
RAIN_TOP = 2.0
#: At most this many batches of rain fill the bed.
MAX_RAIN_BATCHES = 8
#: A batch of rain falls for its highest grain's free-fall time to the floor plus this, s.
RAIN_SETTLE_EXTRA = 0.05
#: Settling is checked for rest this often, s of simulated time.
REST_CHECK_INTERVAL = 0.002
#: Settling never stops before this much simulated time, s (lets the first impacts happen).
MIN_SETTLE_TIME = 0.01

#: A batch of rain may take at most this long to fall, s of simulated time: weaker gravity
#: (0 never lets the grains land) is refused rather than packed for ever.
MAX_FALL_TIME = 2.0
#: Settling (``packing.settle_time_s``, ``packing.rest_time_s``) is limited to this, s.
MAX_SETTLE_TIME = 10.0

#: progress(stage, t_simulated_s, t_limit_s, mean_speed_m_s)
PackProgress = Callable[[str, float, float, float], None]


class PackingError(RuntimeError):
    """The pile cannot be built as the scenario asks (message says which value to change)."""


class PileCacheWarning(UserWarning):
    """A cached pile could not be read (cut off, corrupt, foreign); it is rebuilt."""


# --- pure geometry ---------------------------------------------------------------------------


def inside_profile(scenario: Scenario, x: np.ndarray, y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Whether each grain lies inside the designed pile profile with a margin of its radius.

    The profile is the intersection of two half-planes: below the flat top and behind the face
    line through the crest. For a point inside a convex region the distance to its boundary is
    the smallest distance to the bounding lines, so "at least ``r`` inside" is two tests.

    Parameters
    ----------
    scenario : Scenario
    x, y : (N,) float64, m
        Grain centres.
    r : (N,) float64, m
        Grain radii.

    Returns
    -------
    (N,) bool
    """
    top = scenario.pile_top_y
    a = math.radians(scenario.pile.slope_angle_deg)
    below_top = (top - y) >= r
    # signed distance behind the face line (outward normal (sin a, cos a) through the crest)
    behind_face = -((x - scenario.pile.crest_x) * math.sin(a) + (y - top) * math.cos(a)) >= r
    return below_top & behind_face


def boundary_mask(scenario: Scenario, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Grains whose centre is within ``pile.fixed_boundary`` of the left, right or bottom wall.

    With ``fixed_boundary`` = one diameter this is the layer of grains touching (or nearly
    touching) the walls -- the paper's "fixed end constraints".

    Parameters
    ----------
    x, y : (N,) float64, m
        Grain centres.

    Returns
    -------
    (N,) bool
    """
    fb = scenario.pile.fixed_boundary
    if fb <= 0:
        return np.zeros(np.shape(x), dtype=bool)
    box = scenario.box
    return ((x - box.x_min) <= fb) | ((box.x_max - x) <= fb) | ((y - box.y_floor) <= fb)


def drop_lattice(scenario: Scenario, rng: np.random.Generator, y_start: float,
                 n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Loose starting positions of one batch of rain: a jittered square lattice.

    Rows start at ``y_start`` and go up to ``RAIN_TOP`` box heights above the floor (the box is
    open at the top and its walls are unbounded upwards, so rain may start above it); the
    lattice spacing is ``DROP_SPACING`` diameters and each grain is shifted at random by up to
    half the free space, so no two grains touch. The fall and small random velocities
    (set by the caller) break the lattice order. At most ``n_max`` grains, lowest rows first.

    Parameters
    ----------
    y_start : float, m
        Lowest allowed grain bottom.
    n_max : int

    Returns
    -------
    positions : (n, 2) float64, m
    radii : (n,) float64, m
    """
    p = scenario.pile
    d_max = p.particle_diameter * (1 + p.diameter_spread)
    s = DROP_SPACING * d_max
    n_cols = int((scenario.box.width - d_max) // s) + 1
    y_top = scenario.box.y_floor + RAIN_TOP * scenario.box.height
    n_rows = max(0, int((y_top - y_start - d_max) // s) + 1)
    ix, iy = np.meshgrid(np.arange(n_cols), np.arange(n_rows))
    x0 = scenario.box.x_min + d_max / 2 + (scenario.box.width - d_max - (n_cols - 1) * s) / 2
    x = (x0 + ix.ravel() * s)[:n_max]
    y = (y_start + d_max / 2 + iy.ravel() * s)[:n_max]
    n = x.size
    jitter = (s - d_max) / 2
    x = x + rng.uniform(-jitter, jitter, n)
    y = y + rng.uniform(0.0, jitter, n)
    x = np.clip(x, scenario.box.x_min + d_max / 2, scenario.box.x_max - d_max / 2)
    d = p.particle_diameter * (1 + p.diameter_spread * rng.uniform(-1.0, 1.0, n))
    return np.column_stack([x, y]), d / 2


# --- cache keys ------------------------------------------------------------------------------

#: The modules whose source decides the pile: the engine and its kernels, the scenario, this.
_PHYSICS_SOURCES = ("engine.py", "scenario.py", "scenario_toml.py", "packing.py", "kernels/**/*.py")


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """Hash of the simulator's physics source (``_PHYSICS_SOURCES``: engine, kernels, scenario,
    packing).

    Goes into the pile cache keys and the code version written into logs, so a cached pile is
    never reused by a changed engine. Computed once per process: the code that runs is the code
    that was imported.
    """
    h = hashlib.sha256(f"packing-format-{PACKING_FORMAT}".encode())
    root = Path(__file__).parent
    paths = sorted({p for pattern in _PHYSICS_SOURCES for p in root.glob(pattern)})
    for path in paths:
        h.update(path.relative_to(root).as_posix().encode())
        h.update(code_text(path))
    return h.hexdigest()[:12]


def code_text(path: Path) -> bytes:
    """What a module's code says, without its comments, docstrings and layout (a dump of its
    syntax tree), so that editing documentation does not invalidate cached piles and runs."""
    import ast

    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


def code_version() -> str:
    """``"<package version>+src.<fingerprint>"``, e.g. ``"0.1.0+src.0123456789ab"``."""
    try:
        version = metadata.version("slopewatch")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        version = "0+unknown"
    return f"{version}+src.{source_fingerprint()}"


def packing_scenario(scenario: Scenario) -> Scenario:
    """The scenario the pile is packed with: k = 1 and the automatic time step.

    Everything a run may change without re-packing is reset to a fixed value here, so the
    packing cannot depend on it even by accident.
    """
    return replace(scenario, name="packing", strength_reduction=1.0, strength_reduction_rolling=False,
                   strength_reduction_normal=False, plate=type(scenario.plate)(),
                   probe_e=type(scenario.probe_e)(),
                   run=replace(scenario.run, dt=0.0, duration=1.0, frame_interval=0.001))


def _key_fields(scenario: Scenario, stage: str) -> dict:
    s = asdict(packing_scenario(scenario))
    bed = {
        "seed": s["seed"],
        "box": s["box"],
        "grains": {k: s["pile"][k] for k in ("particle_diameter", "diameter_spread", "height")},
        "material": s["material"],
        # the bed is unbonded: of the bonds only what sets the automatic time step (their spring
        # limits) can change it, so beds are shared by scenarios whose bonds differ in strength,
        # damping or softening (only the short bonded rest stage is packed again)
        "bond": {k: s["bond"][k] for k in ("normal_stiffness", "tangential_stiffness", "stiffness_scale", "radius")},
        "settle": {"settle_time": s["packing"]["settle_time"], "rest_speed": s["packing"]["rest_speed"]},
        "run": {k: s["run"][k] for k in ("dt_safety", "gravity")},
    }
    if stage == "bed":
        return bed
    return {"bed": bed, "pile": s["pile"], "packing": s["packing"], "bond": s["bond"]}


def pile_key(scenario: Scenario, stage: str = "pile") -> str:
    """Cache key of a packing stage (``"bed"`` or ``"pile"``): 16 hex digits.

    Hashes the stage's packing-relevant fields (see the module docstring) and
    :func:`source_fingerprint`.

    Examples
    --------
    >>> from sim.scenario import load_scenario
    >>> s = load_scenario("quick")
    >>> pile_key(s) == pile_key(s.with_overrides(plate_position="C", strength_reduction=1.2))
    True
    >>> pile_key(s) == pile_key(s.with_overrides(seed=s.seed + 1))
    False
    >>> from dataclasses import replace
    >>> soft = replace(s, bond=replace(s.bond, softening=1.0, strength_scale=0.5))
    >>> pile_key(soft, "bed") == pile_key(s, "bed"), pile_key(soft) == pile_key(s)
    (True, False)
    """
    if stage not in ("bed", "pile"):
        raise ValueError(f"stage must be 'bed' or 'pile', got {stage!r}")
    blob = json.dumps({"stage": stage, "fields": _key_fields(scenario, stage),
                       "source": source_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def default_cache_dir() -> Path:
    """``$SLOPEWATCH_CACHE/piles`` when that is set, else ``~/.cache/slopewatch/piles``."""
    from . import cache_dir

    return cache_dir("piles")


# --- the packed pile -------------------------------------------------------------------------


@dataclass(frozen=True)
class PackedPile:
    """A settled, bonded pile: the engine state plus facts about how it was made.

    Attributes
    ----------
    state : dict of str -> ndarray
        ``Engine.state()`` of the pile at rest (time reset on loading, see :meth:`engine`).
    key : str
        Cache key (:func:`pile_key`).
    facts : dict
        JSON-able facts: particles, fixed, bonds, mean/max residual speed (m/s), packing
        time (simulated s and wall s), whether it came from the cache.
    """

    state: dict
    key: str
    facts: dict

    @property
    def n_particles(self) -> int:
        return int(self.facts["particles"])

    def engine(self, scenario: Scenario, t: float = 0.0):
        """An :class:`~sim.engine.Engine` on this pile with the run's scenario (k, dt), at time t."""
        from .engine import Engine

        # a copy: the pile is shared by every run started from it and must stay as packed
        engine = Engine.from_state(scenario, {k: v.copy() for k, v in self.state.items()})
        engine.t = float(t)
        return engine

    def save(self, path: Path) -> None:
        """Write atomically as ``.npz`` (plain arrays; facts as a JSON string array)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, _facts=np.array(json.dumps(self.facts, sort_keys=True)),
                     _key=np.array(self.key), **self.state)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> "PackedPile":
        """Read a file written by :meth:`save` (``allow_pickle=False``)."""
        # the file is ours to close: np.load leaves the one it opened open when the zip is corrupt
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        facts = json.loads(str(arrays.pop("_facts")))
        key = str(arrays.pop("_key"))
        return cls(state=arrays, key=key, facts=facts)


def _mean_max_speed(engine) -> tuple[float, float]:
    p = engine.particles()
    speed = np.hypot(p.vx, p.vy)
    return (float(speed.mean()), float(speed.max())) if speed.size else (0.0, 0.0)


def settle(engine, t_limit: float, rest_speed: float, stage: str,
           progress: PackProgress | None = None) -> tuple[float, float, bool]:
    """Advance ``engine`` until its mean grain speed is below ``rest_speed`` or ``t_limit`` s.

    Fixed grains count in the mean (their speed is zero), as in the engine's own view of the
    state. Checks every ``REST_CHECK_INTERVAL`` s of simulated time, never stopping before
    ``MIN_SETTLE_TIME``.

    Returns
    -------
    simulated : float
        Simulated settling time, s.
    mean_speed : float
        Mean grain speed at the end, m/s.
    at_rest : bool
    """
    steps = max(1, int(round(REST_CHECK_INTERVAL / engine.dt)))
    t0 = engine.t
    mean = _mean_max_speed(engine)[0]
    while engine.t - t0 < t_limit - 0.5 * engine.dt:
        n = min(steps, max(1, int(round((t_limit - (engine.t - t0)) / engine.dt))))
        engine.advance(n)
        mean = _mean_max_speed(engine)[0]
        if progress is not None:
            progress(stage, engine.t - t0, t_limit, mean)
        if engine.t - t0 >= MIN_SETTLE_TIME and mean < rest_speed:
            return engine.t - t0, mean, True
    return engine.t - t0, mean, mean < rest_speed


def build_bed(scenario: Scenario, progress: PackProgress | None = None) -> PackedPile:
    """Stage 1: rain grains across the whole box in batches and let them settle (unbonded).

    Each batch fills the space from just above the settled grains to ``RAIN_TOP`` box heights
    (one batch is usually enough), falls
    and settles until nearly at rest; batches go on until the lowest column of the bed is
    ``BED_EXTRA_LAYERS`` grains above ``pile.height`` (the last batch is sized from the area
    fraction reached so far, so little is wasted). The final settling lasts
    ``packing.settle_time`` or until the mean speed is below ``packing.rest_speed``.
    """
    from .engine import Engine

    s = packing_scenario(scenario)
    for name, value in (("packing.settle_time_s", s.packing.settle_time), ("packing.rest_time_s", s.packing.rest_time)):
        if value > MAX_SETTLE_TIME:
            raise PackingError(f"{name} = {value:g}: settling is limited to {MAX_SETTLE_TIME:g} s")
    wall0 = time.perf_counter()
    rng = np.random.default_rng(s.seed)
    d = s.pile.particle_diameter
    target = s.pile_top_y + BED_EXTRA_LAYERS * d
    grain_area = math.pi * (d / 2) ** 2 * (1 + s.pile.diameter_spread**2 / 3)
    pos = np.zeros((0, 2))
    vel = np.zeros((0, 2))
    omega = np.zeros(0)
    radii = np.zeros(0)
    lowest = s.box.y_floor
    simulated = 0.0
    for batch in range(MAX_RAIN_BATCHES):
        filled = (lowest - s.box.y_floor) * s.box.width
        fraction = radii.size * grain_area / filled if filled > 0 else BED_AREA_FRACTION_GUESS
        need = int(math.ceil(1.05 * (target - lowest) * s.box.width * fraction / grain_area))
        y_start = float((pos[:, 1] + radii).max()) + 0.2 * d if radii.size else s.box.y_floor
        new_pos, new_r = drop_lattice(s, rng, y_start, need)
        if new_r.size == 0:
            raise PackingError(f"pile.height_mm = {s.pile.height * 1e3:g}: the box is too low to rain enough "
                               f"grains for it; lower the pile")
        pos = np.vstack([_inside_walls(s, pos, radii), new_pos])
        radii = np.concatenate([radii, new_r])
        # small random velocities break the lattice symmetry during the fall
        vel = np.vstack([vel, rng.normal(0.0, 0.01, new_pos.shape)])
        omega = np.concatenate([omega, np.zeros(new_r.size)])
        # free-fall time of the batch's highest grain to the floor: an upper bound for all
        fall = math.sqrt(2 * max(float(new_pos[:, 1].max()) - s.box.y_floor, d) / max(s.run.gravity, 1e-300))
        if fall > MAX_FALL_TIME:
            raise PackingError(f"run.gravity_m_s2 = {s.run.gravity:g}: the rained grains would take "
                               f"{fall:.3g} s to fall (at most {MAX_FALL_TIME:g} s); packing needs gravity")
        engine = Engine(s, pos, radii, velocities=vel, omega=omega, t=simulated)
        # every batch falls its full time: the mean speed of the whole bed would call a batch
        # landed while its grains are still in the air
        dt_sim, mean, at_rest = settle(engine, fall + RAIN_SETTLE_EXTRA, 0.0, f"rain {batch + 1}", progress)
        simulated += dt_sim
        p = engine.particles()
        pos, vel, omega, radii = np.column_stack([p.x, p.y]), np.column_stack([p.vx, p.vy]), p.omega, p.radius
        lowest = _lowest_column_top(s, p.x, p.y, p.radius)
        if lowest >= target:
            break
    dt_sim, mean, at_rest = settle(engine, s.packing.settle_time, s.packing.rest_speed, "settle", progress)
    simulated += dt_sim
    p = engine.particles()
    facts = {"stage": "bed", "particles": len(p), "settle_time_s": simulated, "mean_speed_m_s": mean,
             "at_rest": bool(at_rest), "dt_s": engine.dt, "wall_s": time.perf_counter() - wall0,
             "rain_batches": batch + 1, "bed_top_min_m": _lowest_column_top(s, p.x, p.y, p.radius)}
    return PackedPile(state=engine.state(), key=pile_key(scenario, "bed"), facts=facts)


def _inside_walls(s: Scenario, pos: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Positions moved out of the walls and floor by their contact overlap (a new Engine
    rejects grains crossing a wall; settled grains press into the floor by ~0.5 um)."""
    out = pos.copy()
    out[:, 0] = np.clip(out[:, 0], s.box.x_min + radii, s.box.x_max - radii)
    out[:, 1] = np.maximum(out[:, 1], s.box.y_floor + radii)
    return out


def _lowest_column_top(s: Scenario, x: np.ndarray, y: np.ndarray, r: np.ndarray) -> float:
    """Lowest grain-top height over one-diameter columns across the box, m (bed flatness)."""
    d = s.pile.particle_diameter
    # columns of about one diameter between the centres' extreme positions, so none is empty
    lo, hi = s.box.x_min + d / 2, s.box.x_max - d / 2
    edges = np.linspace(lo, hi, max(2, int((hi - lo) // d) + 1))
    col = np.clip(np.digitize(x, edges) - 1, 0, edges.size - 2)
    tops = np.full(edges.size - 1, s.box.y_floor)
    np.maximum.at(tops, col, y + r)
    return float(tops.min())


def build_pile(scenario: Scenario, progress: PackProgress | None = None, *,
               bed: PackedPile | None = None) -> PackedPile:
    """Stage 2 (and stage 1 unless ``bed`` is given): carve, fix, bond, settle to rest.

    Parameters
    ----------
    scenario : Scenario
    progress : callable, optional
        ``progress(stage, t_simulated, t_limit, mean_speed)`` after every rest check.
    bed : PackedPile, optional
        A stage-1 bed of this scenario (from the cache); built when not given.

    Returns
    -------
    PackedPile

    Raises
    ------
    PackingError
        The settled bed is lower than the pile's flat top, so the top cannot be carved.
    """
    from .engine import Engine

    s = packing_scenario(scenario)
    wall0 = time.perf_counter()
    if bed is None:
        bed = build_bed(scenario, progress)
    if bed.facts["bed_top_min_m"] < s.pile_top_y:
        raise PackingError(
            f"pile.height_mm = {s.pile.height * 1e3:g}: the settled bed reaches only "
            f"{(bed.facts['bed_top_min_m'] - s.box.y_floor) * 1e3:.1f} mm; lower the pile")
    bed_pos, bed_r = bed.state["positions"], bed.state["radii"]
    keep = inside_profile(s, bed_pos[:, 0], bed_pos[:, 1], bed_r)
    pos = _inside_walls(s, bed_pos[keep], bed_r[keep])
    radii = bed_r[keep]
    fixed = boundary_mask(s, pos[:, 0], pos[:, 1])
    # velocities start at zero: the bed was at rest and the removed grains' pressure is gone
    engine = Engine(s, pos, radii, fixed=fixed)
    n_bonds = engine.form_bonds(s.pile.bond_gap)
    simulated, mean, at_rest = settle(engine, s.packing.rest_time, s.packing.rest_speed, "rest", progress)
    mean, vmax = _mean_max_speed(engine)
    intact, broken_t, broken_s = engine.bond_tally()
    facts = {
        "stage": "pile", "particles": int(keep.sum()), "fixed": int(fixed.sum()),
        "bonds_formed": int(n_bonds), "bonds_intact": int(intact),
        "bonds_broken_while_settling": int(broken_t + broken_s),
        "mean_speed_m_s": mean, "max_speed_m_s": vmax, "at_rest": bool(at_rest),
        "rest_time_s": simulated, "settle_time_s": bed.facts["settle_time_s"],
        "bed_particles": bed.facts["particles"], "dt_s": engine.dt,
        "wall_s": time.perf_counter() - wall0,  # this call (includes the bed when built here)
        "bed_wall_s": bed.facts["wall_s"],
        "top_y_m": float((pos[:, 1] + radii).max()) if radii.size else float("nan"),
    }
    return PackedPile(state=engine.state(), key=pile_key(scenario, "pile"), facts=facts)


def load_or_build_pile(scenario: Scenario, cache_dir: str | Path | None = None,
                       progress: PackProgress | None = None) -> PackedPile:
    """The scenario's pile from the cache, building (and caching) what is missing.

    Parameters
    ----------
    scenario : Scenario
    cache_dir : path, optional
        Defaults to :func:`default_cache_dir`.
    progress : callable, optional
        See :func:`build_pile`.

    Returns
    -------
    PackedPile
        ``facts["cached"]`` tells whether the pile was read from the cache.
    """
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    pile_path = cache / f"pile-{pile_key(scenario, 'pile')}.npz"
    pile = _load_cached(pile_path, pile_key(scenario, "pile"))
    if pile is not None:
        return replace(pile, facts={**pile.facts, "cached": True, "path": str(pile_path)})
    bed_path = cache / f"bed-{pile_key(scenario, 'bed')}.npz"
    bed = _load_cached(bed_path, pile_key(scenario, "bed"))
    if bed is None:
        bed = build_bed(scenario, progress)
        bed.save(bed_path)
    pile = build_pile(scenario, progress, bed=bed)
    pile.save(pile_path)
    return replace(pile, facts={**pile.facts, "cached": False, "path": str(pile_path)})


def _load_cached(path: Path, key: str) -> PackedPile | None:
    """A cached pile or bed, or None when there is none or it cannot be used.

    A file that fails to load (cut off, a flipped byte, not ours) or holds another key is
    reported with a :class:`PileCacheWarning` naming it, and then rebuilt by the caller.
    """
    if not path.exists():
        return None
    try:
        pile = PackedPile.load(path)
        if pile.key != key:
            raise ValueError(f"it holds pile {pile.key}, not {key}")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        warnings.warn(PileCacheWarning(f"{path}: unreadable cached pile ({reason}); rebuilding it"), stacklevel=3)
        return None
    return pile
