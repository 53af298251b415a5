"""slopewatch.sim: the bonded-particle DEM of the soil slope and the frame log it publishes.

Everything here is in SI units (m, s, kg, N, Pa). Millimetres appear only at the user
interface (scenario TOML keys ending in ``_mm`` and CLI options).

Importing this package is cheap: numba kernels live in :mod:`sim.kernels` and are imported
only by the engine, never by the log reader. The version of slopewatch is
``slopewatch.__version__`` (one place); this package carries only the log format's version.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Version of the frame-log format (see :mod:`sim.log`). Bump on incompatible changes.
#: 2: compact frames (float32 byte planes, rebuilt columns, lz4); 3: the same with narrow
#: contact differences, uncompressed buffers and zstd frame chunks; docs/log-format.md.
LOG_FORMAT_VERSION = "3"
#: Format versions the readers accept (version-1 and version-2 logs read as before).
READABLE_LOG_FORMATS = ("1", "2", "3")



def cache_dir(kind: str) -> Path:
    """Where slopewatch caches ``kind`` (``"piles"``, ``"runs"``): ``$SLOPEWATCH_CACHE/<kind>``
    when that variable is set, else ``~/.cache/slopewatch/<kind>``.

    Examples
    --------
    >>> cache_dir("piles").parent == cache_dir("runs").parent
    True
    """
    root = os.environ.get("SLOPEWATCH_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "slopewatch") / kind
