"""The detector contract (river-style) and what a detector reports.

A detector is built from hyper-parameters only (bad ones raise ``ValueError``), consumes one
``(t, value)`` at a time with ``update(t, value) -> self`` and exposes its verdict as the
read-only :attr:`Detector.alarm` (None until it fires). It sees only the samples so far. A
subclass implements ``_step(index, t, value)``, called for each finite sample until it sets
``self._alarm``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Alarm", "Detector", "check_parameter"]


@dataclass(frozen=True)
class Alarm:
    """What a detector found.

    Attributes
    ----------
    onset_time, detected_time : float
        Time of the first sample of the jump, and of the sample that confirmed it, s.
    onset_index, detected_index : int
        The same as 0-based counts of ``update`` calls.
    before : float
        The baseline (median) the jump left.
    after : float
        The median of the samples that confirmed the jump.
    direction : str
        ``"increase"`` or ``"decrease"``.
    """

    onset_time: float
    detected_time: float
    onset_index: int
    detected_index: int
    before: float
    after: float
    direction: str

    @property
    def delay(self) -> float:
        """detected_time - onset_time, s."""
        return self.detected_time - self.onset_time


class Detector:
    """Contract of every detector: hyper-parameters in, ``update(t, value) -> self``, ``alarm``."""

    def __init__(self) -> None:
        self._alarm: Alarm | None = None
        self._n = 0
        self._last_t = -math.inf

    @property
    def alarm(self) -> Alarm | None:
        """The first alarm, or None while the detector has not fired (it then stays set)."""
        return self._alarm

    @property
    def samples(self) -> int:
        """Number of ``update`` calls so far."""
        return self._n

    def update(self, t: float, value: float) -> "Detector":
        """Consume one sample (``t`` in s, strictly increasing; NaN values carry no information)."""
        t = float(t)
        if not math.isfinite(t) or t <= self._last_t:
            raise ValueError(f"times must be finite and increasing, got {t!r} after {self._last_t!r}")
        self._last_t = t
        index = self._n
        self._n += 1
        value = float(value)
        if self._alarm is None and not math.isnan(value):
            self._step(index, t, value)
        return self

    def _step(self, index: int, t: float, value: float) -> None:
        raise NotImplementedError


def check_parameter(name: str, value, ok: bool, why: str) -> None:
    if isinstance(value, bool) or not ok:
        raise ValueError(f"{name} {why}, got {value!r}")
