"""Alarm-timing validation (paper sections 3.3 and 4): positions A-D, several packing seeds.

For every (plate position, seed) the run's log is made (or reused from the run cache),
replayed through the monitor, and scored: alarm onset against the E probe's peak downward
velocity, lead time, slip angle, bonds broken. A quiet run (the pile at rest under gravity,
the plate never touching) scores false alarms. The checks are the paper's claims:

1. A, B and C alarm, each within ``tolerance`` (0.01 s in the paper) of its E peak;
2. D neither alarms nor slips;
3. alarm onsets ordered A < B < C (farther from the crest, later);
4. slip angles ordered A > B > C (paper: 63, 40, 31 degrees);
5. the quiet pile at rest does not alarm.

Plate positions between the named ones (given as x in mm) are held to the same claims: one
between A and C to 1, 3 and 4 in its place by distance from the crest, one beyond D to 2.

Each check is made per seed; the report says which failed and by how much. Nothing here is
fitted: the detector runs with its defaults, chosen on other data (see ``docs/monitor.md``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from sim.scenario import Scenario, load_scenario, plate_override

from ..session import ReplayResult, replay_log
from ..summary import RunSummary
from .batch import RunOutcome, ensure_runs, executor, pack_piles

#: What the paper reports (section 3.3: slip angles; section 4.2: the times at which the
#: average shortest path jumps, about equal to when E's velocity settles, at the critical k).
PAPER = {
    "A": {"slip_angle_deg": 63.0, "alarm_time_s": 0.2},
    "B": {"slip_angle_deg": 40.0, "alarm_time_s": 0.3},
    "C": {"slip_angle_deg": 31.0, "alarm_time_s": 0.6},
    "D": {"slip_angle_deg": None, "alarm_time_s": None},
}

REST = "rest"  # the quiet run: plate placed but not moving, gravity only


def position_scenarios(base: Scenario, positions: Sequence[str], seeds: Sequence[int]) -> list[Scenario]:
    """One scenario per (position, seed); ``"rest"`` is the gravity-only quiet run."""
    out = []
    for seed in seeds:
        for pos in positions:
            if pos == REST:
                s = base.with_overrides(seed=seed)
                s = replace(s, plate=replace(s.plate, speed=0.0, position=REST))
            else:
                s = base.with_overrides(seed=seed, **plate_override(pos))
            out.append(s)
    return out


def _label(s: Scenario) -> str:
    return s.plate.position or f"{s.plate.x * 1e3:.1f}"


@dataclass(frozen=True)
class Check:
    name: str
    seed: int
    passed: bool
    detail: str


@dataclass(frozen=True)
class Validation:
    """Rows (one per run), checks, and the replays behind them."""

    rows: list[dict[str, Any]]
    checks: list[Check]
    results: list[ReplayResult | None] = field(default_factory=list)
    tolerance: float = 0.01

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def to_dict(self) -> dict[str, Any]:
        """``slopewatch validate --json``: passed, tolerance, the rows and the checks."""
        return {"passed": self.passed, "tolerance_s": self.tolerance, "rows": self.rows,
                "checks": [asdict(c) for c in self.checks]}


def score(result: ReplayResult | None, outcome: RunOutcome) -> dict[str, Any]:
    """One table row for a run: position, seed, the run's :class:`RunSummary` columns (all
    None for a failed run), and the paper's values beside ours."""
    s = outcome.scenario
    label = _label(s)
    paper = PAPER.get(label, {})
    run = RunSummary.blank(str(outcome.log)) if result is None else result.run_summary.to_dict()
    row: dict[str, Any] = {"position": label, "x_mm": s.plate.x * 1e3, "seed": s.seed,
                           "strength_reduction": s.strength_reduction, **run, "error": outcome.error}
    row["paper_slip_angle_deg"] = paper.get("slip_angle_deg")
    row["paper_alarm_time_s"] = paper.get("alarm_time_s")
    row["slip_angle_minus_paper_deg"] = _diff(row.get("slip_angle_deg"), row["paper_slip_angle_deg"])
    row["alarm_minus_paper_s"] = _diff(row.get("alarm_time_s"), row["paper_alarm_time_s"])
    return row


def _diff(a, b):
    return None if a is None or b is None else a - b


def checks_for_seed(rows: list[dict[str, Any]], seed: int, tolerance: float,
                    named_x_mm: dict[str, float] | None = None) -> list[Check]:
    """The paper's claims (module docstring) on one seed's rows.

    With ``named_x_mm`` (the scenario's A-D plate centres, mm), a row at an unnamed plate
    position between A and C (inclusive) is held to A-C's claims -- an alarm near its E peak,
    and its place in the orderings by distance from the crest -- and one at D or farther
    from the crest than D to D's (no alarm, no slip). Without it only named rows are checked.
    """
    mine = [r for r in rows if r["seed"] == seed]
    by = {r["position"]: r for r in mine}
    slipping = [r for r in mine if r["position"] in ("A", "B", "C")]
    quiet = [r for r in mine if r["position"] == "D"]
    if named_x_mm and "A" in named_x_mm and "C" in named_x_mm:
        xa, xc = named_x_mm["A"], named_x_mm["C"]
        toward = 1.0 if xa > xc else -1.0  # +1: the crest is on the +x side of the plates
        xd = named_x_mm.get("D", -toward * math.inf)
        for r in mine:
            if r["position"] in PAPER or r["position"] == REST or r.get("x_mm") is None:
                continue
            u = toward * r["x_mm"]
            if toward * xc <= u <= toward * xa:
                slipping.append(r)
            elif u <= toward * xd:
                quiet.append(r)
        slipping.sort(key=lambda r: -toward * r["x_mm"])  # nearest the crest first
    out: list[Check] = []
    for r in slipping:
        pos = r["position"]
        a, p = r.get("alarm_time_s"), r.get("e_peak_time_s")
        if a is None:
            out.append(Check(f"{pos} alarms near its E peak", seed, False, f"{pos}: no alarm"))
        else:
            gap = a - p
            out.append(Check(f"{pos} alarms near its E peak", seed, abs(gap) <= tolerance,
                             f"{pos}: alarm {a:.4f} s, E peak {p:.4f} s, off by {gap:+.4f} s "
                             f"(tolerance {tolerance:g} s)"))
    for r in quiet:
        pos = r["position"]
        calm = r.get("alarm_time_s") is None and r.get("slip_angle_deg") is None
        out.append(Check(f"{pos} neither alarms nor slips", seed, calm,
                         f"{pos}: alarm {_s(r.get('alarm_time_s'))}, slip angle {_deg(r.get('slip_angle_deg'))}"))
    if REST in by:
        r = by[REST]
        out.append(Check("pile at rest does not alarm", seed, r.get("alarm_time_s") is None,
                         f"rest: alarm {_s(r.get('alarm_time_s'))}"))
    if len(slipping) >= 2:
        labels = [r["position"] for r in slipping]
        times = [r.get("alarm_time_s") for r in slipping]
        ok = all(t is not None for t in times) and all(x < y for x, y in zip(times, times[1:]))
        out.append(Check("alarm onsets ordered " + " < ".join(labels), seed, ok,
                         ", ".join(f"{p} {_s(t)}" for p, t in zip(labels, times))))
        angles = [r.get("slip_angle_deg") for r in slipping]
        ok = all(a is not None for a in angles) and all(x > y for x, y in zip(angles, angles[1:]))
        out.append(Check("slip angles ordered " + " > ".join(labels), seed, ok,
                         ", ".join(f"{p} {_deg(a)}" for p, a in zip(labels, angles))))
    return out


def _s(v):
    return "none" if v is None else f"{v:.4f} s"


def _deg(v):
    return "none" if v is None else f"{v:.1f} deg"


def validate(scenario: str | Scenario = "paper", *, positions: Sequence[str] = ("A", "B", "C", "D"),
             seeds: Sequence[int] = (1,), tolerance: float = 0.01, workers: int | None = None,
             scheduler: str | None = None,
             runs_dir: Path | None = None, cache_dir: Path | None = None, quiet_run: bool = True,
             on_run: Callable[[RunOutcome], None] | None = None,
             on_pack: Callable[[Scenario], None] | None = None) -> Validation:
    """Run (or reuse) every position x seed, replay each, score them and make the checks.

    Parameters
    ----------
    scenario : built-in name, TOML path or a Scenario
    positions : named positions (A-D) and/or plate centre x in mm (as strings)
    seeds : packing seeds
    tolerance : s; how close the alarm onset must be to the E peak
    workers, scheduler : where simulations run (:func:`replay.studies.batch.executor`; default all cores)
    quiet_run : also run the pile at rest (plate not moving) and check it stays quiet
    """
    if tolerance <= 0 or not math.isfinite(tolerance):
        raise ValueError(f"tolerance must be > 0 s, got {tolerance!r}")
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    names = list(positions) + ([REST] if quiet_run else [])
    scenarios = position_scenarios(base, names, seeds)
    pack_piles(scenarios, cache_dir, on_pack)
    with executor(workers, scheduler) as pool:
        outcomes = ensure_runs(scenarios, runs_dir=runs_dir, pool=pool, cache_dir=cache_dir, on_done=on_run)
    rows, results = [], []
    for o in outcomes:
        result = None if o.error else replay_log(o.log)
        results.append(result)
        rows.append(score(result, o))
    named = {k: v * 1e3 for k, v in base.plate.positions.items()}
    checks = [c for seed in seeds for c in checks_for_seed(rows, seed, tolerance, named)]
    for r in rows:
        if r["error"]:
            checks.append(Check("run finished", r["seed"], False, f"{r['position']}: {r['error']}"))
    return Validation(rows=rows, checks=checks, results=results, tolerance=tolerance)


TABLE_COLUMNS = ("position", "x_mm", "seed", "alarm_time_s", "e_peak_time_s", "alarm_minus_peak_s",
                 "lead_time_s", "detection_delay_s", "break_burst_time_s", "alarm_minus_burst_s",
                 "crack_time_s", "alarm_minus_crack_s", "slip_angle_deg", "slide_mm", "bonds_broken",
                 "paper_alarm_time_s", "paper_slip_angle_deg", "slip_angle_minus_paper_deg", "error")


def table_markdown(v: Validation) -> str:
    """The validation table and the checks as Markdown."""
    def cell(x):
        if x is None:
            return "-"
        if isinstance(x, float):
            return f"{x:.4g}"
        return str(x)

    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    for r in v.rows:
        lines.append("| " + " | ".join(cell(r.get(c)) for c in TABLE_COLUMNS) + " |")
    lines += ["", "Over seeds (median and range):", "",
              "| position | runs | alarms | slips | alarm - E peak (s) | lead time (s) | alarm - break burst (s) | alarm - crack through (s) | slip angle (deg) | paper slip angle (deg) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for pos in dict.fromkeys(r["position"] for r in v.rows):
        rs = [r for r in v.rows if r["position"] == pos]
        lines.append(f"| {pos} | {len(rs)} | {sum(r.get('alarm_time_s') is not None for r in rs)} | "
                     f"{sum(r.get('slip_angle_deg') is not None for r in rs)} | "
                     f"{_spread(rs, 'alarm_minus_peak_s')} | {_spread(rs, 'lead_time_s')} | "
                     f"{_spread(rs, 'alarm_minus_burst_s')} | {_spread(rs, 'alarm_minus_crack_s')} | "
                     f"{_spread(rs, 'slip_angle_deg', '.1f')} | "
                     f"{cell(PAPER.get(pos, {}).get('slip_angle_deg'))} |")
    lines += ["", f"Checks (tolerance {v.tolerance:g} s): {'all passed' if v.passed else 'FAILED'}", ""]
    for c in v.checks:
        lines.append(f"- [{'x' if c.passed else ' '}] seed {c.seed}: {c.name} -- {c.detail}")
    return "\n".join(lines) + "\n"


def _spread(rows: list[dict[str, Any]], key: str, spec: str = ".3f") -> str:
    vals = sorted(r[key] for r in rows if r.get(key) is not None)
    if not vals:
        return "-"
    med = vals[len(vals) // 2] if len(vals) % 2 else 0.5 * (vals[len(vals) // 2 - 1] + vals[len(vals) // 2])
    return f"{med:{spec}} [{vals[0]:{spec}}, {vals[-1]:{spec}}]"


def write_report(v: Validation, folder: str | Path) -> list[Path]:
    """Table (Markdown + Parquet), checks, and every figure into ``folder``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..report import comparison_figures, run_figures

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    md = folder / "validation.md"
    md.write_text(table_markdown(v))
    cols = sorted({k for r in v.rows for k in r})
    pq.write_table(pa.table({c: [r.get(c) for r in v.rows] for c in cols}), folder / "validation.parquet")
    files = [md, folder / "validation.parquet"]
    seeds = sorted({r["seed"] for r in v.rows})
    for seed in seeds:
        group = [res for res, r in zip(v.results, v.rows) if res is not None and r["seed"] == seed
                 and r["position"] != REST]
        if group:
            files += comparison_figures(group, folder / f"seed{seed}")
        for res, r in zip(v.results, v.rows):
            if res is not None and r["seed"] == seed:
                files += run_figures(res, folder / f"seed{seed}" / f"run_{r['position']}")
    return files
