"""slopewatch.monitor: force-chain networks, per-region metrics, detectors and the online loop.

The monitor reads frames only through :mod:`sim.log`; it imports numba for its graph kernels
(:mod:`monitor.kernels`: the exact distance histograms, the sampled searches) when it computes
its first region's metrics, never the simulator's engine. Public names
are re-exported here and imported on first use (PEP 562), so ``slopewatch monitor --help``
does not pay for igraph.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "EdgeRule": "network", "EDGE_RULES": "network", "DEFAULT_EDGE_RULE": "network",
    "make_edge_rule": "network",
    "Region": "regions", "RegionLayout": "regions", "RegionError": "regions",
    "Membership": "regions", "default_regions": "regions", "load_regions": "regions",
    "NetworkMetrics": "metrics", "METRIC_NAMES": "metrics", "graph_metrics": "metrics",
    "networkx_metrics": "metrics", "region_metrics": "metrics", "EXACT_MAX_NODES": "metrics",
    "sampled_metrics": "sampled", "SampledMetrics": "sampled", "SampledPathsWarning": "online",
    "Alarm": "detectors", "Detector": "detectors", "JumpDetector": "detectors", "DETECTORS": "detectors",
    "make_detector": "detectors", "DEFAULT_DETECTOR": "detectors",
    "Monitor": "online", "MonitorError": "online", "LagMeter": "online", "run": "online",
    "MetricsEvent": "events", "AlarmEvent": "events", "LagEvent": "events", "Summary": "events",
    "TextSink": "sinks", "JsonLinesSink": "sinks", "ParquetSink": "sinks", "McapSink": "sinks",
    "metrics_table": "sinks",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
