"""slopewatch.replay: a log replayed through the monitor, the macro response, and the figures.

* :mod:`.session` -- :func:`replay_log` (the same monitor code as a live run);
* :mod:`.summary` -- :class:`RunSummary`, the one result schema of a run;
* :mod:`.response` -- E probe series, slip and crack surfaces, bond-break bursts (pure numpy);
* :mod:`.figures` -- figure panels, each drawing into an ``ax``;
* :mod:`.report` -- every figure set (one run, comparisons, demo, srm, sweep);
* :mod:`.studies` -- validate, srm, sweep and their batch plumbing;
* :mod:`.views` -- ParaView (VTK) and Foxglove (MCAP scene) views of a log, the ``log export``/``view`` commands;
* :mod:`.cli` -- the ``replay`` command.
"""
