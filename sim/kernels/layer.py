"""Which numba threading layer runs the parallel kernels, and how many threads it gets.

numba's own order is TBB, then OpenMP, then its "workqueue". For this engine -- a step of a
paper-size pile is two parallel regions of 0.04-0.13 ms of work each -- the order here is
OpenMP, then workqueue, then TBB, set before the first parallel call (importing
:mod:`sim.kernels` does it); ``benchmarks/bench_sim.py --layers`` measures the three.

OpenMP's threads wait for work passively here (``OMP_WAIT_POLICY=PASSIVE``, asleep in the
kernel) instead of GNU OpenMP's default of spinning: on a machine whose cores are busy with
other work, a spinning thread takes the core from the thread that holds the rest of the step,
and the 2-thread step ran 5-15x slower than one thread (bench_sim, load 3-6 on 2 cores:
0.1-0.6e6 against 2-3.5e6 particle-steps/s); passive, it ran as fast as one thread or faster.
Waking a sleeping thread costs a few microseconds a region (empty region 4 us against 2 us).

The user still decides: ``NUMBA_THREADING_LAYER`` (a named layer),
``NUMBA_THREADING_LAYER_PRIORITY`` (an order), ``OMP_WAIT_POLICY`` and ``GOMP_SPINCOUNT`` in the
environment are left alone.

How many threads is measured, not guessed (:class:`ThreadChooser`): on the measured 2-core
machine every layer's 2-thread step was faster than one thread at one moment and slower at
another, depending on what else ran (bench_sim, paper pile, bonds on, 2 threads / 1 thread:
OpenMP 3.9/5.2e6 at load 4, TBB 9.1/7.7e6 at load 3, workqueue 2.6/2.3e6), so the engine times
its own advances on all threads and on one and keeps the faster, re-checking the other now and
then. Results do not depend on the thread count, so this changes only the speed.
"""

from __future__ import annotations

import os

import numba

#: layer order set before the first parallel call, fastest first
PRIORITY = ("omp", "workqueue", "tbb")


def prefer_openmp() -> bool:
    """Put OpenMP first in numba's layer order unless the user chose a layer or an order, and
    make OpenMP's idle threads sleep unless the user chose how they wait.

    Both go into the environment, so child processes (the sweep's workers) and numba's own
    config reloads keep them (the OpenMP runtime reads its variables when numba loads it, at
    the first parallel call). Returns whether the layer order was set here. It only has an
    effect before numba starts its threads.
    """
    if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return False
    os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = " ".join(PRIORITY)
    numba.config.THREADING_LAYER_PRIORITY = list(PRIORITY)
    return True


def active_layer() -> str:
    """The threading layer numba runs (``"omp"``, ``"workqueue"`` or ``"tbb"``).

    Starts numba's threads if nothing has yet (``numba.get_num_threads`` does that), so the
    answer is the layer the kernels will use.
    """
    numba.get_num_threads()
    return numba.threading_layer()


class ThreadChooser:
    """Picks the thread count of each engine advance by timing them: all threads or one.

    The first advance is not timed (it may compile or load cached kernels and starts the
    threads); then each option is timed once, the cheaper one (smoothed seconds per step) is
    used, and every ``probe_every``-th advance runs the other one again so a change of load or
    pile is noticed. Advances of fewer than ``min_steps`` steps are not timed.

    Examples
    --------
    >>> c = ThreadChooser(2)
    >>> [c.threads() for _ in range(1)], c.record(2, 1000, 9.0)   # first advance: not timed
    ([2], None)
    >>> c.threads(), c.record(2, 1000, 2.0), c.threads(), c.record(1, 1000, 1.0)
    (2, None, 1, None)
    >>> c.threads(), c.best
    (1, 1)
    """

    def __init__(self, many: int, probe_every: int = 32, min_steps: int = 64):
        if many < 2:
            raise ValueError(f"ThreadChooser needs at least 2 threads to choose from, got {many}")
        self.options = (int(many), 1)
        self.probe_every, self.min_steps = int(probe_every), int(min_steps)
        self.cost: dict[int, float | None] = {o: None for o in self.options}  # s per step
        self._calls = 0
        self._timed_once = False

    @property
    def best(self) -> int:
        """The cheaper option so far (all threads until both are timed)."""
        if any(c is None for c in self.cost.values()):
            return self.options[0]
        return min(self.options, key=lambda o: self.cost[o])

    def threads(self) -> int:
        """Thread count for the next advance."""
        self._calls += 1
        for option in self.options:
            if self.cost[option] is None:
                return option
        best = self.best
        if self._calls % self.probe_every == 0:
            return self.options[1] if best == self.options[0] else self.options[0]
        return best

    def record(self, threads: int, steps: int, seconds: float) -> None:
        """The advance just made: ``steps`` steps on ``threads`` threads in ``seconds`` (wall)."""
        if not self._timed_once:  # the first advance pays for compiling and starting threads
            self._timed_once = True
            return
        if steps < self.min_steps or threads not in self.cost:
            return
        c = seconds / steps
        old = self.cost[threads]
        self.cost[threads] = c if old is None else 0.5 * (old + c)
