"""Replay a finished or crashed log through the same monitor code as a live run.

:func:`replay_log` reads the log with :func:`sim.log.open_log`, feeds every record to a
:class:`monitor.online.Monitor` via :func:`monitor.online.run` (the function the live monitor
uses), and on the side keeps what the macro-response analysis needs (E probe, plate, bond
breaks, the first and last frames and a few snapshots). Same log -> same metrics and alarm as
the live run, to the last digit, because it is the same code on the same records.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from monitor.online import Monitor, MetricsEvent, Summary, metrics_table, run
from sim.frame import BondBreak, Frame, PlateSample, ProbeSample
from sim.log import open_log
from sim.scenario import Scenario

from .probe_e import MODES as PROBE_MODES, ProbeSeries, ProbeTracker, summary_fields
from .response import CrackSurface, SlipSurface, break_burst_time, crack_surface, slip_surface


@dataclass
class ReplayResult:
    """Everything a replay produced.

    ``summary`` is the monitor's; ``metrics`` one row per region per frame (a pyarrow
    table); ``snapshots`` maps requested times (s) to the first frame at or after them.
    """

    path: Path
    scenario: Scenario
    summary: Summary
    metrics: Any
    probe: list[ProbeSample]
    plate: list[PlateSample]
    breaks: list[BondBreak]
    first_frame: Frame | None
    last_frame: Frame | None
    snapshots: dict[float, Frame] = field(default_factory=dict)
    slip: CrackSurface | None = None
    displacement_slip: SlipSurface | None = None
    #: probe E recomputed from the frames in both readings (:mod:`replay.probe_e`)
    probe_series: dict[str, ProbeSeries] = field(default_factory=dict)

    @property
    def lead_time_s(self) -> float | None:
        """E peak time minus alarm *detection* time, s: positive = a true early warning."""
        s = self.summary
        if s.alarm_detected_time_s is None or s.e_peak_time_s is None:
            return None
        return s.e_peak_time_s - s.alarm_detected_time_s

    def region_change(self, metric: str, region: str | None = None) -> float | None:
        """Last minus first finite value of ``metric`` in ``region`` (default the alarm region)."""
        region = region or self.summary.alarm_region
        names = self.metrics.column_names if self.metrics is not None else []
        if metric not in names or "region" not in names:
            return None
        vals = [v for g, v in zip(self.metrics.column("region").to_pylist(), self.metrics.column(metric).to_pylist())
                if g == region and v is not None and math.isfinite(v)]
        return vals[-1] - vals[0] if len(vals) >= 2 else None

    def to_json(self) -> dict[str, Any]:
        """The ``slopewatch replay --json`` summary (SI units)."""
        s = self.summary
        first_alarm = next((a for a in s.alarms if a.get("region") == s.alarm_region
                            and a.get("metric") == s.alarm_metric), None)
        burst = break_burst_time(self.breaks)
        return {
            "log": str(self.path),
            "frames": s.frames,
            "alarm_time_s": s.alarm_time_s,
            "alarm_detected_time_s": s.alarm_detected_time_s,
            "detection_delay_s": (None if s.alarm_time_s is None else s.alarm_detected_time_s - s.alarm_time_s),
            "e_peak_time_s": s.e_peak_time_s,
            "e_peak_vy_m_s": s.e_peak_vy_m_s,
            "alarm_minus_peak_s": s.alarm_minus_peak_s,
            "lead_time_s": self.lead_time_s,
            "slip_angle_deg": None if self.slip is None else self.slip.angle_deg,
            "slide_mm": None if self.slip is None else self.slip.slide * 1e3,
            "crack_time_s": None if self.slip is None else self.slip.time,
            "alarm_minus_crack_s": (None if self.slip is None or s.alarm_time_s is None
                                    else s.alarm_time_s - self.slip.time),
            "displacement_slip_angle_deg": (None if self.displacement_slip is None
                                            else self.displacement_slip.angle_deg),
            "bonds_broken": s.bonds_broken,
            "first_break_time_s": min((b.t for b in self.breaks), default=None),
            "break_burst_time_s": burst,
            "alarm_minus_burst_s": (None if s.alarm_time_s is None or burst is None else s.alarm_time_s - burst),
            "status": s.status,
            "edge_rule": s.edge_rule,
            "plate_x_mm": self.scenario.plate.x * 1e3,
            "plate_position": self.scenario.plate.position,
            "seed": self.scenario.seed,
            "strength_reduction": self.scenario.strength_reduction,
            "probe_e_mode": self.scenario.probe_e.mode,
            # the paper's zone II trends (4.1): degree falls, clustering rises, the path jumps
            "alarm_region_avg_degree_change": self.region_change("avg_degree"),
            "alarm_region_clustering_change": self.region_change("clustering"),
            "alarm_region_efficiency_change": self.region_change("efficiency"),
            "alarm_region_components_change": self.region_change("components"),
            "alarm_direction": None if first_alarm is None else first_alarm.get("direction"),
            **{k: v for m in PROBE_MODES if m in self.probe_series
               for k, v in summary_fields(self.probe_series[m], s.alarm_time_s,
                                          self.scenario.plate.load_duration).items()},
        }


class _MetricsCollector:
    """A monitor sink keeping every metrics row."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def write(self, event) -> None:
        if isinstance(event, MetricsEvent):
            d = event.to_dict()
            d.pop("type")
            self.rows.append(d)

    def close(self) -> None:
        pass


def _paced(records: Iterable, speed: float | None) -> Iterator:
    """Yield records no faster than ``speed`` x simulated time (None = as fast as possible)."""
    if not speed:
        yield from records
        return
    start = time.perf_counter()
    t0 = None
    for r in records:
        if isinstance(r, Frame):
            t0 = r.t if t0 is None else t0
            wait = (r.t - t0) / speed - (time.perf_counter() - start)
            if wait > 0:
                time.sleep(wait)
        yield r


def replay_log(path: str | Path, *, monitor: Monitor | None = None, sinks: Sequence = (),
               speed: float | None = None, snapshot_times: Sequence[float] = ()) -> ReplayResult:
    """Replay one log through the monitor.

    Parameters
    ----------
    path : log file (finished or crashed; a cut-off log replays to its last complete frame)
    monitor : a configured :class:`monitor.online.Monitor`; default one for the log's scenario
    sinks : extra monitor sinks (text, JSON lines, Parquet, MCAP), as for the live monitor
    speed : pace at this many times simulated time; None = as fast as possible
    snapshot_times : times (s) at which to keep a frame (velocity-field figures)

    Returns
    -------
    ReplayResult
    """
    path = Path(path)
    probe: list[ProbeSample] = []
    plate: list[PlateSample] = []
    breaks: list[BondBreak] = []
    frames: dict[str, Frame] = {}
    snapshots: dict[float, Frame] = {}
    pending = sorted(snapshot_times)

    with open_log(path) as log:
        scenario = Scenario.from_dict(log.scenario)
        mon = monitor if monitor is not None else Monitor(scenario)
        collector = _MetricsCollector()
        tracker = ProbeTracker(scenario.probe_e_xy, scenario.probe_e.radius)

        def tap(records: Iterable) -> Iterator:
            for r in records:
                if isinstance(r, Frame):
                    tracker.update(r)
                    frames.setdefault("first", r)
                    frames["last"] = r
                    while pending and r.t >= pending[0] - 1e-12:
                        snapshots[pending.pop(0)] = r
                elif isinstance(r, ProbeSample):
                    probe.append(r)
                elif isinstance(r, PlateSample):
                    plate.append(r)
                elif isinstance(r, BondBreak):
                    breaks.append(r)
                yield r

        summary = run(_paced(tap(log.records()), speed), mon, [collector, *sinks])

    first, last = frames.get("first"), frames.get("last")
    slip = moved = None
    if first is not None and last is not None:
        slip = crack_surface(breaks, first, last, scenario)
        moved = slip_surface(first, last, scenario, min_displacement=scenario.pile.particle_diameter,
                             min_crest_drop=scenario.pile.particle_diameter)
    return ReplayResult(path=path, scenario=scenario, summary=summary, metrics=metrics_table(collector.rows),
                        probe=probe, plate=plate, breaks=breaks, first_frame=first, last_frame=last,
                        snapshots=snapshots, slip=slip, displacement_slip=moved,
                        probe_series={m: tracker.series(m) for m in PROBE_MODES})
