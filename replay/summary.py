"""The one result schema of a monitored run: :class:`RunSummary`.

Its fields are the columns every table of runs shares: ``slopewatch replay --json``, the
validation table, sweep rows and strength-reduction rows each hold a run's
:meth:`RunSummary.to_dict` beside their own keys (position, seed, k, parameters). A column
added here appears in all of them. Times are simulated seconds, lengths mm (table units),
``None`` where a run has no such event (no alarm, no slip).

Examples
--------
>>> RunSummary.columns()[:3]
('log', 'frames', 'alarm_time_s')
>>> RunSummary.blank("run.mcap")["alarm_time_s"] is None
True
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any


def _minus(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


@dataclass(frozen=True)
class RunSummary:
    """What one replayed run came to (see the module docstring for units)."""

    log: str
    frames: int
    alarm_time_s: float | None
    alarm_detected_time_s: float | None
    #: detection minus onset of the alarm, s
    detection_delay_s: float | None
    e_peak_time_s: float | None
    e_peak_vy_m_s: float | None
    alarm_minus_peak_s: float | None
    #: E peak minus alarm *detection*, s: positive = a true early warning
    lead_time_s: float | None
    slip_angle_deg: float | None
    slide_mm: float | None
    #: when the bond-break crack first ran through to the face, s
    crack_time_s: float | None
    alarm_minus_crack_s: float | None
    displacement_slip_angle_deg: float | None
    bonds_broken: int
    first_break_time_s: float | None
    break_burst_time_s: float | None
    alarm_minus_burst_s: float | None
    status: str
    edge_rule: str
    plate_x_mm: float
    plate_position: str | None
    seed: int
    strength_reduction: float
    #: how the scenario reads probe E (the ``e_peak_*`` columns above); both readings follow
    probe_e_mode: str = "followed"
    #: zone II's trends (paper 4.1): last minus first value in the alarm region
    alarm_region_avg_degree_change: float | None = None
    alarm_region_clustering_change: float | None = None
    alarm_region_efficiency_change: float | None = None
    alarm_region_components_change: float | None = None
    #: which way the alarm's jump went: "increase" or "decrease"
    alarm_direction: str | None = None
    #: the largest force the soil put on the plate (N, per the model's one grain layer) and
    #: when: the slope's bearing capacity under the plate in this run
    plate_peak_force_n: float | None = None
    plate_peak_force_time_s: float | None = None
    #: probe E from the frames as followed grains and as a fixed bin (:mod:`replay.probe_e`):
    #: downward and upward peaks (s, m/s), the return to rest after its fastest motion (s), how
    #: long after the plate stopped it was at rest (s), the alarm onset minus each peak (s)
    e_followed_down_peak_time_s: float | None = None
    e_followed_down_peak_vy_m_s: float | None = None
    e_followed_up_peak_time_s: float | None = None
    e_followed_up_peak_vy_m_s: float | None = None
    e_followed_rest_time_s: float | None = None
    e_followed_rest_after_plate_stop_s: float | None = None
    alarm_minus_e_followed_down_s: float | None = None
    alarm_minus_e_followed_up_s: float | None = None
    e_bin_down_peak_time_s: float | None = None
    e_bin_down_peak_vy_m_s: float | None = None
    e_bin_up_peak_time_s: float | None = None
    e_bin_up_peak_vy_m_s: float | None = None
    e_bin_rest_time_s: float | None = None
    e_bin_rest_after_plate_stop_s: float | None = None
    alarm_minus_e_bin_down_s: float | None = None
    alarm_minus_e_bin_up_s: float | None = None

    @classmethod
    def from_replay(cls, result) -> "RunSummary":
        """The summary of a :class:`~replay.session.ReplayResult` (its monitor summary, slip
        surfaces, bond breaks and scenario)."""
        from .probe_e import summary_fields
        from .response import break_burst_time

        s, slip, scenario = result.summary, result.slip, result.scenario
        first_alarm = next((a for a in s.alarms if a.get("region") == s.alarm_region
                            and a.get("metric") == s.alarm_metric), None)
        burst = break_burst_time(result.breaks)
        peak = max(result.plate, key=lambda p: p.fy, default=None)  # first on ties: the earliest
        return cls(
            log=str(result.path), frames=s.frames,
            alarm_time_s=s.alarm_time_s, alarm_detected_time_s=s.alarm_detected_time_s,
            detection_delay_s=_minus(s.alarm_detected_time_s, s.alarm_time_s),
            e_peak_time_s=s.e_peak_time_s, e_peak_vy_m_s=s.e_peak_vy_m_s,
            alarm_minus_peak_s=s.alarm_minus_peak_s,
            lead_time_s=_minus(s.e_peak_time_s, s.alarm_detected_time_s),
            slip_angle_deg=None if slip is None else slip.angle_deg,
            slide_mm=None if slip is None else slip.slide * 1e3,
            crack_time_s=None if slip is None else slip.time,
            alarm_minus_crack_s=None if slip is None else _minus(s.alarm_time_s, slip.time),
            displacement_slip_angle_deg=(None if result.displacement_slip is None
                                         else result.displacement_slip.angle_deg),
            bonds_broken=s.bonds_broken,
            first_break_time_s=min((b.t for b in result.breaks), default=None),
            break_burst_time_s=burst, alarm_minus_burst_s=_minus(s.alarm_time_s, burst),
            status=s.status, edge_rule=s.edge_rule,
            plate_x_mm=scenario.plate.x * 1e3, plate_position=scenario.plate.position,
            seed=scenario.seed, strength_reduction=scenario.strength_reduction,
            probe_e_mode=scenario.probe_e.mode,
            alarm_region_avg_degree_change=result.region_change("avg_degree"),
            alarm_region_clustering_change=result.region_change("clustering"),
            alarm_region_efficiency_change=result.region_change("efficiency"),
            alarm_region_components_change=result.region_change("components"),
            alarm_direction=None if first_alarm is None else first_alarm.get("direction"),
            plate_peak_force_n=None if peak is None else peak.fy,
            plate_peak_force_time_s=None if peak is None else peak.t,
            **{k: v for m, series in result.probe_series.items()
               for k, v in summary_fields(series, s.alarm_time_s, scenario.plate.load_duration).items()})

    @classmethod
    def columns(cls) -> tuple[str, ...]:
        """The field names, in table order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def blank(cls, log: str | None = None) -> dict[str, Any]:
        """A row of a run that produced no summary (it failed): every column None."""
        return {c: None for c in cls.columns()} | {"log": log}

    def to_dict(self) -> dict[str, Any]:
        """The columns as a JSON-able dict (field order)."""
        return dataclasses.asdict(self)
