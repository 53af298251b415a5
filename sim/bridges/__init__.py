"""Bridges from other simulators: their output -> slopewatch frame logs.

The monitor reads nothing but the frame log, so another DEM code (LIGGGHTS, YADE, MercuryDPM,
...) is monitored by writing its particles and contacts as :class:`sim.frame.Frame` records
with :class:`sim.log.LogWriter`. A bridge is one module here, ``sim/bridges/<simulator>.py``,
with one function ``write_log(source, out, scenario) -> int`` (frames written) that reads the
other code's files with that code's own reader, converts to SI and to the record types of
:mod:`sim.frame` (contacts as pairs ``i < j`` with ``fn = fn_contact + fn_bond``, N), and
writes them in time order. The scenario gives the geometry the monitor's regions come from.
:func:`monitor.synthetic.write_crack_log` is a worked example of a writer that is not the DEM.

Bridges here:

* :mod:`.liggghts` -- LIGGGHTS 3.8 atom and pair dumps, offline or followed while the run
  writes them (``slopewatch log from-liggghts``; ``examples/liggghts/`` has an input).
"""
