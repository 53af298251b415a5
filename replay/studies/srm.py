"""Strength-reduction safety factor (paper section 4.2, eqs. 13-15).

The tangential bond strength and tan(friction angle) are divided by k (the normal bond strength
is kept), and the rolling-friction coefficient too when the scenario says so
(:attr:`sim.scenario.Scenario.strength_reduction_rolling`: rolling resistance standing in for
grain shape and interlocking is part of the friction angle), and so is the normal bond strength
(:attr:`~sim.scenario.Scenario.strength_reduction_normal`: every strength of the bond, as
strength-reduction studies of bonded DEM models usually reduce it); the slope's safety factor is the
critical k: the largest k at which it is still stable. The paper's failure criterion: "the
velocity time histories [of E] ... do not return to zero at the end of the loading period, but
remain a fixed state". Here: the slope failed at k when probe E (its followed grains: a fixed
bin empties once the crest has slid away, and would then read "at rest" while the slope still
moves) is not at rest over the last ``window`` of the run, "at rest" meaning a speed below
``velocity_threshold``; both default to :data:`replay.probe_e.REST_SPEED` and
:data:`replay.probe_e.REST_WINDOW`, the one definition of rest that replay uses. Two
alternatives are reported beside it for every run: the bond-break rate and the grains' kinetic
energy over the end of the run.

The search is a bisection per position on [k_min, k_max]; the positions' runs of one round go
to the executor together, so they run in parallel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from sim.frame import Frame
from sim.outputs import atomic_output
from sim.scenario import Scenario, load_scenario, plate_override

from ..probe_e import REST_SPEED, REST_WINDOW
from ..session import ReplayResult, replay_log
from .batch import RunOutcome, ensure_runs, executor, pack_piles


@dataclass
class Bisection:
    """Bisection for the critical k of a monotone failure test (stable below, failed above).

    Evaluate ``next_k()`` and ``record(k, failed)`` until ``done``. The ends are evaluated
    first; if ``k_min`` already fails, or ``k_max`` does not, the search stops there and
    ``bracketed`` is False.

    Examples
    --------
    >>> b = Bisection(1.0, 1.5, 0.005)
    >>> while not b.done:
    ...     k = b.next_k()
    ...     _ = b.record(k, k > 1.1234)
    >>> round(b.stable, 4), round(b.failed, 4), b.bracketed
    (1.1211, 1.125, True)
    """

    k_min: float
    k_max: float
    tolerance: float
    history: list[tuple[float, bool]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (0 < self.k_min < self.k_max) or not math.isfinite(self.k_max):
            raise ValueError(f"need 0 < k_min < k_max, got k_min={self.k_min!r}, k_max={self.k_max!r}")
        if not self.tolerance > 0:
            raise ValueError(f"tolerance must be > 0, got {self.tolerance!r}")
        self.stable: float | None = None  # largest k seen stable
        self.failed: float | None = None  # smallest k seen failed
        self._stop = False

    @property
    def bracketed(self) -> bool:
        return self.stable is not None and self.failed is not None

    @property
    def done(self) -> bool:
        return self._stop or (self.bracketed and self.failed - self.stable <= self.tolerance)

    @property
    def critical(self) -> float | None:
        """F_s: the largest k found stable (eq. 15), or None when even k_min fails."""
        return self.stable

    def next_k(self) -> float:
        tried = {k for k, _ in self.history}
        if self.k_min not in tried:
            return self.k_min
        if self.k_max not in tried:
            return self.k_max
        return 0.5 * (self.stable + self.failed)

    def record(self, k: float, failed: bool) -> "Bisection":
        self.history.append((k, bool(failed)))
        if failed:
            self.failed = k if self.failed is None else min(self.failed, k)
            if k == self.k_min:
                self._stop = True  # unstable already at k_min
        else:
            self.stable = k if self.stable is None else max(self.stable, k)
            if k == self.k_max:
                self._stop = True  # stable even at k_max
        return self


def _kinetic_energy(frame: Frame, density: float) -> float:
    """Translational + rotational kinetic energy of the grains (spheres), J."""
    p = frame.particles
    m = density * 4.0 / 3.0 * math.pi * p.radius**3
    inertia = 0.4 * m * p.radius**2
    return float(0.5 * np.sum(m * (p.vx**2 + p.vy**2)) + 0.5 * np.sum(inertia * p.omega**2))


def failure_measures(result: ReplayResult, window: float) -> dict[str, float]:
    """Measures of a run's end state over its last ``window`` seconds.

    ``final_e_speed_m_s``: mean speed of probe E's followed grains, the reading the failure
    criterion looks at (whatever ``/probe_e`` carries); ``break_rate_per_s``: bond breaks per s;
    ``kinetic_energy_j``: the grains' kinetic energy at the last frame.
    """
    t_end = result.last_frame.t if result.last_frame is not None else 0.0
    e = result.probe_series["followed"]
    tail = e.speed[e.t >= t_end - window - 1e-12]
    speed = float(tail.mean()) if tail.size else math.nan
    breaks = sum(1 for b in result.breaks if b.t >= t_end - window)
    ke = _kinetic_energy(result.last_frame, result.scenario.material.density) if result.last_frame else math.nan
    return {"final_e_speed_m_s": speed, "break_rate_per_s": breaks / window if window > 0 else math.nan,
            "kinetic_energy_j": ke}


#: what k divides in every scenario (eqs. 13-14)
ALWAYS_REDUCED = ("bond shear strength", "tan(friction)")
#: what k divides besides when the scenario's flag says so: flag -> what, in words
REDUCED_WHEN_ASKED = {"strength_reduction_rolling": "rolling friction",
                      "strength_reduction_normal": "bond normal strength"}


@dataclass(frozen=True)
class SrmResult:
    """Per-position bisections, every run's row, and the overall factor."""

    positions: dict[str, Bisection]
    rows: list[dict[str, Any]]
    velocity_threshold: float
    window: float = REST_WINDOW
    #: what k divides, in words (printed and written with the result)
    reduces: tuple[str, ...] = ALWAYS_REDUCED
    #: (position, k) -> (t s, speed m/s) of E's followed grains, the series each verdict read
    e_speed: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    @property
    def fs(self) -> float | None:
        """The slope's safety factor: the smallest critical k over the positions; None when a
        position fails already at k_min (then F_s < k_min: see :attr:`fs_bound`)."""
        vals = [b.critical for b in self.positions.values()]
        return None if not vals or any(v is None for v in vals) else min(vals)

    @property
    def fs_bound(self) -> str:
        """F_s as a statement that also covers unbracketed searches, e.g. ``"1.121"``,
        ``"< 1"`` (a position failed at k_min) or ``">= 1.5"`` (stable up to k_max)."""
        bs = list(self.positions.values())
        if any(b.critical is None for b in bs):
            return f"< {min(b.k_min for b in bs):g}"
        low = min(bs, key=lambda b: b.critical)
        return f">= {low.critical:g}" if low.failed is None else f"{low.critical:g}"

    def to_dict(self) -> dict[str, Any]:
        """``slopewatch srm --json``: F_s, its bound, each position's search, every run's row."""
        per = {}
        for pos, b in self.positions.items():
            crit_rows = [r for r in self.rows if r["position"] == pos and r["k"] == b.critical]
            crit = crit_rows[0] if crit_rows else {}
            per[pos] = {"fs": b.critical, "first_failed_k": b.failed, "bracketed": b.bracketed,
                        "e_settle_time_s": crit.get("e_settle_time_s"),
                        "alarm_time_s": crit.get("alarm_time_s"),
                        "settle_minus_alarm_s": _diff(crit.get("e_settle_time_s"), crit.get("alarm_time_s")),
                        "runs": len([r for r in self.rows if r["position"] == pos])}
        return {"fs": self.fs, "fs_bound": self.fs_bound, "velocity_threshold_m_s": self.velocity_threshold,
                "rest_window_s": self.window, "reduces": list(self.reduces),
                "positions": per,
                "runs": self.rows}


def _diff(a, b):
    return None if a is None or b is None else a - b


def srm(scenario: str | Scenario = "paper", *, positions: Sequence[str] = ("A", "B", "C"),
        k_min: float = 1.0, k_max: float = 1.5, tolerance: float = 0.005,
        velocity_threshold: float = REST_SPEED, window: float = REST_WINDOW, duration: float | None = None,
        reduce_rolling: bool | None = None, reduce_normal: bool | None = None, workers: int | None = None,
        scheduler: str | None = None, runs_dir=None, cache_dir=None,
        on_run: Callable[[RunOutcome], None] | None = None) -> SrmResult:
    """Find the critical strength-reduction factor for each position by bisection.

    Parameters
    ----------
    velocity_threshold, window : m/s, s; a run failed when E's followed grains are not at rest
        (mean speed below ``velocity_threshold`` in every frame) over the last ``window`` s
    reduce_rolling : whether k also divides the rolling-friction coefficient (default: the
        scenario's ``strength_reduction_rolling``)
    reduce_normal : whether k also divides the bonds' normal strength (default: the scenario's
        ``strength_reduction_normal``)
    duration : s; simulated time of each run (default the scenario's). Longer runs give
        debris of a slid crest time to come to rest after the plate stops, so that what is
        still moving at the end is the slope, not rolling grains (docs/validation.md)
    workers, scheduler : where runs go (:func:`replay.studies.batch.executor`; default all cores)

    Each run's row is its position, k, whether it failed, the failure measures, when E
    settled, then the run's :class:`~replay.summary.RunSummary` columns.
    """
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    base = base.with_overrides(duration=duration)
    if reduce_rolling is not None:
        base = replace(base, strength_reduction_rolling=bool(reduce_rolling))
    if reduce_normal is not None:
        base = replace(base, strength_reduction_normal=bool(reduce_normal))
    if not velocity_threshold > 0:
        raise ValueError(f"velocity_threshold must be > 0 m/s, got {velocity_threshold!r}")
    if not window > 0:
        raise ValueError(f"window must be > 0 s, got {window!r}")
    searches = {p: Bisection(k_min, k_max, tolerance) for p in positions}
    pack_piles([base], cache_dir)  # one pile for every k and position, before workers need it
    rows: list[dict[str, Any]] = []
    e_speed: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}
    with executor(workers, scheduler) as pool:
        while True:
            todo = {p: b.next_k() for p, b in searches.items() if not b.done}
            if not todo:
                break
            scen = [replace(base.with_overrides(**plate_override(p)), strength_reduction=k)
                    for p, k in todo.items()]
            outcomes = ensure_runs(scen, runs_dir=runs_dir, pool=pool, cache_dir=cache_dir, on_done=on_run)
            for (p, k), o in zip(todo.items(), outcomes):
                if o.error:
                    raise RuntimeError(f"srm run at {p}, k = {k:g} failed: {o.error}")
                result = replay_log(o.log)
                m = failure_measures(result, window)
                e = result.probe_series["followed"]
                t_end = float(e.t[-1]) if e.t.size else 0.0
                failed = not e.at_rest_over(t_end - window, speed=velocity_threshold)
                searches[p].record(k, failed)
                e_speed[(p, k)] = (e.t, e.speed)
                rows.append({"position": p, "k": k, "failed": failed, **m,
                             "e_settle_time_s": e.return_to_rest(speed=velocity_threshold, window=window),
                             **result.run_summary.to_dict()})
    reduces = ALWAYS_REDUCED + tuple(what for flag, what in REDUCED_WHEN_ASKED.items() if getattr(base, flag))
    return SrmResult(positions=searches, rows=rows, velocity_threshold=velocity_threshold, window=window,
                     reduces=reduces, e_speed=e_speed)


def write_report(result: SrmResult, folder: str | Path) -> list[Path]:
    """Every run's row (``srm_runs.parquet``) and the E speed figure into ``folder``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..report import srm_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols = list(dict.fromkeys(c for r in result.rows for c in r))
    table = folder / "srm_runs.parquet"
    with atomic_output(table) as tmp:  # a failed write leaves no half table
        pq.write_table(pa.table({c: [r.get(c) for r in result.rows] for c in cols}), tmp)
    return [table, *srm_figure(result, folder)]
