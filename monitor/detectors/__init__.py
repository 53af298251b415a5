"""Online, causal change detectors for a metric's time series, and their registry.

One module per detector (:mod:`.jump`), the contract in :mod:`.base`. A new detector is one
module here plus one entry in :data:`DETECTORS`; ``slopewatch monitor --detector NAME`` and
``slopewatch replay --detector NAME`` then offer it, and the contract test in
``tests/test_monitor_detectors.py`` runs over it.

Examples
--------
>>> d = make_detector("jump")
>>> type(d).__name__, d.alarm is None
('JumpDetector', True)
"""

from __future__ import annotations

from .base import Alarm, Detector
from .jump import DIRECTIONS, JumpDetector

__all__ = ["DEFAULT_DETECTOR", "DETECTORS", "DIRECTIONS", "Alarm", "Detector", "JumpDetector",
           "make_detector"]

#: name -> detector class (built with its default hyper-parameters by name)
DETECTORS: dict[str, type[Detector]] = {
    "jump": JumpDetector,
}
DEFAULT_DETECTOR = "jump"


def make_detector(name: str = DEFAULT_DETECTOR) -> Detector:
    """A new detector of the registered kind ``name``, with its defaults."""
    try:
        return DETECTORS[name]()
    except KeyError:
        raise ValueError(f"detector {name!r} is not one of {', '.join(DETECTORS)}") from None
