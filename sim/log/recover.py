"""Recovering a crashed log: rewrite it as a finished, indexed one through the public API."""

from __future__ import annotations

import os
from typing import Any

from ..frame import RunEnd
from ..outputs import atomic_output, refuse_overwriting_inputs
from .logfile import open_log
from .writer import LogWriter

__all__ = ["recover_log"]


def recover_log(source: str | os.PathLike, dest: str | os.PathLike) -> dict[str, Any]:
    """Rewrite a crashed log as a finished, indexed one (messages copied byte for byte).

    A log without an end-of-run marker gets ``RunEnd(status="error")`` whose message says
    where the original was cut. Returns the frame count, the cut offset and whether a
    marker was added. Warnings of the source (truncation) are the caller's to show. The copy
    keeps the source's format version (its frames are copied as they were encoded).
    """
    refuse_overwriting_inputs([dest], [source])
    # through a temporary file: a failed recovery leaves no half log at ``dest``
    with open_log(source) as log, atomic_output(dest) as tmp, \
            LogWriter(tmp, log.scenario, log.code_version,
                      frame_version=int(log.format_version.split(".")[0])) as writer:
        for message in log.raw_messages():
            writer.write_raw(message)
        if log.run_end is not None:
            writer.finish(log.run_end)
        else:
            writer.finish(RunEnd(t=(log.t_end or 0.0) if log.frame_count else 0.0,
                                 frames=writer.frames, status="error",
                                 message=f"recovered: the log was cut at byte {log.truncated_at} "
                                         f"after {writer.frames} frame(s)"))
    return {"frames": writer.frames, "truncated_at": log.truncated_at,
            "added_run_end": log.run_end is None}
