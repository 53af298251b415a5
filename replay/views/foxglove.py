"""Foxglove view: an MCAP file that Foxglove opens with no plugin, written with foxglove-sdk.

Channels (log time = simulated time t, ns from 0):

======================  ==========================  ==============================================
``/scene``              foxglove.SceneUpdate        every N-th frame: grains (spheres coloured by
                        (protobuf)                  speed or displacement), force chains (one line
                                                    list, red by compression, blue by tension),
                                                    the plate (a box), probe E (a translucent
                                                    sphere of the probe radius), and once the
                                                    alarm has fired a text marker ``ALARM ...``
``/metrics/<region>``   JSON                        every frame: the region's network metrics
``/alarm``              JSON                        every frame: ``active`` 0/1, ``onset_time_s``
``/alarm/event``        JSON                        once, when a detector fires (its full record)
``/probe_e``            JSON                        E's mean velocity ``vx``, ``vy``, ``speed`` m/s
``/plate``              JSON                        the plate's ``x``, ``y`` (m), ``fx``, ``fy`` (N)
======================  ==========================  ==============================================

The metrics and the alarm are the monitor's (:class:`monitor.online.Monitor` over every frame,
whatever ``every`` is). Positions are the log's (x, y) in m with z = 0; the scene's frame is
``slope``. Why foxglove-sdk rather than hand-written JSON schemas: its SceneUpdate is the
typed protobuf message Foxglove's 3D panel reads natively (a misspelt field in hand-written
JSON is silently ignored by the panel; here it is an error when the view is written), and the
SDK writes the MCAP itself, so this module does not import ``mcap``
(only ``sim/log`` does). ``docs/foxglove-layout.json`` arranges the panels.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from monitor.online import Monitor
from monitor.events import AlarmEvent, MetricsEvent
from monitor.metrics import METRIC_NAMES
from sim.frame import Frame, PlateSample, ProbeSample
from sim.scenario import Scenario

from .frames import FrameView, GrainTracker

__all__ = ["COLOUR_BY", "write_view"]

#: Grain colourings: name -> (what, the value at the top of the colour map).
COLOUR_BY = ("speed", "displacement")

_METRICS_SCHEMA = {"title": "slopewatch.RegionMetrics", "type": "object",
                   "properties": {"t": {"type": "number"}, "frame": {"type": "integer"},
                                  **{m: {"type": ["number", "null"]} for m in METRIC_NAMES},
                                  "nodes": {"type": "integer"}, "edges": {"type": "integer"}}}
_ALARM_SCHEMA = {"title": "slopewatch.AlarmState", "type": "object",
                 "properties": {"t": {"type": "number"}, "active": {"type": "integer"},
                                "onset_time_s": {"type": ["number", "null"]}}}
_EVENT_SCHEMA = {"title": "slopewatch.Alarm", "type": "object"}
_PROBE_SCHEMA = {"title": "slopewatch.ProbeE", "type": "object",
                 "properties": {k: {"type": "number"} for k in ("t", "vx", "vy", "speed")}}
_PLATE_SCHEMA = {"title": "slopewatch.Plate", "type": "object",
                 "properties": {k: {"type": "number"} for k in ("t", "x", "y", "fx", "fy")}}

# viridis at 0, 1/4, ... 1 (matplotlib's values), interpolated: no matplotlib import for colours
_VIRIDIS = np.array([[0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551],
                     [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]])


def viridis(values: np.ndarray) -> np.ndarray:
    """``(N, 3)`` RGB in [0, 1] for ``values`` in [0, 1] (clipped)."""
    v = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64)), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    k = np.minimum(v.astype(np.int64), len(_VIRIDIS) - 2)
    f = (v - k)[:, None]
    return _VIRIDIS[k] * (1 - f) + _VIRIDIS[k + 1] * f


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _json(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


class _Scene:
    """Builds one SceneUpdate per kept frame (foxglove-sdk message objects)."""

    def __init__(self, scenario: Scenario, colour_by: str):
        import foxglove.messages as fm

        self.fm = fm
        self.scenario = scenario
        self.colour_by = colour_by
        d = scenario.pile.particle_diameter
        # the top of the colour map: twice the plate speed, or three grain diameters of travel
        self.scale = 2 * scenario.plate.speed if colour_by == "speed" else 3 * d
        self.e_xy = scenario.probe_e_xy

    def _pose(self, x: float, y: float, z: float = 0.0):
        fm = self.fm
        return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=float(z)),
                       orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))

    def _entity(self, t: float, id: str, **prims):
        fm = self.fm
        ts = fm.Timestamp(sec=int(t), nsec=int(round((t - int(t)) * 1e9)) % 1_000_000_000)
        return fm.SceneEntity(timestamp=ts, frame_id="slope", id=id, frame_locked=True, **prims)

    def update(self, view: FrameView, plate: PlateSample | None, alarm: AlarmEvent | None):
        fm = self.fm
        f = view.frame
        p, c = f.particles, f.contacts
        value = view.speed if self.colour_by == "speed" else np.hypot(*view.displacement.T)
        rgb = viridis(value / self.scale)
        spheres = [fm.SpherePrimitive(pose=self._pose(x, y),
                                      size=fm.Vector3(x=2 * r, y=2 * r, z=2 * r),
                                      color=fm.Color(r=cr, g=cg, b=cb, a=1.0))
                   for x, y, r, (cr, cg, cb) in zip(p.x.tolist(), p.y.tolist(), p.radius.tolist(), rgb.tolist())]
        entities = [self._entity(f.t, "grains", spheres=spheres)]
        if len(c):
            row = np.full(int(p.id.max()) + 1, -1, dtype=np.int64)
            row[p.id] = np.arange(len(p))
            a, b = row[c.i], row[c.j]
            fmax = float(np.abs(c.fn).max()) or 1.0
            s = np.clip(c.fn / fmax, -1.0, 1.0)
            # red for compression, blue for tension, faint near zero
            colours = [fm.Color(r=max(v, 0.0), g=0.1, b=max(-v, 0.0), a=0.25 + 0.75 * abs(v)) for v in s.tolist()]
            points, point_colours = [], []
            for ia, ib, col in zip(a.tolist(), b.tolist(), colours):
                points += [fm.Point3(x=float(p.x[ia]), y=float(p.y[ia]), z=0.001),
                           fm.Point3(x=float(p.x[ib]), y=float(p.y[ib]), z=0.001)]
                point_colours += [col, col]
            line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, pose=self._pose(0, 0),
                                    thickness=float(np.median(p.radius)) * 0.5, scale_invariant=False,
                                    points=points, colors=point_colours)
            entities.append(self._entity(f.t, "force_chains", lines=[line]))
        pl = self.scenario.plate
        px, py = (plate.x, plate.y) if plate is not None else (pl.x, self.scenario.pile_top_y + pl.start_gap)
        thick = self.scenario.pile.particle_diameter
        entities.append(self._entity(f.t, "plate", cubes=[fm.CubePrimitive(
            pose=self._pose(px, py + thick / 2), size=fm.Vector3(x=pl.width, y=thick, z=thick),
            color=fm.Color(r=0.6, g=0.6, b=0.65, a=1.0))]))
        ex, ey = self.e_xy
        rp = self.scenario.probe_e.radius
        entities.append(self._entity(f.t, "probe_e", spheres=[fm.SpherePrimitive(
            pose=self._pose(ex, ey), size=fm.Vector3(x=2 * rp, y=2 * rp, z=0.0005),
            color=fm.Color(r=1.0, g=0.5, b=0.0, a=0.35))], texts=[fm.TextPrimitive(
            pose=self._pose(ex, ey + rp), billboard=True, font_size=14.0, scale_invariant=True,
            color=fm.Color(r=1.0, g=0.5, b=0.0, a=1.0), text="E")]))
        if alarm is not None:
            a = alarm.alarm
            text = (f"ALARM: {alarm.metric} of region {alarm.region} jumped {a.before:.3g} -> {a.after:.3g} "
                    f"at t = {a.onset_time:.4f} s")
            entities.append(self._entity(f.t, "alarm", texts=[fm.TextPrimitive(
                pose=self._pose(self.scenario.box.x_min, self.scenario.pile_top_y + 4 * thick),
                billboard=True, font_size=18.0, scale_invariant=True,
                color=fm.Color(r=0.9, g=0.0, b=0.0, a=1.0), text=text)]))
        return fm.SceneUpdate(entities=entities)


def write_view(records: Iterable, scenario: Scenario, out: str | os.PathLike, every: int = 1,
               colour_by: str = "speed", monitor: Monitor | None = None,
               progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Write the Foxglove view of a log's records to ``out`` (an MCAP file, overwritten).

    Parameters
    ----------
    records : iterable of log records, in log order (``LogFile.records()``)
    scenario : Scenario
        The log's scenario (plate, probe E, region geometry).
    out : path of the ``.mcap`` view
    every : int
        A scene for every ``every``-th frame; metrics and alarm for every frame.
    colour_by : {"speed", "displacement"}
    monitor : Monitor, optional
        Default ``Monitor(scenario)`` (the default regions, edge rule and detector).
    progress : callable, optional
        Called with 1 per frame.

    Returns
    -------
    dict: ``path``, ``frames``, ``scenes``, ``alarm_time_s``, ``bytes``, ``seconds``.
    """
    import foxglove
    from foxglove.channels import SceneUpdateChannel

    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if colour_by not in COLOUR_BY:
        raise ValueError(f"colour by must be one of {', '.join(COLOUR_BY)}, got {colour_by!r}")
    started = time.perf_counter()
    mon = monitor if monitor is not None else Monitor(scenario)
    tracker = GrainTracker(mon.layout)
    scene = _Scene(scenario, colour_by)
    out = Path(out)
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(out, allow_overwrite=True, context=ctx)
    chan = {"scene": SceneUpdateChannel("/scene", context=ctx),
            "alarm": foxglove.Channel("/alarm", schema=_ALARM_SCHEMA, context=ctx),
            "event": foxglove.Channel("/alarm/event", schema=_EVENT_SCHEMA, context=ctx),
            "probe": foxglove.Channel("/probe_e", schema=_PROBE_SCHEMA, context=ctx),
            "plate": foxglove.Channel("/plate", schema=_PLATE_SCHEMA, context=ctx)}
    metrics = {r: foxglove.Channel(f"/metrics/{r}", schema=_METRICS_SCHEMA, context=ctx)
               for r in mon.layout.names}
    plate: PlateSample | None = None
    alarm: AlarmEvent | None = None
    frames = scenes = 0
    try:
        for record in records:
            events = mon.process(record)
            if isinstance(record, ProbeSample):
                chan["probe"].log(_json({"t": record.t, "vx": record.vx, "vy": record.vy,
                                         "speed": math.hypot(record.vx, record.vy)}), log_time=_ns(record.t))
            elif isinstance(record, PlateSample):
                plate = record
                chan["plate"].log(_json({"t": record.t, "x": record.x, "y": record.y, "fx": record.fx,
                                         "fy": record.fy}), log_time=_ns(record.t))
            if not isinstance(record, Frame):
                continue
            ns = _ns(record.t)
            for e in events:
                if isinstance(e, MetricsEvent):
                    metrics[e.region].log(_json({"t": e.t, "frame": e.frame, **e.metrics.to_dict()}), log_time=ns)
                elif isinstance(e, AlarmEvent):
                    alarm = alarm or e
                    chan["event"].log(_json(e.to_dict()), log_time=ns)
            chan["alarm"].log({"t": record.t, "active": int(alarm is not None),
                               "onset_time_s": alarm.alarm.onset_time if alarm else None}, log_time=ns)
            view = tracker.view(record)
            if frames % every == 0:
                chan["scene"].log(scene.update(view, plate, alarm), log_time=ns)
                scenes += 1
            frames += 1
            if progress is not None:
                progress(1)
    finally:
        writer.close()
    return {"path": str(out), "frames": frames, "scenes": scenes,
            "alarm_time_s": alarm.alarm.onset_time if alarm else None,
            "bytes": out.stat().st_size, "seconds": time.perf_counter() - started}
