"""Batch plumbing for the studies: where runs execute, the run-log cache, and packing piles once.

* :func:`executor` -- inline, a local process pool, or a Dask cluster; all three are
  :class:`concurrent.futures.Executor` objects, so the code that submits runs is the same
  whichever is used. A Dask cluster (``pip install 'slopewatch[cluster]'``) is reached by its
  scheduler address, e.g. ``tcp://HOST:8786``; its workers must have slopewatch installed and
  share the run folder.
* :func:`ensure_runs` -- a run is identified by its scenario (every parameter, seed and
  strength-reduction factor included) and the simulator's code, so a log made before is
  reused only when it would come out the same (the simulator is deterministic). Logs live in
  ``runs_dir`` (default :func:`sim.cache_dir` ``("runs")``).
* :func:`pack_piles` -- the one "pack each pile once, before any parallel run needs it" loop
  of validate, srm and sweep.
* :func:`error_line` -- the one-line form of an exception that a failed run is recorded by.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import multiprocessing
import os
import warnings
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

from sim import cache_dir as _cache_dir
from sim.scenario import Scenario

__all__ = ["InlineExecutor", "RunOutcome", "default_runs_dir", "default_workers", "ensure_runs",
           "error_line", "executor", "is_finished_log", "pack_piles", "run_key", "run_log_path",
           "simulate_to", "simulator_fingerprint"]


def error_line(exc: BaseException) -> str:
    """``"TypeName: first line of the message"``: how a failed run is recorded."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


# --- where runs execute ---------------------------------------------------------------------


class InlineExecutor(Executor):
    """Runs each task at submit time in this process (``--workers 1``)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, as a pool would
            fut.set_exception(exc)
        return fut


def _one_numba_thread() -> None:
    # Several workers share the cores: each takes one, so they do not oversubscribe them.
    os.environ["NUMBA_NUM_THREADS"] = "1"


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def executor(workers: int | None = None, scheduler: str | None = None) -> Iterator[Executor]:
    """An executor for runs: Dask at ``scheduler``, else ``workers`` local processes.

    ``workers`` defaults to the number of cores (:func:`default_workers`); 1 runs inline (no
    subprocess).
    """
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise RuntimeError("--scheduler needs Dask: pip install 'slopewatch[cluster]'") from None
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise RuntimeError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        with client:
            yield client.get_executor(pure=False)
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {n}")
    if n == 1:
        yield InlineExecutor()
        return
    # spawn, not fork: forking a process whose numba thread pool is running can hang the child
    with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_one_numba_thread) as pool:
        yield pool


def pack_piles(scenarios: Iterable[Scenario], cache_dir: Path | None = None,
               on_pack: Callable[[Scenario], None] | None = None) -> None:
    """Pack (or find in the cache) every distinct pile of ``scenarios``, once each.

    Done before a parallel pool starts, so two workers never pack the same pile at once.
    ``on_pack`` is called with the first scenario of each distinct pile, before it is packed.
    """
    from sim.packing import load_or_build_pile, pile_key

    packed = set()
    for s in scenarios:
        key = pile_key(s)
        if key not in packed:
            packed.add(key)
            if on_pack:
                on_pack(s)
            load_or_build_pile(s, cache_dir)


# --- the run-log cache ------------------------------------------------------------------------


def default_runs_dir() -> Path:
    """The run-log cache: ``$SLOPEWATCH_CACHE/runs`` or ``~/.cache/slopewatch/runs``."""
    return _cache_dir("runs")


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
        return error_line(exc)
    os.replace(tmp, log)
    return None


def ensure_runs(scenarios: Sequence[Scenario], *, runs_dir: Path | None = None,
                pool: Executor | None = None, cache_dir: Path | None = None,
                on_done: Callable[[RunOutcome], None] | None = None) -> list[RunOutcome]:
    """Make sure every scenario has a finished log, simulating the missing ones on ``pool``.

    ``pool`` is any executor from :func:`executor` (inline by default). The packed piles
    should exist before a parallel pool starts (:func:`pack_piles`), or two workers may pack
    the same pile at once.
    Returns the outcomes in the order of ``scenarios``.
    """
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
            err = error_line(exc)
        done(k, RunOutcome(s, log, reused=False, error=err))
    return [outcomes[k] for k in range(len(scenarios))]
