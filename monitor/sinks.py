"""Where monitor events go: text lines, JSON lines, a Parquet table, MCAP channels.

Every sink has ``write(event)`` and ``close()``; :func:`monitor.online.run` writes every
event to every sink and closes them at the end, also when the records end early.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any, Protocol, TextIO

from .events import AlarmEvent, Event, LagEvent, MetricsEvent, Summary, finite_or_none
from .metrics import NetworkMetrics

__all__ = ["JsonLinesSink", "McapSink", "ParquetSink", "Sink", "TextSink", "alarm_line", "metrics_table",
           "summary_lines"]


class Sink(Protocol):
    def write(self, event: Event) -> None: ...
    def close(self) -> None: ...


def _fmt(v: float, spec: str = ".4g") -> str:
    return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def alarm_line(event: AlarmEvent) -> str:
    """The human alarm line: time, region, metric before and after, delay."""
    a = event.alarm
    return (f"ALARM t={a.detected_time:.4f} s  region {event.region}  {event.metric} "
            f"{_fmt(a.before)} -> {_fmt(a.after)} ({a.direction})  onset {a.onset_time:.4f} s  "
            f"delay {a.delay * 1e3:.1f} ms")


def summary_lines(s: Summary) -> list[str]:
    def t(v):
        return "none" if v is None else f"{v:.4f} s"
    lines = [f"summary: {s.frames} frames, status {s.status}, edge rule {s.edge_rule}",
             f"  alarm ({s.alarm_region} {s.alarm_metric}) onset {t(s.alarm_time_s)}, "
             f"detected {t(s.alarm_detected_time_s)}",
             f"  E velocity peak {t(s.e_peak_time_s)}"
             + ("" if s.e_peak_vy_m_s is None else f" (vy = {s.e_peak_vy_m_s * 1e3:.2f} mm/s)"),
             f"  alarm - peak {t(s.alarm_minus_peak_s)}, bonds broken {s.bonds_broken}"]
    return lines


class TextSink:
    """Human lines: the watched region's metrics every ``every`` frames, alarms, lag, summary."""

    def __init__(self, stream: TextIO | None = None, region: str | None = "II", every: int = 1):
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every!r}")
        self.stream = stream if stream is not None else sys.stdout
        self.region, self.every = region, every

    def _print(self, line: str) -> None:
        print(line, file=self.stream, flush=True)

    def write(self, event: Event) -> None:
        if isinstance(event, MetricsEvent):
            if (self.region is None or event.region == self.region) and event.frame % self.every == 0:
                m = event.metrics
                self._print(f"t={event.t:.4f} s  {event.region:>4}  <k>={_fmt(m.avg_degree)}  "
                            f"C={_fmt(m.clustering)}  L={_fmt(m.avg_shortest_path)}  "
                            f"comps={m.components}  E={_fmt(m.efficiency)}")
        elif isinstance(event, AlarmEvent):
            self._print(alarm_line(event))
        elif isinstance(event, LagEvent):
            self._print(f"lag: monitor {event.frames} frames / {event.seconds:.3f} s behind "
                        f"the simulator at t={event.t:.4f} s")
        elif isinstance(event, Summary):
            for line in summary_lines(event):
                self._print(line)

    def close(self) -> None:
        self.stream.flush()


class JsonLinesSink:
    """One JSON object per event (``type`` = metrics, alarm, lag, summary); NaN -> null."""

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream if stream is not None else sys.stdout

    def write(self, event: Event) -> None:
        d = {k: finite_or_none(v) for k, v in event.to_dict().items()}
        self.stream.write(json.dumps(d, allow_nan=False) + "\n")
        self.stream.flush()

    def close(self) -> None:
        self.stream.flush()


class ParquetSink:
    """All metrics events as one Parquet table (one row per region per frame); the alarms and
    the summary go into the table's metadata as JSON."""

    def __init__(self, path):
        self.path = path
        self.rows: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {"alarms": []}

    def write(self, event: Event) -> None:
        if isinstance(event, MetricsEvent):
            d = event.to_dict()
            d.pop("type")
            self.rows.append(d)
        elif isinstance(event, AlarmEvent):
            self.meta["alarms"].append({k: finite_or_none(v) for k, v in event.to_dict().items()})
        elif isinstance(event, Summary):
            self.meta["summary"] = {k: finite_or_none(v) for k, v in event.to_dict().items()}

    def close(self) -> None:
        import pyarrow.parquet as pq

        from sim.outputs import atomic_output

        table = metrics_table(self.rows)
        table = table.replace_schema_metadata({"slopewatch.monitor": json.dumps(self.meta)})
        with atomic_output(self.path) as tmp:  # a failed write leaves no half table
            pq.write_table(table, tmp)


def metrics_table(rows: list[dict[str, Any]]):
    """A pyarrow table of metrics rows (columns fixed even when there are no rows)."""
    import pyarrow as pa

    ints = {"frame", "nodes", "edges", "components"}
    cols = ["t", "frame", "region", *NetworkMetrics.__dataclass_fields__, "recomputed"]
    types = {c: pa.int64() if c in ints else pa.float64() for c in cols}
    types["region"], types["recomputed"] = pa.string(), pa.bool_()
    return pa.table({c: pa.array([r[c] for r in rows], type=types[c]) for c in cols})


_METRICS_SCHEMA = {"type": "object", "properties": {
    "t": {"type": "number"}, "frame": {"type": "integer"}, "region": {"type": "string"},
    **{k: {"type": ["number", "null"]} for k in NetworkMetrics.__dataclass_fields__}}}
_ALARM_SCHEMA = {"type": "object", "properties": {
    k: {"type": ["number", "string", "null"]} for k in
    ("onset_time_s", "detected_time_s", "delay_s", "region", "metric", "before", "after", "direction")}}
_SUMMARY_SCHEMA = {"type": "object"}


class McapSink:
    """Metrics per region on ``/monitor/metrics/<region>``, alarms on ``/monitor/alarm`` and the
    summary on ``/monitor/summary``, as JSON MCAP channels (message time = simulated time)."""

    def __init__(self, path):
        from sim.log import McapJsonWriter

        self.writer = McapJsonWriter(path)
        self._t = 0.0

    def write(self, event: Event) -> None:
        d = {k: finite_or_none(v) for k, v in event.to_dict().items()}
        if isinstance(event, MetricsEvent):
            self._t = event.t
            self.writer.write(f"/monitor/metrics/{event.region}", event.t, d, _METRICS_SCHEMA)
        elif isinstance(event, AlarmEvent):
            self.writer.write("/monitor/alarm", event.alarm.detected_time, d, _ALARM_SCHEMA)
        elif isinstance(event, Summary):
            self.writer.write("/monitor/summary", self._t, d, _SUMMARY_SCHEMA)

    def close(self) -> None:
        close = getattr(self.writer, "close", None) or getattr(self.writer, "finish", None)
        if close is not None:
            close()
