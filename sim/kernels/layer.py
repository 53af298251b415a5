"""Which numba threading layer runs the parallel kernels, and how many threads it gets.

numba's own order is TBB, then OpenMP, then its "workqueue". For this engine -- a step of a
paper-size pile is two parallel regions of 0.04-0.13 ms of work each -- the order here is
OpenMP, then workqueue, then TBB, set before the first parallel call (importing
:mod:`sim.kernels` does it); ``benchmarks/bench_sim.py --layers`` measures the three.

OpenMP's idle threads spin briefly before they sleep here (``GOMP_SPINCOUNT=30000``, some tens
of microseconds) instead of GNU OpenMP's default of 300000 spins: on an idle machine a thread
put to sleep between the step's regions takes 50-80 us to wake (empty region 78 us against 1.6
us spinning, bench_sim on the paper pile, load 1.1), which made the 2-thread step slower than
one thread (bonds on 7.5e6 against 1.08e7); with the short spin it ran 1.8-2.0e7, 1.8x one
thread. On a machine whose cores are busy, any spinning thread takes the core from the thread
that holds the rest of the step (2 threads 0.94e6 particle-steps/s at load 1.6 from two other
processes), and there the :class:`ThreadChooser` below keeps one thread, whose serial kernels
leave the OpenMP threads asleep (the engine's own choice: 1.05e7 against 1.07e7 with threads
that never spin, ``OMP_WAIT_POLICY=PASSIVE``, same minutes).

The user still decides: ``NUMBA_THREADING_LAYER`` (a named layer),
``NUMBA_THREADING_LAYER_PRIORITY`` (an order), ``OMP_WAIT_POLICY`` and ``GOMP_SPINCOUNT`` in the
environment are left alone.

How many threads is measured, not guessed (:class:`ThreadChooser`): on the measured 2-core
machine every layer's 2-thread step was faster than one thread at one moment and slower at
another, depending on what else ran (bench_sim, paper pile, bonds on, 2 threads / 1 thread:
OpenMP 3.9/5.2e6 at load 4, TBB 9.1/7.7e6 at load 3, workqueue 2.6/2.3e6), so the engine times
its own steps on all threads and on one and keeps the faster, re-checking the other now and
then with short probes. One thread runs kernels compiled serially, which do not use the
threading layer at all, so whichever layers are installed the engine is never slower than
its serial step (a workqueue region cost 16-80 us on a busy machine, TBB's 2-thread step ran
at 0.1-1.8e6 particle-steps/s against 7.8-16e6 on one thread). Results do not depend on the
thread count, so this changes only the speed.
"""

from __future__ import annotations

import os

import numba

#: layer order set before the first parallel call, fastest first
PRIORITY = ("omp", "workqueue", "tbb")
#: spins of an idle GNU OpenMP thread before it sleeps (see the module docstring)
SPINCOUNT = "30000"


def prefer_openmp() -> bool:
    """Put OpenMP first in numba's layer order unless the user chose a layer or an order, and
    make OpenMP's idle threads spin only briefly unless the user chose how they wait.

    Both go into the environment, so child processes (the sweep's workers) and numba's own
    config reloads keep them (the OpenMP runtime reads its variables when numba loads it, at
    the first parallel call). Returns whether the layer order was set here. It only has an
    effect before numba starts its threads.
    """
    if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
        os.environ["GOMP_SPINCOUNT"] = SPINCOUNT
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
    """Picks the thread count of the engine's steps by timing them: all threads or one.

    The engine asks :meth:`plan` how to spend the steps of an advance: each option is first
    warmed up with ``warm_steps`` untimed steps (compiling or loading its kernels, starting the
    threads), then timed once over ``probe_steps`` steps; after that the advances run on the
    cheaper option (smoothed seconds per step, timed on every run), and now and then a short
    run of ``probe_steps`` on the other one notices a change of load or pile. The probes are
    spaced ``probe_every * probe_steps * R`` steps apart, R the other option's cost over the
    cheaper one's, so probing costs at most about ``1/probe_every`` of the time however slow
    the other option is (TBB's two threads ran 5-100x slower than one on a busy machine:
    whole advances on them would have cost more than the rest of a run).

    Examples
    --------
    >>> c = ThreadChooser(2, probe_every=4, probe_steps=50, warm_steps=5)
    >>> c.plan(1000), c.plan(995)       # warm up, then time, all threads
    ((2, 5, False), (2, 50, True))
    >>> c.record(2, 50, 0.2); c.plan(945), c.plan(940)  # warm up, then time, one thread
    ((1, 5, False), (1, 50, True))
    >>> c.record(1, 50, 0.05); c.best, c.plan(890)      # one thread is 4x cheaper here
    (1, (1, 890, True))
    """

    def __init__(self, many: int, probe_every: int = 32, probe_steps: int = 32, warm_steps: int = 4):
        if many < 2:
            raise ValueError(f"ThreadChooser needs at least 2 threads to choose from, got {many}")
        self.options = (int(many), 1)
        self.probe_every, self.probe_steps, self.warm_steps = int(probe_every), int(probe_steps), int(warm_steps)
        self.cost: dict[int, float | None] = {o: None for o in self.options}  # s per step
        self._warm: set[int] = set()
        self._since_probe = 0  # steps on the cheaper option since the last probe

    @property
    def best(self) -> int:
        """The cheaper option so far (all threads until both are timed)."""
        if any(c is None for c in self.cost.values()):
            return self.options[0]
        return min(self.options, key=lambda o: self.cost[o])

    def plan(self, left: int) -> tuple[int, int, bool]:
        """``(threads, steps, timed)``: the next run of an advance with ``left`` steps to go."""
        for option in self.options:
            if option not in self._warm:
                self._warm.add(option)
                return option, min(left, self.warm_steps), False
            if self.cost[option] is None:
                return option, min(left, self.probe_steps), True
        best = self.best
        other = self.options[1] if best == self.options[0] else self.options[0]
        ratio = max(1.0, self.cost[other] / self.cost[best])
        if self._since_probe >= self.probe_every * self.probe_steps * ratio:
            self._since_probe = 0
            return other, min(left, self.probe_steps), True
        self._since_probe += left
        return best, left, True

    def record(self, threads: int, steps: int, seconds: float) -> None:
        """A timed run of :meth:`plan`: ``steps`` steps on ``threads`` threads in ``seconds`` (wall).

        Runs shorter than ``probe_steps`` (the end of an advance) are too short to time."""
        if steps < self.probe_steps or threads not in self.cost:
            return
        c = seconds / steps
        old = self.cost[threads]
        self.cost[threads] = c if old is None else 0.5 * (old + c)
