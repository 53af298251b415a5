"""Which numba threading layer runs the parallel kernels, and how many threads it gets.

numba's own order is TBB, then OpenMP, then its "workqueue". For this engine -- a step of a
paper-size pile is two parallel regions of 0.1-0.2 ms of work each -- the order here is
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

When the layer that ends up running is not OpenMP (OpenMP missing, or chosen by the user), the
engine defaults to one thread (:func:`default_threads`): on the measured machine neither
workqueue nor TBB beat one thread on a paper-size pile. An explicit ``threads=`` still wins.
"""

from __future__ import annotations

import os

import numba

#: layer order set before the first parallel call, fastest first
PRIORITY = ("omp", "workqueue", "tbb")
#: layers whose 2-thread step beat one thread on a paper-size pile (see the module docstring)
FAST_LAYERS = frozenset({"omp"})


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


def default_threads(n_particles: int, parallel_min_particles: int) -> int:
    """Threads the engine uses when not told: all of numba's on a fast layer and a pile of at
    least ``parallel_min_particles`` grains, else 1."""
    if n_particles < parallel_min_particles or active_layer() not in FAST_LAYERS:
        return 1
    return numba.config.NUMBA_NUM_THREADS
