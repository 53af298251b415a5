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
import re
import warnings
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from sim.scenario import Scenario


def default_runs_dir() -> Path:
    root = os.environ.get("SLOPEWATCH_CACHE")
    return Path(root) / "runs" if root else Path.home() / ".cache" / "slopewatch" / "runs"


def simulator_fingerprint() -> str:
    """Hash of the code that makes a log: the physics (:func:`sim.packing.source_fingerprint`)
    plus the run loop, the frame contract and the log format (its writing half)."""
    import sim
    from sim.packing import code_text, source_fingerprint

    root = Path(sim.__file__).parent
    h = hashlib.sha256(source_fingerprint().encode())
    for name in ("run.py", "frame.py", "log/format.py", "log/writer.py", "__init__.py"):
        h.update(name.encode())
        h.update(code_text(root / name))
    return h.hexdigest()[:12]


def run_key(scenario: Scenario) -> str:
    """16 hex digits naming a run: its whole scenario and the simulator's code."""
    blob = json.dumps({"scenario": scenario.to_dict(), "code": simulator_fingerprint()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_log_path(scenario: Scenario, runs_dir: Path | None = None) -> Path:
    """Where the log of this run lives in the cache: always a file directly in ``runs_dir``.

    The readable part of the name (scenario name, position, seed, k) is cut to safe
    characters; the run key (a hash of the whole scenario) makes it unique.
    """
    p = scenario.plate
    where = p.position or f"x{p.x * 1e3:+.1f}mm"
    k = f"-k{scenario.strength_reduction:g}" if scenario.strength_reduction != 1.0 else ""
    label = _UNSAFE.sub("_", f"{scenario.name}-{where}-s{scenario.seed}{k}")[:80].lstrip(".")
    return (runs_dir or default_runs_dir()) / f"{label}-{run_key(scenario)}.mcap"


#: Characters a cache file name may not hold (path separators, dots starting a name, ...).
_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


class RunCacheWarning(UserWarning):
    """A cached run log cannot be reused (damaged, cut off, failed); it is simulated again."""


def is_finished_log(path: Path) -> bool:
    """True when ``path`` is a complete, undamaged log (end-of-run marker with status
    finished, every chunk's CRC good). A file that is there but fails is reported with a
    :class:`RunCacheWarning` naming it (the caller simulates it again)."""
    from sim.log import LogFormatError, open_log

    if not path.exists():
        return False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with open_log(path) as log:
                if not (log.finished and log.run_end is not None and log.run_end.status == "finished"):
                    problem = "it did not finish"
                else:
                    damaged = log.verify()
                    problem = damaged[0] if damaged else None
    except (LogFormatError, OSError) as exc:
        problem = str(exc).splitlines()[0]
    if problem is None:
        return True
    warnings.warn(RunCacheWarning(f"{path}: cached run log not reused ({problem}); simulating it again"),
                  stacklevel=2)
    return False


@dataclass(frozen=True)
class RunOutcome:
    """One scenario's log, or the error that stopped it (one line)."""

    scenario: Scenario
    log: Path
    reused: bool
    error: str | None = None


def simulate_to(scenario_dict: dict, log: str, cache_dir: str | None = None) -> str | None:
    """Run one scenario into ``log`` (through a temporary file); the error line, or None.

    A task for any executor: plain arguments, nothing returned but a string. A failed run is
    recorded by its error and does not stop the others.
    """
    from sim.run import run_scenario

    scenario = Scenario.from_dict(scenario_dict)
    tmp = Path(log).with_suffix(".partial.mcap")
    try:
        run_scenario(scenario, tmp, cache_dir=cache_dir)
    except Exception as exc:  # recorded, not fatal: other runs go on
        return f"{type(exc).__name__}: {exc}".splitlines()[0]
    os.replace(tmp, log)
    return None


def ensure_runs(scenarios: Sequence[Scenario], *, runs_dir: Path | None = None,
                pool: Executor | None = None, cache_dir: Path | None = None,
                on_done: Callable[[RunOutcome], None] | None = None) -> list[RunOutcome]:
    """Make sure every scenario has a finished log, simulating the missing ones on ``pool``.

    ``pool`` is any executor from :func:`replay.execute.executor` (inline by default). The
    packed piles should exist before a parallel pool starts
    (:func:`sim.packing.load_or_build_pile`), or two workers may pack the same pile at once.
    Returns the outcomes in the order of ``scenarios``.
    """
    from .execute import InlineExecutor

    runs_dir = runs_dir or default_runs_dir()
    runs_dir.mkdir(parents=True, exist_ok=True)
    pool = pool or InlineExecutor()
    outcomes: dict[int, RunOutcome] = {}

    def done(k: int, outcome: RunOutcome) -> None:
        outcomes[k] = outcome
        if on_done:
            on_done(outcome)

    futures = {}
    for k, s in enumerate(scenarios):
        log = run_log_path(s, runs_dir)
        if is_finished_log(log):
            done(k, RunOutcome(s, log, reused=True))
        else:
            cache = None if cache_dir is None else str(cache_dir)
            futures[pool.submit(simulate_to, s.to_dict(), str(log), cache)] = (k, s, log)
    for fut in as_completed(futures):
        k, s, log = futures[fut]
        try:
            err = fut.result()
        except Exception as exc:  # the worker itself died
            err = f"{type(exc).__name__}: {exc}".splitlines()[0]
        done(k, RunOutcome(s, log, reused=False, error=err))
    return [outcomes[k] for k in range(len(scenarios))]
