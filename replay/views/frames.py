"""A frame as the views draw it: positions, velocities, displacement and region per grain.

Displacement is measured from the grain's position in the first frame of the log (not the
first frame kept by ``every``), so it is the same whatever ``every`` is. Regions are the
monitor's (:func:`monitor.regions.default_regions` of the log's scenario, unless a layout is
given), with membership fixed at the first frame, as the monitor counts them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Iterator

import numpy as np

from monitor.regions import Membership, RegionLayout
from sim.frame import Frame


@dataclass(frozen=True)
class FrameView:
    """One frame with the per-grain fields the views colour by.

    Attributes
    ----------
    frame : Frame
    displacement : (N, 2) float64, m
        Position minus the grain's position in the log's first frame (0 for a new grain).
    region : (N,) int32
        Index into ``layout.names`` of the grain's region, -1 if in none.
    """

    frame: Frame
    displacement: np.ndarray
    region: np.ndarray

    @property
    def speed(self) -> np.ndarray:
        """``(N,)`` float64, m/s."""
        p = self.frame.particles
        return np.hypot(p.vx, p.vy)


class GrainTracker:
    """Turns each frame of a log, in order, into a :class:`FrameView`.

    It must see every frame from the first (that fixes the displacement origin and the
    region membership), whether or not the caller keeps the view.

    Parameters
    ----------
    layout : RegionLayout
    """

    def __init__(self, layout: RegionLayout):
        self.layout = layout
        self._membership = Membership(layout, "initial")
        self._origin: np.ndarray | None = None  # (max_id + 1, 2) first-frame positions by id, m

    def view(self, frame: Frame) -> FrameView:
        p = frame.particles
        ids = p.id.astype(np.int64)
        masks = self._membership.masks(ids, p.x, p.y)  # the first call fixes membership
        xy = np.column_stack((p.x, p.y))
        if self._origin is None:
            self._origin = np.full((int(ids.max()) + 1 if len(ids) else 0, 2), np.nan)
            self._origin[ids] = xy
        start = np.full_like(xy, np.nan)
        known = ids < len(self._origin)
        start[known] = self._origin[ids[known]]
        disp = np.where(np.isnan(start), 0.0, xy - start)
        inside = masks[:, ids]
        region = np.where(inside.any(axis=0), inside.argmax(axis=0), -1).astype(np.int32)
        return FrameView(frame, disp, region)


def frame_views(frames: Iterable[Frame], layout: RegionLayout, every: int = 1) -> Iterator[FrameView]:
    """Every ``every``-th frame (the 1st, the ``every+1``-th, ...) as a :class:`FrameView`.

    Examples
    --------
    >>> from monitor.regions import default_regions
    >>> from monitor.synthetic import crack_run
    >>> from sim.scenario import load_scenario
    >>> s = load_scenario("paper")
    >>> frames = [r for r in crack_run(s, frames=4, crack_frame=2) if type(r).__name__ == "Frame"]
    >>> views = list(frame_views(frames, default_regions(s), every=2))
    >>> [v.frame.index for v in views], float(abs(views[-1].displacement).max())
    ([0, 2], 0.0)
    >>> sorted(set(views[0].region.tolist())) == list(range(5))   # every grain in one of I-V
    True
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    tracker = GrainTracker(layout)
    for n, frame in enumerate(frames):
        view = tracker.view(frame)
        if n % every == 0:
            yield view
