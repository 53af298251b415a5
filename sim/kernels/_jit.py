"""The one set of numba flags every kernel of :mod:`sim.kernels` is compiled with.

``cache=True`` so a user pays the compile cost once, not on every run; ``fastmath=False`` so
results are bit-for-bit reproducible (same inputs, same arrays, on any thread count: the
parallel loops write race-free outputs and every sum runs in a fixed order);
``error_model="numpy"`` drops Python's division-by-zero checks from the inner loops.
"""

from __future__ import annotations

import numba

# Threading layer: numba's default (TBB, else OpenMP, else its own "workqueue"), unless the
# user sets NUMBA_THREADING_LAYER. Measured on 2 cores (bench_sim, paper-size bonded pile):
# on an idle machine OpenMP ran 11.6e6 particle-steps/s against workqueue's 3.6e6, and a
# 265-grain quick run took 0.6 s against 6.5 s; but OpenMP's threads spin-wait between the two
# parallel loops of every step, so on a machine whose cores are oversubscribed (load average 6)
# it fell to 1.5e6 against workqueue's 6.3e6. Oversubscribed users: NUMBA_THREADING_LAYER=workqueue.

JIT_FLAGS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: serial kernel
jit = numba.njit(**JIT_FLAGS)
#: kernel with ``numba.prange`` loops spread over the threads
jit_parallel = numba.njit(parallel=True, **JIT_FLAGS)
#: small device function inlined into its callers at numba IR level (the per-pair and
#: per-grain bodies: called with many arrays, a real call would cost more than the body)
jit_inline = numba.njit(inline="always", **JIT_FLAGS)
