"""Replay a finished or crashed log through the same monitor code as a live run.

:func:`replay_log` reads the log with :func:`sim.log.open_log`, feeds every record to a
:class:`monitor.online.Monitor` via :func:`monitor.online.run` (the function the live monitor
uses), and on the side keeps what the macro-response analysis needs (E probe, plate, bond
breaks, the first and last frames and a few snapshots). Same log -> same metrics and alarm as
the live run, to the last digit, because it is the same code on the same records.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from monitor.online import Monitor, MetricsEvent, Summary, metrics_table, run
from sim.frame import BondBreak, Frame, PlateSample, ProbeSample
from sim.log import open_log
from sim.scenario import Scenario

from .response import CrackSurface, SlipSurface, crack_surface, slip_surface
from .summary import RunSummary


@dataclass(frozen=True)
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

    @property
    def lead_time_s(self) -> float | None:
        """E peak time minus alarm *detection* time, s: positive = a true early warning."""
        return self.run_summary.lead_time_s

    @property
    def run_summary(self) -> RunSummary:
        """The run's row in every table of runs (:class:`~replay.summary.RunSummary`)."""
        return RunSummary.from_replay(self)

    def to_dict(self) -> dict[str, Any]:
        """The ``slopewatch replay --json`` summary: :meth:`RunSummary.to_dict`."""
        return self.run_summary.to_dict()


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


def replay_log(path: str | Path, *, monitor: Monitor | Callable[[Scenario], Monitor] | None = None,
               sinks: Sequence = (), speed: float | None = None, snapshot_times: Sequence[float] = (),
               snapshot_fractions: Sequence[float] = ()) -> ReplayResult:
    """Replay one log through the monitor (the log is opened once).

    Parameters
    ----------
    path : log file (finished or crashed; a cut-off log replays to its last complete frame)
    monitor : a configured :class:`monitor.online.Monitor`, or a function making one from the
        log's scenario; default ``Monitor(scenario)``
    sinks : extra monitor sinks (text, JSON lines, Parquet, MCAP), as for the live monitor
    speed : pace at this many times simulated time; None = as fast as possible
    snapshot_times : times (s) at which to keep a frame (velocity-field figures)
    snapshot_fractions : the same as fractions of the log's frame-time span (0 = first frame,
        1 = last), e.g. the paper's Fig. 2 times ``(0.2, 0.6, 0.8, 1.0)``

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
    with open_log(path) as log:
        scenario = Scenario.from_dict(log.scenario)
        mon = monitor(scenario) if callable(monitor) else (monitor or Monitor(scenario))
        t0, t1 = log.t_start or 0.0, log.t_end or 0.0
        pending = sorted([*snapshot_times, *(t0 + f * (t1 - t0) for f in snapshot_fractions)])
        collector = _MetricsCollector()

        def tap(records: Iterable) -> Iterator:
            for r in records:
                if isinstance(r, Frame):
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
                        snapshots=snapshots, slip=slip, displacement_slip=moved)
