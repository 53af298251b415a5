"""A numba sort shared by the simulator's neighbour list and the monitor's graph kernels.

Imports numba only (not the engine's kernels), so the monitor can use it without pulling in the
DEM (tests/test_monitor_online.py checks that).
"""

from __future__ import annotations

import numba


@numba.njit(inline="always", cache=True, nogil=True, fastmath=False, error_model="numpy")
def insertion_sort(a, lo, hi):
    """Sort ``a[lo:hi]`` in place, ascending (stable). For the few entries of one grain's
    neighbour list, where it beats any general sort; the result never depends on the order
    the entries came in."""
    for u in range(lo + 1, hi):
        v = a[u]
        w = u - 1
        while w >= lo and a[w] > v:
            a[w + 1] = a[w]
            w -= 1
        a[w + 1] = v
