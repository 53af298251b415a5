"""slopewatch: early warning of granular slope failure from the contact-force network.

The package is the front door: the version, the ``slopewatch`` command
(:mod:`slopewatch.cli`, also ``python -m slopewatch``), the demo (:mod:`slopewatch.demo`),
and the public API re-exported from its three parts, ``sim`` (the DEM, scenarios, packing,
the frame log), ``monitor`` (networks, regions, metrics, detectors, the online loop) and
``replay`` (replay, figures, the studies). Names are imported on first use (PEP 562), so
``import slopewatch`` and ``slopewatch --help`` stay instant.

The three parts are installed as top-level packages of their own, names other projects may
also use; importing slopewatch checks that they are the ones installed beside it (see the
README, "Package names").

Examples
--------
>>> import slopewatch
>>> slopewatch.load_scenario("quick").name
'quick'
>>> "replay_log" in slopewatch.__all__
True
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path

#: The version of slopewatch, in this one place (pyproject.toml reads it from here).
__version__ = "0.1.0"

#: public name -> module it lives in
_EXPORTS = {
    "Scenario": "sim.scenario", "ScenarioError": "sim.scenario", "load_scenario": "sim.scenario",
    "builtin_scenarios": "sim.scenario",
    "load_or_build_pile": "sim.packing", "run_scenario": "sim.run",
    "LogWriter": "sim.log", "LogReader": "sim.log", "LogFormatError": "sim.log",
    "LogTruncatedWarning": "sim.log", "open_log": "sim.log", "follow_log": "sim.log",
    "read_stream": "sim.log", "open_records": "sim.log", "recover_log": "sim.log",
    "export_parquet": "sim.log",
    "Monitor": "monitor.online", "run_monitor": "monitor.online", "EDGE_RULES": "monitor.network",
    "DETECTORS": "monitor.detectors", "JumpDetector": "monitor.detectors",
    "replay_log": "replay.session", "RunSummary": "replay.summary",
    "validate": "replay.studies.validate", "srm": "replay.studies.srm", "sweep": "replay.studies.sweep",
    "run_demo": "slopewatch.demo",
}
_RENAMED = {"run_monitor": "run"}

__all__ = ["__version__", *sorted(_EXPORTS)]


def _check_parts() -> None:
    """The generic top-level names must resolve to the parts installed beside this package."""
    home = Path(__file__).resolve().parent.parent
    for part in ("sim", "monitor", "replay"):
        spec = importlib.util.find_spec(part)
        where = None if spec is None or not spec.origin else Path(spec.origin).resolve().parent.parent
        if where != home:
            raise ImportError(f"slopewatch: the top-level package {part!r} is "
                              f"{'missing' if spec is None else spec.origin}, not slopewatch's "
                              f"({home / part}); another installed project uses the same name "
                              "(see slopewatch's README, 'Package names')")


_check_parts()


def __getattr__(name: str):
    if name in _EXPORTS:
        module = importlib.import_module(_EXPORTS[name])
        value = getattr(module, _RENAMED.get(name, name))
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
