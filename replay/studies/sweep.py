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

from sim.scenario import ScenarioError, builtin_scenarios, read_toml, scenario_from_toml, scenario_toml

from ..summary import RunSummary

#: Summary columns of a sweep row, after the parameters: the run's key, its
#: :class:`~replay.summary.RunSummary` columns, and the error of a failed run.
RESULT_COLUMNS = ("run_key", *RunSummary.columns(), "error")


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
    ref = name if name in builtin_scenarios() else str((path.parent / name))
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
    from ..session import replay_log
    from .batch import error_line, is_finished_log, simulate_to

    row: dict[str, Any] = {c: None for c in RESULT_COLUMNS}
    if not is_finished_log(Path(log)):
        err = simulate_to(scenario_dict, log, cache_dir)
        if err:
            row["error"] = err
            return row
    try:
        row.update(replay_log(log).run_summary.to_dict())
    except Exception as exc:  # recorded, not fatal
        row["error"] = error_line(exc)
        return row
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

    cols = list(dict.fromkeys(names + ["params_id", *RESULT_COLUMNS]))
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
    from .batch import error_line, executor, pack_piles, run_log_path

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
    pack_piles(scenarios.values(), cache_dir)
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
                result = {k: None for k in RESULT_COLUMNS} | {"error": error_line(exc)}
            row = {**result, **c, "params_id": _params_id(c)}  # the parameters win (seed, k)
            rows.append(row)
            _write_rows(rows, names, table_path)
            if on_row:
                on_row(row, len(rows), total)
    order = {_params_id(c): k for k, c in enumerate(spec.combinations())}
    rows.sort(key=lambda r: order.get(r["params_id"], math.inf))
    _write_rows(rows, names, table_path)
    return rows


def sweep(spec: str | Path | SweepSpec, out: str | Path = "sweep-out", *, workers: int | None = None,
          scheduler: str | None = None, cache_dir=None,
          on_row: Callable[[dict[str, Any], int, int], None] | None = None,
          figures: bool = True) -> list[dict[str, Any]]:
    """``slopewatch sweep``: load ``spec`` (a TOML path or a :class:`SweepSpec`), run what is
    not in ``out/sweep.parquet`` yet (:func:`run_sweep`), and draw the sweep figures there."""
    spec = spec if isinstance(spec, SweepSpec) else load_sweep(spec)
    rows = run_sweep(spec, out, workers=workers, scheduler=scheduler, cache_dir=cache_dir, on_row=on_row)
    if figures:
        from ..report import sweep_figures

        sweep_figures(rows, list(spec.parameters), Path(out))
    return rows
