"""The frame log: a standard MCAP file through which the simulator publishes its run.

The log is the contract between ``sim`` (which writes it), ``monitor`` and ``replay`` (which
read it). It is a plain MCAP file (https://mcap.dev) that stock MCAP tools can open; its
layout is described in ``docs/log-format.md``. This package is the only part of slopewatch
that imports ``mcap``; it never imports numba. One module per job:

======================  =======================================================================
:mod:`.format`          names, channels, JSON schemas, the Arrow frame codec, errors
:mod:`.writer`          :class:`LogWriter` (a run's log), :class:`McapJsonWriter` (JSON channels)
:mod:`.parser`          the incremental MCAP record splitter and decoder the readers share
:mod:`.readers`         the :class:`LogReader` protocol; :func:`follow_log`, :func:`read_stream`
:mod:`.logfile`         :func:`open_log`: a finished file by its index, a crashed one by a scan
:mod:`.source`          :func:`open_records`: a command-line source -> its reader and scenario
:mod:`.export`          :func:`export_parquet`
:mod:`.recover`         :func:`recover_log`
======================  =======================================================================

Every reader is a context manager with ``records()``, ``scenario`` and ``finished``.

Examples
--------
>>> import io, numpy as np
>>> from sim.frame import Contacts, Frame, Particles, RunEnd
>>> p = Particles.from_arrays(id=[0, 1], x=[0.0, 0.003], y=[0.0, 0.0], vx=[0, 0], vy=[0, 0],
...                           omega=[0, 0], radius=[0.0015, 0.0015])
>>> c = Contacts.from_arrays(i=[0], j=[1], fn=[2.0], fn_contact=[2.0], fn_bond=[0.0],
...                          ft=[0.1], bonded=[1])
>>> buf = io.BytesIO()
>>> with LogWriter(buf, {"name": "doc"}, "0.1.0") as w:
...     w.write_frame(Frame(0, 0.0, p, c))
...     w.finish(RunEnd(t=0.0, frames=1, status="finished"))
>>> _ = buf.seek(0)
>>> [type(r).__name__ for r in read_stream(buf)]
['Frame', 'RunEnd']
"""

from .export import export_parquet
from .format import TOPICS, LogFormatError, LogTruncatedWarning, RawMessage
from .logfile import LogFile, open_log
from .readers import LogFollower, LogReader, LogStream, follow_log, read_stream
from .recover import recover_log
from .source import open_records
from .writer import LogWriter, McapJsonWriter

__all__ = [
    "LogFile",
    "LogFollower",
    "LogFormatError",
    "LogReader",
    "LogStream",
    "LogTruncatedWarning",
    "LogWriter",
    "McapJsonWriter",
    "RawMessage",
    "TOPICS",
    "export_parquet",
    "follow_log",
    "open_log",
    "open_records",
    "read_stream",
    "recover_log",
]
