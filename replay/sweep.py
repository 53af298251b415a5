"""Parameter sweeps: the cartesian product of scenario parameters, each run summarised.

A sweep spec is TOML::

    scenario = "quick"                 # built-in name or a scenario file (relative to the spec)
    [parameters]                       # every combination is one run
    seed = [1, 2, 3]
    strength_reduction = [1.0, 1.1]
    "plate.position" = ["A", "B"]      # or "plate.x_mm" = [-20.0, -25.0]
    "plate.speed_mm_s" = [10, 20]      # any scenario TOML key, "section.key", in its units
    "bond.strength_scale" = [0.01, 0.02]

Each run is simulated (or its log reused), monitored, and summarised into one row of
``sweep.parquet`` in the output folder (the parameters, then alarm time, E peak time, lead
time, bond-break burst, when the crack ran through and the alarm minus that, slip angle and
how far the face slid, bonds broken, or the run's error). The table is rewritten after every
run, so an interrupted sweep continues where it stopped: rows already there are not run again. A
failed run is recorded with its error and does not stop the others. The task a worker runs is
:func:`sweep_task`, the same function for the local pool and for Dask.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sim.scenario import ScenarioError, read_toml, scenario_from_toml, scenario_toml

#: Summary columns of a sweep row, after the parameters.
RESULT_COLUMNS = ("run_key", "alarm_time_s", "alarm_detected_time_s", "e_peak_time_s", "e_peak_vy_m_s",
                  "alarm_minus_peak_s", "lead_time_s", "break_burst_time_s", "crack_time_s",
                  "alarm_minus_crack_s", "slip_angle_deg", "slide_mm", "bonds_broken", "frames", "error")


class SweepError(ValueError):
    """A sweep spec is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class SweepSpec:
    """A base scenario (as TOML data) and the values of each swept parameter."""

    base: dict[str, Any]
    source: str
    parameters: dict[str, list[Any]]

    def combinations(self) -> list[dict[str, Any]]:
        names = list(self.parameters)
        return [dict(zip(names, values)) for values in itertools.product(*self.parameters.values())]

    def scenario(self, params: dict[str, Any]):
        """The scenario of one combination (TOML keys set, then validated)."""
        data = copy.deepcopy(self.base)
        for key, value in params.items():
            if "." in key:
                section, name = key.split(".", 1)
                table = data.setdefault(section, {})
                if section == "plate" and name in ("position", "x_mm"):
                    table.pop("position", None)
                    table.pop("x_mm", None)
                table[name] = value
            else:
                data[key] = value
        where = ", ".join(f"{k}={v}" for k, v in params.items())
        return scenario_from_toml(data, f"{self.source} [{where}]")


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec; every combination is built once here to fail early."""
    path = Path(path)
    data = read_toml(path, SweepError, "sweep spec", allowed={"scenario", "parameters"})
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise SweepError(f"{path}: [parameters] must list at least one parameter with its values")
    for key, values in params.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{path}: parameters.{key} must be a non-empty list of values")
    name = str(data.get("scenario", "paper"))
    ref = name if name in ("paper", "quick") else str((path.parent / name))
    try:
        base, source = scenario_toml(ref)
        spec = SweepSpec(base=base, source=source, parameters=params)
        for combo in spec.combinations():
            spec.scenario(combo)
    except ScenarioError as exc:
        raise SweepError(f"{path}: {exc}") from None
    return spec


def sweep_task(scenario_dict: dict, log: str, cache_dir: str | None = None) -> dict[str, Any]:
    """One sweep run on a worker: simulate (unless its log is there), monitor, summarise.

    Returns the summary columns (:data:`RESULT_COLUMNS`); a failure is returned as ``error``.
    """
    from .runs import is_finished_log, simulate_to
    from .session import replay_log

    row: dict[str, Any] = {c: None for c in RESULT_COLUMNS}
    if not is_finished_log(Path(log)):
        err = simulate_to(scenario_dict, log, cache_dir)
        if err:
            row["error"] = err
            return row
    try:
        j = replay_log(log).to_json()
    except Exception as exc:  # recorded, not fatal
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        return row
    for c in RESULT_COLUMNS:
        if c in j:
            row[c] = j[c]
    row["run_key"] = Path(log).stem
    return row


def _params_id(params: dict[str, Any]) -> str:
    return json.dumps(params, sort_keys=True)


def _read_rows(table_path: Path) -> list[dict[str, Any]]:
    if not table_path.exists():
        return []
    import pyarrow.parquet as pq

    return pq.read_table(table_path).to_pylist()


def _write_rows(rows: list[dict[str, Any]], names: list[str], table_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = names + ["params_id", *RESULT_COLUMNS]
    table = pa.table({c: [r.get(c) for r in rows] for c in cols})
    tmp = table_path.with_suffix(".tmp.parquet")
    pq.write_table(table, tmp)
    tmp.replace(table_path)  # atomic: an interrupted sweep never leaves a broken table


def run_sweep(spec: SweepSpec, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              cache_dir=None, on_row: Callable[[dict[str, Any], int, int], None] | None = None
              ) -> list[dict[str, Any]]:
    """Run every combination not yet in ``out/sweep.parquet``; returns all rows.

    Logs go to ``out/runs`` (for Dask, ``out`` must be a folder every worker can reach).
    """
    from sim.packing import load_or_build_pile

    from .execute import executor
    from .runs import run_log_path

    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    table_path = out / "sweep.parquet"
    names = list(spec.parameters)
    rows = _read_rows(table_path)
    done = {r["params_id"] for r in rows}
    todo = [c for c in spec.combinations() if _params_id(c) not in done]
    total = len(rows) + len(todo)
    scenarios = {_params_id(c): spec.scenario(c) for c in todo}
    packed = set()
    for s in scenarios.values():  # pack each pile once before the workers start
        from sim.packing import pile_key

        key = pile_key(s)
        if key not in packed:
            load_or_build_pile(s, cache_dir)
            packed.add(key)
    cache = None if cache_dir is None else str(cache_dir)
    with executor(workers, scheduler) as pool:
        futures = {}
        for c in todo:
            s = scenarios[_params_id(c)]
            futures[pool.submit(sweep_task, s.to_dict(), str(run_log_path(s, runs_dir)), cache)] = c
        for fut in as_completed(futures):
            c = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # the worker died
                result = {k: None for k in RESULT_COLUMNS} | {"error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
            row = {**c, "params_id": _params_id(c), **result}
            rows.append(row)
            _write_rows(rows, names, table_path)
            if on_row:
                on_row(row, len(rows), total)
    order = {_params_id(c): k for k, c in enumerate(spec.combinations())}
    rows.sort(key=lambda r: order.get(r["params_id"], math.inf))
    _write_rows(rows, names, table_path)
    return rows


def sweep_figures(rows: list[dict[str, Any]], parameters: list[str], folder: str | Path) -> list[Path]:
    """For each swept parameter: alarm time, E peak time, lead time, slip angle against it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import figures

    files: list[Path] = []
    shown = [("alarm_time_s", "alarm onset (s)"), ("e_peak_time_s", "E peak (s)"),
             ("lead_time_s", "lead time (s)"), ("slip_angle_deg", "slip angle (deg)")]
    for p in parameters:
        fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3), layout="constrained")
        values = [r[p] for r in rows]
        cats = sorted({str(v) for v in values}) if any(isinstance(v, str) for v in values) else None
        for ax, (col, label) in zip(axes, shown):
            x = [cats.index(str(r[p])) if cats else r[p] for r in rows if r.get(col) is not None]
            y = [r[col] for r in rows if r.get(col) is not None]
            ax.plot(x, y, "o", mfc="none")
            if cats:
                ax.set_xticks(range(len(cats)), cats)
            ax.set_xlabel(p)
            ax.set_ylabel(label)
        files += figures.save(fig, Path(folder) / f"sweep_{p.replace('.', '_')}")
        plt.close(fig)
    return files
