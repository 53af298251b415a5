"""The one set of numba flags every kernel of :mod:`sim.kernels` is compiled with.

``cache=True`` so a user pays the compile cost once, not on every run; ``fastmath=False`` so
results are bit-for-bit reproducible (same inputs, same arrays, on any thread count: the
parallel loops write race-free outputs and every sum runs in a fixed order);
``error_model="numpy"`` drops Python's division-by-zero checks from the inner loops.
"""

from __future__ import annotations

import types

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
#: a parallel kernel compiled serially (:func:`serial_copy`): without numba's reference counting
#: (these kernels allocate nothing), which inside a serial loop over inlined bodies costs an
#: atomic increment and decrement per array and iteration -- 3x the step's time
jit_serial = numba.njit(_nrt=False, **JIT_FLAGS)
#: small device function inlined into its callers at numba IR level (the per-pair and
#: per-grain bodies: called with many arrays, a real call would cost more than the body)
jit_inline = numba.njit(inline="always", **JIT_FLAGS)


def serial_copy(kernel, name: str, **swap):
    """The Python function behind ``kernel``, as a new function called ``name`` whose globals
    have ``swap`` put in -- to compile a parallel kernel (or a kernel calling them) once more
    with :data:`jit` as a serial one that never touches the threading layer (``prange`` runs
    as ``range``). The new name keeps numba's cache entries of the two apart."""
    fn = getattr(kernel, "py_func", kernel)  # a plain function under NUMBA_DISABLE_JIT
    scope = dict(fn.__globals__)
    scope.update(swap)
    copy = types.FunctionType(fn.__code__, scope, name, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = name
    copy.__doc__ = fn.__doc__
    copy.__module__ = fn.__module__
    return copy
