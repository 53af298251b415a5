"""The one set of numba flags every kernel of :mod:`sim.kernels` is compiled with.

``cache=True`` so a user pays the compile cost once, not on every run; ``fastmath=False`` so
results are bit-for-bit reproducible (same inputs, same arrays, on any thread count: the
parallel loops write race-free outputs and every sum runs in a fixed order);
``error_model="numpy"`` drops Python's division-by-zero checks from the inner loops.
"""

from __future__ import annotations

import numba

from . import layer

# The threading layer is chosen in :mod:`sim.kernels.layer` (OpenMP first), before any parallel
# kernel can run: every kernel module imports this one.
layer.prefer_openmp()

JIT_FLAGS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: serial kernel
jit = numba.njit(**JIT_FLAGS)
#: kernel with ``numba.prange`` loops spread over the threads
jit_parallel = numba.njit(parallel=True, **JIT_FLAGS)
#: small device function inlined into its callers at numba IR level (the per-pair and
#: per-grain bodies: called with many arrays, a real call would cost more than the body)
jit_inline = numba.njit(inline="always", **JIT_FLAGS)
