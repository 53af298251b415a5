"""The jump detector: the instability alarm.

:class:`JumpDetector` is the instability alarm: it fires on a sudden, sustained jump of the
metric away from a robust baseline (the paper's "cliff type mutation" of the average shortest
path). Its defaults and why are in ``docs/monitor.md``.

Examples
--------
>>> d = JumpDetector(warmup=5, window=10, hold=2)
>>> for k, v in enumerate([5.0, 5.1, 4.9, 5.0, 5.1, 5.0, 4.9, 8.0, 8.1, 8.0]):
...     _ = d.update(k * 0.001, v)
>>> d.alarm.onset_index, d.alarm.detected_index, d.alarm.direction
(7, 8, 'increase')
>>> round(d.alarm.delay, 6)
0.001
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .base import Alarm, Detector, check_parameter as _check

__all__ = ["DIRECTIONS", "JumpDetector"]

DIRECTIONS = ("both", "increase", "decrease")

#: MAD -> standard deviation for Gaussian noise
_MAD_TO_SIGMA = 1.4826


class JumpDetector(Detector):
    """Fires when ``hold`` consecutive samples all lie beyond ``threshold`` robust standard
    deviations from the baseline median, on the same side.

    The baseline is the median of the last ``window`` accepted samples; its spread is
    ``scale = max(1.4826 * MAD, min_relative_scale * |median|, min_scale)``. Samples of a
    pending jump are kept out of the baseline, so a real jump cannot drag the baseline along
    while it is being confirmed; if the run breaks off, they join the baseline. The onset is
    the first sample of the confirming run, the detection its last.

    Parameters
    ----------
    threshold : float
        Distance from the median in units of ``scale`` that counts as a jump (> 0).
    window : int
        Baseline length in samples (>= warmup).
    warmup : int
        Samples the baseline needs before the detector can fire (>= 3).
    hold : int
        Consecutive samples beyond the threshold that make the jump "sustained" (>= 1).
    direction : {"both", "increase", "decrease"}
    min_relative_scale : float
        Floor of ``scale`` as a fraction of ``|median|`` (>= 0), for series that are exactly
        flat between changes (an unchanged network repeats its value).
    min_scale : float
        Absolute floor of ``scale`` (>= 0), in the metric's units.
    """

    def __init__(self, threshold: float = 6.0, window: int = 50, warmup: int = 5, hold: int = 3,
                 direction: str = "both", min_relative_scale: float = 0.01, min_scale: float = 0.0):
        super().__init__()
        _check("threshold", threshold, isinstance(threshold, (int, float)) and threshold > 0, "must be > 0")
        _check("warmup", warmup, isinstance(warmup, int) and warmup >= 3, "must be an integer >= 3")
        _check("window", window, isinstance(window, int) and window >= warmup,
               "must be an integer >= warmup")
        _check("hold", hold, isinstance(hold, int) and hold >= 1, "must be an integer >= 1")
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
        _check("min_relative_scale", min_relative_scale,
               isinstance(min_relative_scale, (int, float)) and min_relative_scale >= 0, "must be >= 0")
        _check("min_scale", min_scale, isinstance(min_scale, (int, float)) and min_scale >= 0, "must be >= 0")
        self.threshold = float(threshold)
        self.window = window
        self.warmup = warmup
        self.hold = hold
        self.direction = direction
        self.min_relative_scale = float(min_relative_scale)
        self.min_scale = float(min_scale)
        self._baseline: deque[float] = deque(maxlen=window)
        self._pending: list[tuple[int, float, float]] = []
        self._pending_sign = 0
        self._pending_median = math.nan
        self._pending_scale = math.nan

    def _side(self, value: float, median: float, scale: float) -> int:
        dev = value - median
        beyond = abs(dev) > self.threshold * scale if scale > 0 else dev != 0
        if not beyond:
            return 0
        sign = 1 if dev > 0 else -1
        if (sign > 0 and self.direction == "decrease") or (sign < 0 and self.direction == "increase"):
            return 0
        return sign

    def _flush(self) -> None:
        self._baseline.extend(v for _, _, v in self._pending)
        self._pending = []
        self._pending_sign = 0

    def _step(self, index: int, t: float, value: float) -> None:
        if len(self._baseline) < self.warmup:
            self._baseline.append(value)
            return
        if self._pending:
            median = self._pending_median  # frozen at the onset
            scale = self._pending_scale
        else:
            base = np.fromiter(self._baseline, dtype=np.float64, count=len(self._baseline))
            median = float(np.median(base))
            mad = float(np.median(np.abs(base - median)))
            scale = max(_MAD_TO_SIGMA * mad, self.min_relative_scale * abs(median), self.min_scale)
        sign = self._side(value, median, scale)
        if sign == 0 or (self._pending and sign != self._pending_sign):
            self._flush()
            if sign == 0:
                self._baseline.append(value)
                return
            # the opposite side: a new candidate against the updated baseline
            self._step(index, t, value)
            return
        if not self._pending:
            self._pending_sign, self._pending_median, self._pending_scale = sign, median, scale
        self._pending.append((index, t, value))
        if len(self._pending) >= self.hold:
            first, last = self._pending[0], self._pending[-1]
            self._alarm = Alarm(
                onset_time=first[1], detected_time=last[1], onset_index=first[0],
                detected_index=last[0], before=median,
                after=float(np.median([v for _, _, v in self._pending])),
                direction="increase" if sign > 0 else "decrease")
