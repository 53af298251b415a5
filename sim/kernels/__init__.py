"""Numba kernels of the DEM: pure functions over contiguous arrays (no I/O, no clock reads).

Modules: :mod:`~sim.kernels.contact` (Hertz-Mindlin), :mod:`~sim.kernels.bond` (parallel
bonds), :mod:`~sim.kernels.neighbours` (cell/Verlet list), :mod:`~sim.kernels.step` (the two
parallel passes and the step loop), :mod:`~sim.kernels.params` (parameter vector layout).
All share the flags in :mod:`~sim.kernels._jit`.
"""
