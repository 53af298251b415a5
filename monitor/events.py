"""What the monitor emits: metrics, alarm, lag and summary events (frozen, ``to_dict()`` each).

:class:`~monitor.online.Monitor` makes them, the sinks of :mod:`monitor.sinks` write them.
Times are simulated seconds; ``to_dict()`` gives the JSON-lines form (``type`` first).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from .detectors import Alarm
from .metrics import NetworkMetrics

__all__ = ["AlarmEvent", "Event", "LagEvent", "MetricsEvent", "Summary", "finite_or_none"]


def finite_or_none(v: Any) -> Any:
    """NaN and infinities as None (JSON has neither)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass(frozen=True)
class MetricsEvent:
    """Metrics of one region at one frame (``recomputed`` is False when the network was unchanged)."""

    t: float
    frame: int
    region: str
    metrics: NetworkMetrics
    recomputed: bool
    type: str = field(default="metrics", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "t": self.t, "frame": self.frame, "region": self.region,
                **self.metrics.to_dict(), "recomputed": self.recomputed}


@dataclass(frozen=True)
class AlarmEvent:
    """A detector fired on ``metric`` of ``region``."""

    region: str
    metric: str
    alarm: Alarm
    type: str = field(default="alarm", init=False)

    def to_dict(self) -> dict[str, Any]:
        a = self.alarm
        return {"type": self.type, "onset_time_s": a.onset_time, "detected_time_s": a.detected_time,
                "delay_s": a.delay, "region": self.region, "metric": self.metric,
                "before": a.before, "after": a.after, "direction": a.direction,
                "onset_frame": a.onset_index, "detected_frame": a.detected_index}


@dataclass(frozen=True)
class LagEvent:
    """The monitor is behind the simulator by ``frames`` frames and ``seconds`` of wall time."""

    t: float
    frame: int
    frames: int
    seconds: float
    type: str = field(default="lag", init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "t": self.t, "frame": self.frame, "frames": self.frames,
                "seconds": self.seconds}


@dataclass(frozen=True)
class Summary:
    """End of a monitored run.

    ``alarm_time_s`` is the onset of the first alarm on the alarm region's watched metric
    (the paper compares the start of the jump with the E velocity peak), ``e_peak_time_s``
    the time of the E probe's most negative ``vy``; ``alarm_minus_peak_s`` their difference.
    """

    frames: int
    alarm_time_s: float | None
    alarm_detected_time_s: float | None
    alarm_region: str
    alarm_metric: str
    alarm_before: float | None
    alarm_after: float | None
    e_peak_time_s: float | None
    e_peak_vy_m_s: float | None
    alarm_minus_peak_s: float | None
    bonds_broken: int
    t_end_s: float | None
    status: str
    edge_rule: str
    alarms: tuple[dict[str, Any], ...] = ()
    type: str = field(default="summary", init=False)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["alarms"] = list(self.alarms)
        return {"type": d.pop("type"), **d}


Event = MetricsEvent | AlarmEvent | LagEvent | Summary
