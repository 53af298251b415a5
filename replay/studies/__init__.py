"""Studies: many runs, each simulated (or reused), replayed and summarised.

* :mod:`.validate` -- alarm timing against the E velocity peak for plate positions A-D;
* :mod:`.srm` -- the strength-reduction safety factor by bisection;
* :mod:`.sweep` -- a cartesian parameter sweep from a TOML spec;
* :mod:`.batch` -- where their runs execute, the run-log cache, packing each pile once;
* :mod:`.cli` -- the ``validate``, ``srm`` and ``sweep`` commands.

Every row they write holds a run's :class:`replay.summary.RunSummary` columns.
"""
