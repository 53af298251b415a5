"""Probe E recomputed from the frames, both ways the paper's "monitoring point" can be read.

The paper monitors "the y-direction average velocity of measuring point E at the top of the
slope" (section 3.3, Fig. 5) without saying which particles are averaged. Two readings:

* ``"followed"`` -- the grains within ``probe_e.radius`` of E at t = 0, followed through the
  run: a surface marker in a model test. After a slide these grains are somewhere down the
  face, and their velocity shows every impact of the debris;
* ``"bin"`` -- the grains whose centres are within ``probe_e.radius`` of E in each frame: a
  fixed measuring bin, as EDEM Analyst's bins and EDEMpy's binned properties average the
  particles inside a bin at each saved step. It peaks when the slip starts and reads 0 once
  the crest has left it (an empty bin).

The log's ``/probe_e`` channel carries one of them (``probe_e.mode``); replay computes both
from the frames, so one log gives both to the validation.

"At rest" is defined once, here (:data:`REST_SPEED`, :data:`REST_WINDOW`): E's mean speed
below 1 mm/s (a fifth of the paper scenario's 5 mm/s plate speed; the pile at rest moves
microns per second) for 20 ms. The strength-reduction criterion (paper 4.2: the slope has
failed at k when "the velocity time histories ... do not return to zero at the end of the
loading period") and the return-to-rest time (4.2: E's velocity "tends to zero at 0.2, 0.3
and 0.6 s", compared with the ASPL jump) both use it.

Which peak: section 3.3 describes an upward peak (the plate's squeeze lifts E) and a
downward one (the slip); Fig. 13 compares the ASPL jump with "the peak velocity ... along the
Y direction" and the text concludes that the jump predicts "the time of the maximum downward
velocity of particles at the top of slope". The paper's claim is therefore checked against the
*downward* peak; the upward one is reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.frame import Frame, ProbeSample, near_point

#: E counts as at rest when its mean speed stays below this, m/s ...
REST_SPEED = 1e-3
#: ... for at least this long, s
REST_WINDOW = 0.02
#: the two readings of probe E (see the module docstring)
MODES = ("followed", "bin")


@dataclass(frozen=True)
class ProbePeak:
    """One extreme of E's mean y-velocity: time s, value m/s (negative = downward)."""

    t: float
    vy: float


@dataclass(frozen=True)
class ProbeSeries:
    """E's mean velocity per frame in one reading (``mode``): t s, vx/vy m/s, n grains."""

    mode: str
    t: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    n: np.ndarray

    def _extreme(self, sign: float) -> ProbePeak | None:
        if self.t.size == 0:
            return None
        k = int(np.argmax(sign * self.vy))  # first occurrence on ties: the earliest
        if sign * self.vy[k] <= 0:
            return None
        return ProbePeak(t=float(self.t[k]), vy=float(self.vy[k]))

    @property
    def down_peak(self) -> ProbePeak | None:
        """The most negative vy (the slip, paper Fig. 5); None if E never moved down."""
        return self._extreme(-1.0)

    @property
    def up_peak(self) -> ProbePeak | None:
        """The most positive vy (the plate's squeeze lifting E); None if E never moved up."""
        return self._extreme(1.0)

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)

    def at_rest_from(self, after: float = 0.0, *, speed: float = REST_SPEED,
                     window: float = REST_WINDOW) -> float | None:
        """First time >= ``after`` from which E's speed stays below ``speed`` for ``window``
        (s), or None if it never does within the series.

        Examples
        --------
        >>> t = np.arange(0, 0.1, 0.001)
        >>> v = np.where(t < 0.05, 0.01, 0.0)
        >>> s = ProbeSeries("followed", t, 0 * t, -v, np.ones_like(t))
        >>> round(s.at_rest_from(), 3)
        0.05
        >>> s.at_rest_from(window=0.06) is None
        True
        """
        quiet = self.speed < speed
        ok = (self.t >= after - 1e-12) & quiet
        # run lengths of quiet frames, scanning backwards: quiet_until[k] = end time of the run
        n = self.t.size
        end = np.full(n, -np.inf)
        last = -np.inf
        for k in range(n - 1, -1, -1):
            if quiet[k]:
                last = self.t[k] if last == -np.inf else last
            else:
                last = -np.inf
            end[k] = last
        long_enough = ok & (end - self.t >= window - 1e-12)
        hits = np.flatnonzero(long_enough)
        return float(self.t[hits[0]]) if hits.size else None

    def at_rest_over(self, t0: float, t1: float | None = None, *, speed: float = REST_SPEED) -> bool:
        """Whether E's speed is below ``speed`` in every frame from ``t0`` to ``t1`` (s; default
        the last frame). False when no frame falls in the interval.

        Examples
        --------
        >>> t = np.arange(0, 0.1, 0.001)
        >>> s = ProbeSeries("followed", t, 0 * t, np.where(t < 0.05, -0.01, 0.0), np.ones_like(t))
        >>> s.at_rest_over(0.06), s.at_rest_over(0.04)
        (True, False)
        """
        t1 = float(self.t[-1]) if t1 is None and self.t.size else t1
        inside = (self.t >= t0 - 1e-12) & (self.t <= (t1 if t1 is not None else -np.inf) + 1e-12)
        return bool(inside.any() and np.all(self.speed[inside] < speed))

    def return_to_rest(self, *, speed: float = REST_SPEED, window: float = REST_WINDOW) -> float | None:
        """When E comes back to rest after its fastest motion, s (paper 4.2: "the velocity time
        history curves of E tend to zero at ..."); None if it never does."""
        if self.t.size == 0:
            return None
        k = int(np.argmax(self.speed))
        if self.speed[k] < speed:
            return None  # never moved: nothing to come back from
        return self.at_rest_from(float(self.t[k]), speed=speed, window=window)


class ProbeTracker:
    """Builds both readings of probe E frame by frame: ``update(frame)`` returns self."""

    def __init__(self, e_xy: tuple[float, float], radius: float) -> None:
        if not radius > 0:
            raise ValueError(f"probe radius must be > 0, got {radius!r}")
        self._e = e_xy
        self._r = radius
        self._members: np.ndarray | None = None  # ids near E at the first frame
        self._rows: dict[str, list[tuple[float, float, float, int]]] = {m: [] for m in MODES}

    def update(self, frame: Frame) -> "ProbeTracker":
        p = frame.particles
        near = near_point(p.x, p.y, self._e, self._r)  # the simulator's bin (sim.run.probe_sample)
        if self._members is None:
            self._members = np.sort(p.id[near])
        followed = np.isin(p.id, self._members, assume_unique=True)  # by id: rows may reorder
        for mode, mask in (("followed", followed), ("bin", near)):
            s = ProbeSample.mean_of(frame.t, p, mask)
            self._rows[mode].append((s.t, s.vx, s.vy, s.n))
        return self

    def series(self, mode: str) -> ProbeSeries:
        if mode not in MODES:
            raise ValueError(f"probe mode must be one of {', '.join(MODES)}, got {mode!r}")
        rows = np.array(self._rows[mode], dtype=float).reshape(-1, 4)
        return ProbeSeries(mode, rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3].astype(np.int64))


def summary_fields(series: ProbeSeries, alarm_time: float | None, plate_stop: float) -> dict[str, float | None]:
    """The replay-JSON fields of one reading: both peaks, the return to rest, E at rest by
    the plate's stop + 0.2 s, and the alarm onset against the downward peak (SI)."""
    m = series.mode
    down, up = series.down_peak, series.up_peak
    rest = series.return_to_rest()
    rest_after_stop = series.at_rest_from(plate_stop)
    return {
        f"e_{m}_down_peak_time_s": None if down is None else down.t,
        f"e_{m}_down_peak_vy_m_s": None if down is None else down.vy,
        f"e_{m}_up_peak_time_s": None if up is None else up.t,
        f"e_{m}_up_peak_vy_m_s": None if up is None else up.vy,
        f"e_{m}_rest_time_s": rest,
        f"e_{m}_rest_after_plate_stop_s": None if rest_after_stop is None else rest_after_stop - plate_stop,
        f"alarm_minus_e_{m}_down_s": None if (alarm_time is None or down is None) else alarm_time - down.t,
        f"alarm_minus_e_{m}_up_s": None if (alarm_time is None or up is None) else alarm_time - up.t,
    }
