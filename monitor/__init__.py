"""slopewatch.monitor: force-chain networks, per-region metrics, detectors and the online loop.

The monitor reads frames only through :mod:`sim.log`; it never imports numba.
"""
