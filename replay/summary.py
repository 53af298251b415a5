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
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .session import ReplayResult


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

    @classmethod
    def from_replay(cls, result: "ReplayResult") -> "RunSummary":
        """The summary of a :class:`~replay.session.ReplayResult`."""
        from .response import break_burst_time

        s, slip, scenario = result.summary, result.slip, result.scenario
        burst = break_burst_time(result.breaks)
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
            seed=scenario.seed, strength_reduction=scenario.strength_reduction)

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
