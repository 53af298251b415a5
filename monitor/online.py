"""The online loop: log records in, per-region metrics and alarm events out.

The events are :mod:`monitor.events`, the sinks that write them :mod:`monitor.sinks`.

:class:`Monitor` is the whole computation and is deterministic: the same records give the same
events to the last digit, whether they come from a file being written (live), a finished log,
a pipe, or replay. :func:`run` drives a monitor over any iterable of records and hands every
event to the sinks; it adds only lag reports, which depend on the wall clock and so are kept
out of the metrics, alarms and summary.

Per frame the monitor extracts the edges once (the edge rule), splits them by region
(membership by first-frame position unless asked otherwise), recomputes the metrics of the
regions whose node or edge set changed (the others keep their values, flagged
``recomputed=False``) and feeds the watched metric(s) to their detectors.

Examples
--------
>>> from sim.scenario import load_scenario
>>> from monitor.synthetic import crack_run
>>> s = load_scenario("paper")
>>> mon = Monitor(s)
>>> events = [e for r in crack_run(s, frames=32, crack_frame=25) for e in mon.process(r)]
>>> [(a.region, a.alarm.onset_index) for a in events if a.type == "alarm"]
[('II', 25)]
>>> mon.summary().alarm_time_s, mon.summary().e_peak_time_s
(0.025, 0.03)
"""

from __future__ import annotations

import gc
import math
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.frame import BondBreak, BondCount, Frame, ProbeSample, RunEnd
from sim.scenario import Scenario

from .detectors import DEFAULT_DETECTOR, DETECTORS, Detector
from .events import AlarmEvent, Event, LagEvent, MetricsEvent, Summary
from .metrics import EXACT_MAX_NODES, METRIC_NAMES, NetworkMetrics, region_metrics
from .network import DEFAULT_EDGE_RULE, EdgeRule, make_edge_rule
from .regions import Membership, RegionLayout, default_regions

if TYPE_CHECKING:
    from .sinks import Sink


class MonitorError(ValueError):
    """The record stream or a monitor setting is invalid (one line saying which)."""


class SampledPathsWarning(UserWarning):
    """A region is big enough that its shortest paths are sampled, not exact (said once)."""


# --- the monitor ---------------------------------------------------------------------------


@dataclass
class _RegionState:
    name: str
    keys: np.ndarray | None = None
    members: np.ndarray | None = None
    metrics: NetworkMetrics | None = None
    announced: bool = False


class Monitor:
    """Turns records into metrics and alarm events.

    Parameters
    ----------
    scenario : Scenario
        Geometry for the default regions (use ``Scenario.from_dict(log.scenario)``).
    edge_rule : str or EdgeRule
        Name (see :mod:`monitor.network`) or a fresh rule object; default ``"persistent"``.
    regions : RegionLayout, optional
        Default :func:`monitor.regions.default_regions` of the scenario.
    membership : {"initial", "current"}
    watch : sequence of (region, metric), optional
        What the detectors watch; default the layout's alarm region's ``avg_shortest_path``.
        The first entry is the summary's alarm.
    detector_factory : str or callable returning a Detector
        A registered detector name (:data:`monitor.detectors.DETECTORS`, default ``"jump"``:
        :class:`JumpDetector` with its defaults) or a callable, called once per watched series.
    exact_max_nodes : int
        Regions of more grains get sampled shortest paths (:func:`monitor.metrics.region_metrics`);
        the choice is announced once per region as a :class:`SampledPathsWarning`.
    path_sources : int, optional
        Breadth-first searches per sampled region and frame (seed 0 every frame, so the same
        frames give the same numbers and the sampling error moves slowly from frame to frame
        instead of flickering).
    """

    def __init__(self, scenario: Scenario, edge_rule: str | EdgeRule = DEFAULT_EDGE_RULE,
                 regions: RegionLayout | None = None, membership: str = "initial",
                 watch: Iterable[tuple[str, str]] | None = None,
                 detector_factory: str | Callable[[], Detector] = DEFAULT_DETECTOR,
                 exact_max_nodes: int = EXACT_MAX_NODES, path_sources: int | None = None):
        self.scenario = scenario
        self.exact_max_nodes = int(exact_max_nodes)
        self.path_sources = path_sources
        if isinstance(detector_factory, str):
            if detector_factory not in DETECTORS:
                raise MonitorError(f"detector {detector_factory!r} is not one of {', '.join(DETECTORS)}")
            detector_factory = DETECTORS[detector_factory]
        self.edge_rule = make_edge_rule(edge_rule) if isinstance(edge_rule, str) else edge_rule
        self.layout = regions if regions is not None else default_regions(scenario)
        self.membership = Membership(self.layout, membership)
        self.watch = tuple(watch) if watch is not None else ((self.layout.alarm_region, "avg_shortest_path"),)
        if not self.watch:
            raise MonitorError("watch needs at least one (region, metric)")
        for region, metric in self.watch:
            if region not in self.layout.names:
                raise MonitorError(f"watched region {region!r} is not one of {list(self.layout.names)}")
            if metric not in METRIC_NAMES:
                raise MonitorError(f"watched metric {metric!r} is not one of {list(METRIC_NAMES)}")
        self.detectors = {w: detector_factory() for w in self.watch}
        self._regions = [_RegionState(r.name) for r in self.layout.regions]
        watched = {region for region, _ in self.watch}
        self._watched_first = [k for k, r in enumerate(self.layout.names) if r in watched]
        self._others = [k for k, r in enumerate(self.layout.names) if r not in watched]
        self._frames = 0
        self._last_index: int | None = None
        self._last_t: float | None = None
        self._e_peak: tuple[float, float] | None = None  # (vy, t)
        self._breaks = 0
        self._broken_count: int | None = None
        self._status = "incomplete"
        self._alarms: list[AlarmEvent] = []

    @property
    def frames(self) -> int:
        """Frames processed so far."""
        return self._frames

    @property
    def alarms(self) -> tuple[AlarmEvent, ...]:
        return tuple(self._alarms)

    def process(self, record) -> list[Event]:
        """Consume one record; return the events it caused.

        For a frame: the metrics of the watched region(s) first, then any alarm, then the
        metrics of the other regions in layout order. :func:`run` hands the events to its
        sinks one by one as they are computed, so a live sink prints an alarm before the rest
        of the frame's regions are computed (that is the alarm latency).
        """
        return list(self._events(record))

    def _events(self, record) -> Iterator[Event]:
        if isinstance(record, Frame):
            yield from self._frame(record)
            return
        if isinstance(record, ProbeSample):
            # the strongest downward velocity; the first one on ties
            if math.isfinite(record.vy) and (self._e_peak is None or record.vy < self._e_peak[0]):
                self._e_peak = (record.vy, record.t)
        elif isinstance(record, BondBreak):
            self._breaks += 1
        elif isinstance(record, BondCount):
            self._broken_count = record.broken_tension + record.broken_shear
        elif isinstance(record, RunEnd):
            self._status = record.status

    def _region(self, k: int, mask: np.ndarray, keys, ei, ej, frame: Frame) -> MetricsEvent:
        state = self._regions[k]
        inside = mask[ei] & mask[ej]
        rkeys = keys[inside]
        members = (np.flatnonzero(mask) if self.membership.mode == "current" or state.members is None
                   else state.members)
        # (with initial membership ``members`` is the kept array itself: no need to compare it)
        unchanged = (state.keys is not None and np.array_equal(rkeys, state.keys)
                     and (members is state.members or np.array_equal(members, state.members)))
        if not unchanged:
            local = np.full(mask.shape[0], -1, dtype=np.int64)
            local[members] = np.arange(len(members))
            edges = np.column_stack((local[ei[inside]], local[ej[inside]]))
            xy = None
            if len(members) > self.exact_max_nodes:
                xy = np.column_stack((frame.particles.x[members], frame.particles.y[members]))
            state.metrics, sampled = region_metrics(len(members), edges, xy, exact_max_nodes=self.exact_max_nodes,
                                                    sources=self.path_sources)
            if sampled is not None and not state.announced:
                state.announced = True
                warnings.warn(f"region {state.name}: {len(members)} grains > {self.exact_max_nodes}: shortest "
                              f"paths sampled from {sampled.sources} seeded breadth-first searches per frame "
                              f"(stated error of avg_shortest_path {sampled.errors['avg_shortest_path']:.2%}, "
                              f"efficiency {sampled.errors['efficiency']:.2%}; monitor.sampled)",
                              SampledPathsWarning, stacklevel=2)
            state.keys, state.members = rkeys, members
        return MetricsEvent(frame.t, frame.index, state.name, state.metrics, not unchanged)

    def _frame(self, frame: Frame) -> Iterator[Event]:
        if self._last_index is not None and (frame.index <= self._last_index or frame.t <= self._last_t):
            raise MonitorError(f"frame {frame.index} (t = {frame.t} s) does not follow frame "
                               f"{self._last_index} (t = {self._last_t} s): frames must not repeat")
        p, c = frame.particles, frame.contacts
        masks = self.membership.masks(p.id, p.x, p.y)
        keys = self.edge_rule.edge_keys(c)
        ei = (keys >> np.int64(32)).astype(np.intp)
        ej = (keys & np.int64(0xFFFFFFFF)).astype(np.intp)
        if len(keys) and max(ei.max(), ej.max()) >= masks.shape[1]:
            raise MonitorError(f"frame {frame.index}: a contact names particle id "
                               f"{int(max(ei.max(), ej.max()))}, which the frame does not have")
        self._last_index, self._last_t = frame.index, frame.t
        self._frames += 1
        values: dict[tuple[str, str], float] = {}
        for k in self._watched_first:
            event = self._region(k, masks[k], keys, ei, ej, frame)
            for w in self.watch:
                if w[0] == event.region:
                    values[w] = getattr(event.metrics, w[1])
            yield event
        for w, det in self.detectors.items():
            had = det.alarm
            det.update(frame.t, values[w])
            if had is None and det.alarm is not None:
                event = AlarmEvent(w[0], w[1], det.alarm)
                self._alarms.append(event)
                yield event
        for k in self._others:
            yield self._region(k, masks[k], keys, ei, ej, frame)

    def summary(self) -> Summary:
        """The run so far in one record (call at the end)."""
        region, metric = self.watch[0]
        alarm = self.detectors[self.watch[0]].alarm
        peak_vy, peak_t = self._e_peak if self._e_peak is not None else (None, None)
        onset = alarm.onset_time if alarm else None
        return Summary(
            frames=self._frames,
            alarm_time_s=onset,
            alarm_detected_time_s=alarm.detected_time if alarm else None,
            alarm_region=region, alarm_metric=metric,
            alarm_before=alarm.before if alarm else None,
            alarm_after=alarm.after if alarm else None,
            e_peak_time_s=peak_t, e_peak_vy_m_s=peak_vy,
            alarm_minus_peak_s=(onset - peak_t) if (onset is not None and peak_t is not None) else None,
            bonds_broken=self._broken_count if self._broken_count is not None else self._breaks,
            t_end_s=self._last_t, status=self._status, edge_rule=self.edge_rule.name,
            alarms=tuple(a.to_dict() for a in self._alarms))


# --- the loop ------------------------------------------------------------------------------


class LagMeter:
    """Estimates how far a live monitor is behind the writer, in frames and wall seconds.

    The log holds no wall clock (same records, same bytes), so the write time of a frame is
    estimated: a frame the reader had to *wait* for was written just before it arrived (an
    anchor, lag 0); a frame that was already there when asked for was written, at the
    writer's recent pace, ``(t - t_anchor) / pace`` after the last anchor. The reader waited
    when fetching the record took longer than the quickest fetch seen lately (pure decoding)
    by more than ``wait_margin`` seconds. No anchor yet (attached to a finished file or
    late): no estimate, no report.

    Parameters
    ----------
    tolerance : float, s
        Lag above this is reported (once per episode of falling behind).
    wait_margin : float, s
    clock : callable returning seconds
    """

    def __init__(self, tolerance: float = 0.25, wait_margin: float = 0.001,
                 clock: Callable[[], float] = time.monotonic):
        self.tolerance, self.wait_margin, self.clock = tolerance, wait_margin, clock
        self._fetch_min: list[float] = []
        self._anchors: list[tuple[float, float]] = []  # (t, wall time written)
        self._reported = False
        self.max_seconds = 0.0
        self.max_frames = 0

    def _written(self, t: float) -> tuple[float, float] | None:
        """(estimated wall time frame t was written, writer's sim seconds per wall second)."""
        if len(self._anchors) < 2:
            return None
        t0, w0 = self._anchors[-1]
        t_a, w_a = self._anchors[0]
        if w0 <= w_a or t0 <= t_a:
            return None
        pace = (t0 - t_a) / (w0 - w_a)
        return w0 + (t - t0) / pace, pace

    def arrived(self, frame: Frame, fetch_seconds: float, arrived_at: float) -> None:
        """Note that ``frame`` came out of the reader after ``fetch_seconds`` of waiting."""
        self._fetch_min = (self._fetch_min + [fetch_seconds])[-50:]
        if fetch_seconds > min(self._fetch_min) + self.wait_margin or len(self._fetch_min) == 1:
            self._anchors = (self._anchors + [(frame.t, arrived_at)])[-20:]

    def processed(self, frame: Frame, frame_interval: float) -> LagEvent | None:
        """After processing ``frame``: a LagEvent when newly behind by more than the tolerance."""
        est = self._written(frame.t)
        if est is None:
            return None
        written_at, pace = est
        lag = max(0.0, self.clock() - written_at)
        frames = int(round(lag * pace / frame_interval)) if frame_interval > 0 else 0
        self.max_seconds, self.max_frames = max(self.max_seconds, lag), max(self.max_frames, frames)
        if lag > self.tolerance and not self._reported:
            self._reported = True
            return LagEvent(frame.t, frame.index, frames, lag)
        if lag <= self.tolerance / 2:
            self._reported = False  # caught up: say so again the next time it falls behind
        return None


class LiveCollector:
    """Python's garbage collector kept off the alarm's path while following a live log.

    A cyclic collection runs when allocations pass a threshold, i.e. inside whatever frame
    happens to cross it, and a full one walks every object of the process (a few ms with
    numpy, igraph and pyarrow loaded, 100 ms on a busy machine): a latency tail. Live, the
    objects that exist when following starts (modules, the monitor) are frozen out of
    collection (``gc.freeze``, cheap; :func:`prepare_live` collects before that, while no frame
    waits), automatic collection is off, and the young generation is collected after each
    frame's events are out, the older ones every :attr:`MIDDLE_EVERY` and :attr:`FULL_EVERY`
    frames (so garbage cycles are still freed). :meth:`close` restores the previous state.
    """

    MIDDLE_EVERY = 64
    FULL_EVERY = 4096

    def __init__(self):
        self._was_enabled = gc.isenabled()
        self._frames = 0
        gc.freeze()
        gc.disable()

    def frame_done(self) -> None:
        self._frames += 1
        if self._frames % self.FULL_EVERY == 0:
            gc.collect(2)
        elif self._frames % self.MIDDLE_EVERY == 0:
            gc.collect(1)
        else:
            gc.collect(0)

    def close(self) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()


def prepare_live(scenario: Scenario | None = None) -> None:
    """Before following a live log (while no frame waits): :func:`warm_up` on ``scenario``
    (default: the built-in paper scenario) and one full garbage collection."""
    if scenario is None:
        from sim.scenario import load_scenario

        scenario = load_scenario("paper")
    warm_up(scenario)
    gc.collect()


def warm_up(scenario: Scenario) -> None:
    """Run the frame path once on a small synthetic frame (decode, edges, regions, metrics) so
    that the first real frame of a live log does not pay for first calls into igraph, pyarrow's
    codecs, numpy and the numba kernels (measured: the first frames took 40-110 ms against
    ~10 ms later). Silent: the stand-in pile leaves regions empty, which is no news to the user
    (its RegionWarnings once reached stderr before the run had started)."""
    from sim.log.format import decode_frame, encode_frame

    from .synthetic import hex_pile_frame

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frame = hex_pile_frame(scenario, n_particles=60, contacts=120)
            Monitor(scenario).process(decode_frame(encode_frame(frame), "warm-up"))
    except (ValueError, MonitorError):  # an outline the stand-in pile does not fit: no warm-up
        pass


def run(records: Iterable, monitor: Monitor, sinks: Iterable["Sink"] = (),
        lag: LagMeter | None = None) -> Summary:
    """Feed every record to the monitor, every event to every sink; return the summary.

    The summary is written to the sinks and the sinks are closed at the end, also when the
    records end early (a crashed or truncated log) or a sink fails. With ``lag``, the time
    spent waiting for each record is measured and lag events are added (wall-clock only:
    metrics, alarms and summary never depend on it). Live (with ``lag``) the garbage collector
    is kept off the alarm's path (:class:`LiveCollector`); call :func:`prepare_live` before
    waiting for the log so the first frame does not pay for first calls and a full collection.
    """
    sinks = list(sinks)
    frame_interval = monitor.scenario.run.frame_interval
    iterator = iter(records)
    collector = LiveCollector() if lag is not None else None
    try:
        while True:
            fetch = time.monotonic()
            try:
                record = next(iterator)
            except StopIteration:
                break
            if lag is not None and isinstance(record, Frame):
                now = time.monotonic()
                lag.arrived(record, now - fetch, now)
            for event in monitor._events(record):  # streamed: see Monitor.process
                for sink in sinks:
                    sink.write(event)
            if lag is not None and isinstance(record, Frame):
                late = lag.processed(record, frame_interval)
                if late is not None:
                    for sink in sinks:
                        sink.write(late)
                collector.frame_done()
        summary = monitor.summary()
        for sink in sinks:
            sink.write(summary)
        return summary
    finally:
        if collector is not None:
            collector.close()
        for sink in sinks:
            sink.close()

