"""A command-line log source (a path, ``"-"``, or a path to follow) -> its reader and scenario."""

from __future__ import annotations

import os
import sys
from typing import IO, TYPE_CHECKING

from .logfile import LogFile, open_log
from .readers import LogReader, SequentialReader, follow_log, read_stream

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = ["open_records"]


def open_records(source: str | os.PathLike, follow: bool = False, stdin: IO[bytes] | None = None,
                 stall_timeout: float | None = None,
                 wait_timeout: float | None = None) -> tuple[LogReader, "Scenario"]:
    """The reader a command-line source names, and the log's scenario.

    Parameters
    ----------
    source : str
        Path of the log, or ``"-"`` for a stream on ``stdin`` (default ``sys.stdin.buffer``).
    follow : bool
        Follow a log still being written (ends on its end marker or when the writer is gone).
    stall_timeout, wait_timeout : float, s, optional
        As for :func:`follow_log`.

    Returns
    -------
    (reader, scenario)
        A :class:`LogReader` (use it in a ``with`` block: it holds the file open) and the
        :class:`~sim.scenario.Scenario` (the default one when the log has no record at all,
        so there is nothing to monitor). A follower or stream is read up to its first record
        to learn the scenario; that record is still the first one it gives.
    """
    from ..scenario import Scenario

    reader: LogFile | SequentialReader
    if str(source) == "-":
        reader = read_stream(stdin if stdin is not None else sys.stdin.buffer)
    elif follow:
        reader = follow_log(source, stall_timeout=stall_timeout, wait_timeout=wait_timeout)
    else:
        reader = open_log(source)
        return reader, Scenario.from_dict(reader.scenario)
    try:
        first = reader.peek()
    except BaseException:
        reader.close()
        raise
    return reader, Scenario.from_dict(getattr(reader, "scenario", {}) if first is not None else {})
