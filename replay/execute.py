"""Where many simulations run: inline, a local process pool, or a Dask cluster.

All three are :class:`concurrent.futures.Executor` objects, so the code that submits runs is
the same whichever is used; only :func:`executor` differs. A Dask cluster
(``pip install 'slopewatch[cluster]'``) is reached by its scheduler address, e.g.
``tcp://HOST:8786``; its workers must have slopewatch installed and share the run folder.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Iterator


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

    ``workers`` defaults to the number of cores; 1 runs inline (no subprocess).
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
