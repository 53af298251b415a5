"""Regions of the pile: the default five-region layout I-V, user polygons, and membership.

The paper (section 4.1, its Fig. 6) divides the force network into five regions and finds
region II, the slope top around point E, changes most; the figure itself is not available,
so the default layout is derived from the scenario geometry (SI, origin at the box centre):

* ``H`` is the pile height, ``y_top`` its flat top, ``x_c`` the crest;
* the upper third (``y >= y_top - H/3``) is split at ``x_c - H/4``:
  **I** is the flat top from the left wall to there (the plates' loading strip), and
  **II** is the slope top from there over the crest and E down the upper face (II reaches
  at least 8 grain diameters left of the crest, for small piles);
* the middle third (``y_top - 2H/3 <= y < y_top - H/3``) is split at the crest's vertical:
  **IV** the core on the left, **III** the middle of the slope face on the right;
* **V** is the lower third: the base and the toe, wall to wall.

Why these cuts: II must straddle the crack that runs from a loaded strip near the crest to the
slope face, or the network metric of II cannot see it; a quarter of the pile height left of the
crest (27.5 mm for the 110 mm pile) and a third of it deep does that for a plate within about
H/4 of the crest while keeping II a few hundred grains. The cuts use only the pile geometry,
not the plate positions. The five rectangles tile the box, so every grain is in exactly one.

Membership: by default a grain belongs to the region it was in in the first frame
(``membership="initial"``), so a region follows the same soil through the run; with
``"current"`` it is recomputed from each frame's positions.

User regions come from a TOML file of polygons in mm::

    alarm_region = "II"            # optional, default "II" (else the first region)
    [[region]]
    name = "II"
    polygon_mm = [[-67.5, 13.3], [100, 13.3], [100, 60], [-67.5, 60]]

Examples
--------
>>> from sim.scenario import load_scenario
>>> layout = default_regions(load_scenario("paper"))
>>> [r.name for r in layout.regions]
['I', 'II', 'III', 'IV', 'V']
>>> layout.regions[1].contains([-0.040], [0.049]).tolist()   # the crest is in II
[True]
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.scenario import Scenario, read_toml

MEMBERSHIPS = ("initial", "current")


class RegionError(ValueError):
    """A region file or value is invalid; the message names the file and the entry."""


class RegionWarning(UserWarning):
    """A region holds no grain (drawn outside the pile or the box): its metrics stay empty."""


def polygon_area(poly: np.ndarray) -> float:
    """Signed area of a polygon ``(K, 2)`` by the shoelace formula (> 0 counter-clockwise)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray, tol: float) -> int:
    """Which side of p->q the point r is on: 1, -1, or 0 within ``tol`` (twice an area, m^2)."""
    v = float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return 0 if abs(v) <= tol else (1 if v > 0 else -1)


def _on_segment(p: np.ndarray, q: np.ndarray, r: np.ndarray, tol: float) -> bool:
    """r (collinear with p-q) lies within the segment's bounding box, give or take ``tol`` (m)."""
    return bool(min(p[0], q[0]) - tol <= r[0] <= max(p[0], q[0]) + tol
                and min(p[1], q[1]) - tol <= r[1] <= max(p[1], q[1]) + tol)


def _segments_meet(a, b, c, d, tol_area: float, tol_len: float) -> bool:
    o1, o2 = _orient(a, b, c, tol_area), _orient(a, b, d, tol_area)
    o3, o4 = _orient(c, d, a, tol_area), _orient(c, d, b, tol_area)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return ((o1 == 0 and _on_segment(a, b, c, tol_len)) or (o2 == 0 and _on_segment(a, b, d, tol_len))
            or (o3 == 0 and _on_segment(c, d, a, tol_len)) or (o4 == 0 and _on_segment(c, d, b, tol_len)))


#: Vertices closer than this fraction of the polygon's extent count as touching: the verdict
#: must not depend on rounding (or on which vertex the outline starts at).
_TOUCH = 1e-9


def self_intersection(poly: np.ndarray) -> tuple[int, int] | None:
    """The first pair of edges (k, m) that cross or touch, None for a simple polygon.

    Edge k runs from vertex k to vertex k+1; neighbouring edges share a vertex and are not
    compared. Distances below ``_TOUCH`` times the polygon's extent count as touching. O(K^2):
    region outlines have a handful of vertices.
    """
    k_max = len(poly)
    span = float(np.ptp(poly, axis=0).max()) if k_max else 0.0
    tol_len, tol_area = _TOUCH * span, _TOUCH * span * span
    for k in range(k_max):
        a, b = poly[k], poly[(k + 1) % k_max]
        for m in range(k + 2, k_max):
            if k == 0 and m == k_max - 1:
                continue  # the closing edge shares vertex 0 with edge 0
            if _segments_meet(a, b, poly[m], poly[(m + 1) % k_max], tol_area, tol_len):
                return k, m
    return None


@dataclass(frozen=True)
class Region:
    """A named simple polygon, vertices ``(K, 2)`` float64 in m (either orientation)."""

    name: str
    polygon: np.ndarray

    def __post_init__(self) -> None:
        poly = np.asarray(self.polygon, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 or not np.isfinite(poly).all():
            raise RegionError(f"region {self.name!r}: polygon needs >= 3 finite (x, y) vertices")
        span = float(np.ptp(poly, axis=0).max())
        if not abs(polygon_area(poly)) > _TOUCH * span * span:
            raise RegionError(f"region {self.name!r}: polygon has no area (its vertices are on a line or repeat)")
        step = np.hypot(*(np.roll(poly, -1, axis=0) - poly).T)
        if (step <= _TOUCH * span).any():
            k = int(np.flatnonzero(step <= _TOUCH * span)[0])
            raise RegionError(f"region {self.name!r}: polygon vertex {(k + 1) % len(poly) + 1} repeats vertex {k + 1}")
        crossing = self_intersection(poly)
        if crossing is not None:
            a, b = crossing
            raise RegionError(f"region {self.name!r}: polygon edges {a + 1} and {b + 1} cross "
                              "(give the vertices in order around the outline)")
        object.__setattr__(self, "polygon", poly)

    def contains(self, x, y) -> np.ndarray:
        """Which points are inside, ``(N,)`` bool, for ``x``, ``y`` of shape ``(N,)`` in m.

        Crossing-number test with half-open edges (W. R. Franklin's PNPOLY): polygons that
        tile the plane put a point on a shared edge in exactly one of them.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        inside = np.zeros(x.shape, dtype=bool)
        px, py = self.polygon[:, 0], self.polygon[:, 1]
        k = len(px)
        for a in range(k):
            b = a - 1
            xa, ya, xb, yb = px[a], py[a], px[b], py[b]
            if ya == yb:
                continue  # a horizontal edge never crosses the ray
            straddles = (ya > y) != (yb > y)
            with np.errstate(over="ignore"):  # a nearly horizontal edge: x_cross -> +-inf is right
                x_cross = (xb - xa) * (y - ya) / (yb - ya) + xa
            inside ^= straddles & (x < x_cross)
        return inside


@dataclass(frozen=True)
class RegionLayout:
    """The regions to monitor and which one the alarm watches."""

    regions: tuple[Region, ...]
    alarm_region: str

    def __post_init__(self) -> None:
        names = [r.name for r in self.regions]
        if not names:
            raise RegionError("a region layout needs at least one region")
        if len(set(names)) != len(names):
            raise RegionError(f"region names must be unique, got {names}")
        if self.alarm_region not in names:
            raise RegionError(f"alarm region {self.alarm_region!r} is not one of {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.regions)

    def masks(self, x, y) -> np.ndarray:
        """Membership of points in each region, ``(R, N)`` bool (regions may overlap)."""
        return np.array([r.contains(x, y) for r in self.regions], dtype=bool).reshape(
            len(self.regions), -1)


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def default_regions(scenario: Scenario, top_depth: float = 1 / 3,
                    crest_half_width: float = 1 / 4, min_grains: float = 8.0) -> RegionLayout:
    """The default five-region layout I-V of the module docstring.

    Parameters
    ----------
    scenario : Scenario
    top_depth : float
        Depth of the upper band (I, II) and of the middle band (III, IV), as a fraction of
        the pile height.
    crest_half_width : float
        How far II reaches left of the crest, as a fraction of the pile height.
    min_grains : float
        Floor of II's reach left of the crest, in grain diameters, so that a small pile still
        has a few dozen grains in II (network averages over a handful of grains are noise).
    """
    if not 0 < top_depth < 0.5:
        raise ValueError(f"top_depth must be in (0, 0.5), got {top_depth!r}")
    if not 0 < crest_half_width:
        raise ValueError(f"crest_half_width must be > 0, got {crest_half_width!r}")
    box, pile = scenario.box, scenario.pile
    h = pile.height
    # Extend the outer edges past the walls and the open top so grains touching a wall or
    # thrown above the box are still inside some region.
    pad = max(box.width, box.height)
    x_lo, x_hi = box.x_min - pad, box.x_max + pad
    y_lo, y_hi = box.y_floor - pad, box.y_floor + box.height + pad
    y1 = scenario.pile_top_y - top_depth * h
    y2 = scenario.pile_top_y - 2 * top_depth * h
    reach = max(crest_half_width * h, min_grains * pile.particle_diameter)
    x_split = max(box.x_min, pile.crest_x - reach)
    xc = pile.crest_x
    regions = (
        Region("I", _rect(x_lo, x_split, y1, y_hi)),
        Region("II", _rect(x_split, x_hi, y1, y_hi)),
        Region("III", _rect(xc, x_hi, y2, y1)),
        Region("IV", _rect(x_lo, xc, y2, y1)),
        Region("V", _rect(x_lo, x_hi, y_lo, y2)),
    )
    return RegionLayout(regions, "II")


def load_regions(path: str | Path) -> RegionLayout:
    """Read user regions from a TOML file of polygons in mm (see the module docstring).

    Raises
    ------
    RegionError
        One line naming the file and the bad entry.
    """
    path = Path(path)
    data = read_toml(path, RegionError, "region file", allowed={"region", "alarm_region"})
    entries = data.get("region")
    if not isinstance(entries, list) or not entries:
        raise RegionError(f"{path}: needs at least one [[region]] table")
    regions = []
    for k, entry in enumerate(entries):
        where = f"{path}: region #{k + 1}"
        if not isinstance(entry, dict) or set(entry) - {"name", "polygon_mm"}:
            raise RegionError(f"{where}: give only name and polygon_mm")
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise RegionError(f"{where}: name must be a non-empty string")
        poly = entry.get("polygon_mm")
        ok = isinstance(poly, list) and len(poly) >= 3 and all(
            isinstance(p, list) and len(p) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p)
            for p in poly)
        if not ok:
            raise RegionError(f"{where} ({name}): polygon_mm must be >= 3 [x_mm, y_mm] pairs")
        try:
            regions.append(Region(name, np.asarray(poly, dtype=np.float64) * 1e-3))
        except RegionError as exc:
            raise RegionError(f"{path}: {exc}") from None
    alarm = data.get("alarm_region")
    names = [r.name for r in regions]
    if alarm is None:
        alarm = "II" if "II" in names else names[0]
    try:
        return RegionLayout(tuple(regions), str(alarm))
    except RegionError as exc:
        raise RegionError(f"{path}: {exc}") from None


class Membership:
    """Which particle ids belong to which region, fixed at the first frame or per frame.

    Parameters
    ----------
    layout : RegionLayout
    mode : {"initial", "current"}
    """

    def __init__(self, layout: RegionLayout, mode: str = "initial"):
        if mode not in MEMBERSHIPS:
            raise ValueError(f"membership must be one of {MEMBERSHIPS}, got {mode!r}")
        self.layout = layout
        self.mode = mode
        self._masks: np.ndarray | None = None

    def masks(self, ids: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``(R, max_id + 1)`` bool: ``masks[r, id]`` is whether grain ``id`` is in region r."""
        if self._masks is not None and self.mode == "initial":
            size = int(ids.max()) + 1 if len(ids) else 0
            if size > self._masks.shape[1]:  # grains the first frame did not have: in no region
                grown = np.zeros((self._masks.shape[0], size), dtype=bool)
                grown[:, :self._masks.shape[1]] = self._masks
                self._masks = grown
            return self._masks
        ids = np.asarray(ids, dtype=np.int64)
        size = int(ids.max()) + 1 if len(ids) else 0
        by_id = np.zeros((len(self.layout.regions), size), dtype=bool)
        by_id[:, ids] = self.layout.masks(x, y)
        if self._masks is None:
            for name, members in zip(self.layout.names, by_id.sum(axis=1)):
                if not members:
                    warnings.warn(RegionWarning(f"region {name!r} holds no grain of the first frame "
                                                "(outside the pile?): its metrics stay empty"), stacklevel=2)
        self._masks = by_id
        return by_id
