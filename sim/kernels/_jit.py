"""The one set of numba flags every kernel of :mod:`sim.kernels` is compiled with.

``cache=True`` so a user pays the compile cost once, not on every run; ``fastmath=False`` so
results are bit-for-bit reproducible (same inputs, same arrays, on any thread count: the
parallel loops write race-free outputs and every sum runs in a fixed order);
``error_model="numpy"`` drops Python's division-by-zero checks from the inner loops.
"""

from __future__ import annotations

import os

import numba

# Threading layer: numba's own "workqueue" unless the user chose one (NUMBA_THREADING_LAYER).
# OpenMP's threads spin-wait between the two parallel loops of every step; on a machine whose
# cores are shared that collapsed the 2-thread speed to a quarter of the 1-thread speed
# (bench_sim, load average 6 on 2 cores: omp 1.5e6 vs workqueue 6.3e6 particle-steps/s).
# It must be set before the first parallel loop runs.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

JIT_FLAGS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: serial kernel
jit = numba.njit(**JIT_FLAGS)
#: kernel with ``numba.prange`` loops spread over the threads
jit_parallel = numba.njit(parallel=True, **JIT_FLAGS)
#: small device function inlined into its callers at numba IR level (the per-pair and
#: per-grain bodies: called with many arrays, a real call would cost more than the body)
jit_inline = numba.njit(inline="always", **JIT_FLAGS)
