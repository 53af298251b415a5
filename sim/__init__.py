"""slopewatch.sim: the bonded-particle DEM of the soil slope and the frame log it publishes.

Everything here is in SI units (m, s, kg, N, Pa). Millimetres appear only at the user
interface (scenario TOML keys ending in ``_mm`` and CLI options).

Importing this package is cheap: numba kernels live in :mod:`sim.kernels` and are imported
only by the engine, never by the log reader.
"""

__version__ = "0.1.0"

#: Version of the frame-log format (see :mod:`sim.log`). Bump on incompatible changes.
LOG_FORMAT_VERSION = "1"
