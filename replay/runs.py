"""Many simulations: a cache of finished run logs, and running the missing ones in parallel.

A run is identified by its scenario (every parameter, seed and strength-reduction factor
included) and the simulator's code, so a log made before is reused only when it would come
out the same (the simulator is deterministic). Logs live in ``runs_dir`` (default
``$SLOPEWATCH_CACHE/runs`` or ``~/.cache/slopewatch/runs``).
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from sim.scenario import Scenario


def default_runs_dir() -> Path:
    root = os.environ.get("SLOPEWATCH_CACHE")
    return Path(root) / "runs" if root else Path.home() / ".cache" / "slopewatch" / "runs"


def simulator_fingerprint() -> str:
    """Hash of every simulator source file that can change a log (all of ``sim/`` but CLIs)."""
    import sim

    root = Path(sim.__file__).parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if not rel.startswith("cli"):
            h.update(rel.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def run_key(scenario: Scenario) -> str:
    """16 hex digits naming a run: its whole scenario and the simulator's code."""
    blob = json.dumps({"scenario": scenario.to_dict(), "code": simulator_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_log_path(scenario: Scenario, runs_dir: Path | None = None) -> Path:
    """Where the log of this run lives in the cache."""
    p = scenario.plate
    where = p.position or f"x{p.x * 1e3:+.1f}mm"
    k = f"-k{scenario.strength_reduction:g}" if scenario.strength_reduction != 1.0 else ""
    name = f"{scenario.name}-{where}-s{scenario.seed}{k}-{run_key(scenario)}.mcap"
    return (runs_dir or default_runs_dir()) / name


def is_finished_log(path: Path) -> bool:
    """True when ``path`` is a complete log (has its end-of-run marker, status finished)."""
    from sim.log import LogFormatError, open_log

    if not path.exists():
        return False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_log(path) as log:
                return log.finished and log.run_end is not None and log.run_end.status == "finished"
    except (LogFormatError, OSError):
        return False


@dataclass(frozen=True)
class RunOutcome:
    """One scenario's log, or the error that stopped it (one line)."""

    scenario: Scenario
    log: Path
    reused: bool
    error: str | None = None


def _simulate(scenario_dict: dict, log: str, cache_dir: str | None, threads: int | None) -> str | None:
    """Worker body: run one scenario into ``log`` (via a temporary file); error line or None."""
    if threads:
        import numba

        numba.set_num_threads(threads)
    from sim.run import run_scenario

    scenario = Scenario.from_dict(scenario_dict)
    tmp = Path(log).with_suffix(".partial.mcap")
    try:
        run_scenario(scenario, tmp, cache_dir=cache_dir)
    except Exception as exc:  # recorded, not fatal: other runs go on
        return f"{type(exc).__name__}: {exc}".splitlines()[0]
    os.replace(tmp, log)
    return None


def ensure_runs(scenarios: Sequence[Scenario], *, runs_dir: Path | None = None, workers: int = 1,
                cache_dir: Path | None = None, on_done: Callable[[RunOutcome], None] | None = None
                ) -> list[RunOutcome]:
    """Make sure every scenario has a finished log, simulating the missing ones.

    ``workers`` > 1 runs them in a local process pool, each worker with one numba thread (the
    cores are shared between workers). The packed piles should exist before the pool starts
    (:func:`sim.packing.load_or_build_pile`), or two workers may pack the same pile at once.
    Returns the outcomes in the order of ``scenarios``.
    """
    runs_dir = runs_dir or default_runs_dir()
    runs_dir.mkdir(parents=True, exist_ok=True)
    outcomes: dict[int, RunOutcome] = {}
    todo = []
    for k, s in enumerate(scenarios):
        log = run_log_path(s, runs_dir)
        if is_finished_log(log):
            outcomes[k] = RunOutcome(s, log, reused=True)
            if on_done:
                on_done(outcomes[k])
        else:
            todo.append((k, s, log))
    cache = None if cache_dir is None else str(cache_dir)
    if workers <= 1 or len(todo) <= 1:
        for k, s, log in todo:
            err = _simulate(s.to_dict(), str(log), cache, None)
            outcomes[k] = RunOutcome(s, log, reused=False, error=err)
            if on_done:
                on_done(outcomes[k])
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_simulate, s.to_dict(), str(log), cache, 1): (k, s, log) for k, s, log in todo}
            for fut in as_completed(futures):
                k, s, log = futures[fut]
                try:
                    err = fut.result()
                except Exception as exc:  # a worker died
                    err = f"{type(exc).__name__}: {exc}".splitlines()[0]
                outcomes[k] = RunOutcome(s, log, reused=False, error=err)
                if on_done:
                    on_done(outcomes[k])
    return [outcomes[k] for k in range(len(scenarios))]
