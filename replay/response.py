"""Macro response of the slope from a log (paper section 3): E probe peak, slip surface.

Pure numpy over frames and records from :mod:`sim.log`; no plotting here (see
:mod:`replay.figures`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from sim.frame import BondBreak, Frame, ProbeSample


@dataclass(frozen=True)
class ProbePeak:
    """The largest downward mean y-velocity of the E probe (paper Fig. 5)."""

    t: float  # s
    vy: float  # m/s (negative: downward)


def e_probe_series(samples: Sequence[ProbeSample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, vx, vy) arrays of the E probe, s and m/s."""
    t = np.array([s.t for s in samples], dtype=float)
    vx = np.array([s.vx for s in samples], dtype=float)
    vy = np.array([s.vy for s in samples], dtype=float)
    return t, vx, vy


def e_peak(samples: Sequence[ProbeSample]) -> ProbePeak | None:
    """Time and value of the most negative (downward) E probe y-velocity; None if no samples.

    Examples
    --------
    >>> s = [ProbeSample(t=0.1 * k, vx=0.0, vy=-abs(k - 3) + 0.0, n=5) for k in range(6)]
    >>> e_peak(s)
    ProbePeak(t=0.0, vy=-3.0)
    """
    if not samples:
        return None
    t, _, vy = e_probe_series(samples)
    k = int(np.argmin(vy))  # first occurrence on ties: the earliest time
    return ProbePeak(t=float(t[k]), vy=float(vy[k]))


def break_burst_time(breaks: Sequence[BondBreak], window: float = 0.005) -> float | None:
    """Start of the ``window``-long interval (s) holding the most bond breaks; None if none.

    Examples
    --------
    >>> bb = [BondBreak(t=t, i=0, j=1, mode="shear", x=0.0, y=0.0) for t in (0.01, 0.2, 0.201, 0.203)]
    >>> break_burst_time(bb)
    0.2
    """
    times = np.sort(np.array([b.t for b in breaks], dtype=float))
    if times.size == 0:
        return None
    # for each break, how many breaks fall in [t, t + window): the burst starts at the best t
    counts = np.searchsorted(times, times + window, side="left") - np.arange(times.size)
    return float(times[int(np.argmax(counts))])


def bond_break_counts(breaks: Iterable[BondBreak], t_edges: np.ndarray) -> dict[str, np.ndarray]:
    """Histogram of bond breaks by mode over the time bins ``t_edges`` (s)."""
    out = {}
    breaks = list(breaks)
    for mode in ("tension", "shear"):
        times = np.array([b.t for b in breaks if b.mode == mode], dtype=float)
        out[mode] = np.histogram(times, bins=t_edges)[0]
    return out


@dataclass(frozen=True)
class SlipSurface:
    """The slip (crack) surface of a run, as read off its displacement field.

    Attributes
    ----------
    angle_deg : float
        Angle to the horizontal of the chord from ``edge`` to ``toe``, degrees.
    edge : (2,) float64, m
        Where the crack starts: the plate's slope-side edge on the pile top.
    toe : (2,) float64, m
        Where the sliding mass leaves the face: the lowest grain on the face (in the first
        frame) that moved more than the sliding threshold.
    crest_drop : float, m
        How far the grains that started at the crest moved down (positive = down).
    sliding : (N,) bool
        Grains (by particle id) that moved more than the sliding threshold.
    """

    angle_deg: float
    edge: np.ndarray
    toe: np.ndarray
    crest_drop: float
    sliding: np.ndarray


def displacement(first: Frame, last: Frame) -> np.ndarray:
    """(N, 2) displacement of each grain (by id) between two frames, m (NaN for ids missing)."""
    p0, p1 = first.particles, last.particles
    n = int(max(p0.id.max(), p1.id.max())) + 1
    x0 = np.full((n, 2), np.nan)
    x1 = np.full((n, 2), np.nan)
    x0[p0.id] = np.column_stack([p0.x, p0.y])
    x1[p1.id] = np.column_stack([p1.x, p1.y])
    return x1 - x0


def fit_line_angle(points: np.ndarray) -> tuple[float, np.ndarray]:
    """Total-least-squares line through points; (angle to the horizontal in [0, 90] deg, centre).

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    >>> round(fit_line_angle(pts)[0], 6)
    45.0
    """
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    dx, dy = vt[0]
    angle = math.degrees(math.atan2(abs(dy), abs(dx)))
    return angle, centre


def surface_grains(x: np.ndarray, y: np.ndarray, grain: float) -> np.ndarray:
    """Grains within 1.5 grain diameters of the top of their one-diameter-wide column: the
    pile's actual surface (the carved or settled one, not the designed profile)."""
    col = np.floor((x - x.min()) / grain).astype(np.int64)
    top = np.full(col.max() + 1, -np.inf)
    np.maximum.at(top, col, y)
    return y > top[col] - 1.5 * grain


def slip_surface(first: Frame, last: Frame, scenario, *, min_displacement: float,
                 min_crest_drop: float) -> SlipSurface | None:
    """The slip surface between two frames of a run, or None when the slope did not slip.

    The slope slipped when the soil that started at the crest (the grains within the E
    probe radius of point E) moved down by more than ``min_crest_drop`` (m): a sliding wedge
    carries the crest down the face, while a plate far from the crest only squeezes the soil
    under it and heaves the crest (paper, position D). The slip surface is then taken as the
    chord from the plate's slope-side edge on the pile top to the lowest grain on the face that
    moved more than ``min_displacement`` (m), which is how a crack angle is read off a
    displacement picture; the paper reports 63, 40 and 31 degrees for A, B and C.

    Parameters
    ----------
    scenario : sim.scenario.Scenario
        Geometry (pile top, face, crest, point E, plate).
    """
    d = displacement(first, last)
    p = first.particles
    moved = np.linalg.norm(d[p.id], axis=1)
    sliding = np.zeros(d.shape[0], dtype=bool)
    sliding[p.id] = np.nan_to_num(moved, nan=0.0) > min_displacement
    ex, ey = scenario.probe_e_xy
    crest = np.hypot(p.x - ex, p.y - ey) <= scenario.probe_e.radius
    if not crest.any():
        return None
    crest_drop = float(-np.nanmean(d[p.id[crest], 1]))
    if not crest_drop > min_crest_drop:
        return None
    edge_x = scenario.plate.x + scenario.plate.width / 2
    grain = scenario.pile.particle_diameter
    on_face = (p.x > max(scenario.pile.crest_x, edge_x)) & surface_grains(p.x, p.y, grain)
    candidates = np.flatnonzero(on_face & sliding[p.id])
    if candidates.size == 0:
        return None
    k = candidates[np.argmin(p.y[candidates])]
    toe = np.array([p.x[k], p.y[k]])
    edge, angle = _chord(edge_x, scenario.pile_top_y, toe)
    return SlipSurface(angle_deg=angle, edge=edge, toe=toe, crest_drop=crest_drop, sliding=sliding)


@dataclass(frozen=True)
class CrackSurface:
    """A crack of broken bonds that runs from under the plate out to the slope face.

    Attributes
    ----------
    angle_deg : float
        Angle to the horizontal of the chord from ``edge`` to ``toe``, degrees.
    edge : (2,) float64, m
        Where the crack starts: the plate's slope-side edge on the pile top.
    toe : (2,) float64, m
        Where the crack comes out on the face: its lowest break near a face grain.
    breaks : (K,) int64
        Indices (into the breaks given) of the breaks that form the crack.
    slide : float, m
        Median displacement of the face grains above the toe along the chord (down the slip
        surface), m.
    time : float, s
        When the crack first ran through: the break that linked the plate to the face.
    """

    angle_deg: float
    edge: np.ndarray
    toe: np.ndarray
    breaks: np.ndarray
    slide: float
    time: float


def _link_cracks(points: np.ndarray, link: float, start: np.ndarray, end: np.ndarray):
    """Add the points in order, linking each to the earlier ones closer than ``link`` (m).

    Returns ``(first, label)``: ``first`` is ``(k, members)`` at the first moment one group
    holds a ``start`` point and an ``end`` point (``k`` the point that joined them, ``members``
    that group's indices then), or None when no group ever does; ``label`` is each point's
    group once all are linked, (K,) int64.
    """
    parent = np.arange(len(points))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    has_start, has_end = start.copy(), end.copy()
    first = None
    for k in range(len(points)):
        near = np.flatnonzero(np.hypot(*(points[:k] - points[k]).T) < link)
        for r in {root(int(m)) for m in near}:
            parent[r] = k
            has_start[k] |= has_start[r]
            has_end[k] |= has_end[r]
        if first is None and has_start[k] and has_end[k]:
            first = k, np.array([m for m in range(k + 1) if root(m) == k], dtype=np.int64)
    return first, np.array([root(k) for k in range(len(points))], dtype=np.int64)


def _chord(edge_x: float, top: float, toe: np.ndarray) -> tuple[np.ndarray, float]:
    """The slip chord from the plate's slope-side edge on the pile top to ``toe``: (edge, angle
    to the horizontal in degrees)."""
    edge = np.array([edge_x, top])
    return edge, math.degrees(math.atan2(edge[1] - toe[1], toe[0] - edge[0]))


def crack_surface(breaks: Sequence[BondBreak], first: Frame, last: Frame, scenario, *,
                  link: float | None = None, min_slide: float | None = None) -> CrackSurface | None:
    """The sliding crack surface, from the broken bonds, or None when no crack runs through.

    The paper's slip is a "sliding crack surface" from the plate to the slope face. Here the
    breaks of the whole run are linked into cracks (two breaks closer than ``link`` belong to
    one crack; default three grain diameters: a settled pile has about four bonds per grain of
    six neighbours, so a crack also runs through unbonded gaps, which leave no break, for a
    grain or two); the slope slipped when one crack holds both a break under the plate (within
    two grains of its footprint, in the top three grain layers) and one at the slope face
    (within 1.5 grains of a surface grain beyond the plate's slope-side edge, the break and the
    grain below the top three layers), and the face above where it comes out moved down along
    the crack by more than ``min_slide`` (default a tenth of a grain: the soil outside the crack
    moves by microns). A
    bonded block can slide a millimetre along such a crack and jam, which a displacement
    threshold of a grain misses; a plate that only crushes the soil under it breaks bonds that
    do not reach the face, and a face that was only pushed up (heave) did not slide.

    The crack is taken as it was when it first ran through (breaks added in time order), not
    as it ends: once the slid mass breaks up on its way down the face its own breaks would
    extend it along the face. The angle is the chord from the plate's slope-side edge on the
    pile top to where the crack comes out on the face (its lowest face break then), as one
    reads it off a picture of the crack.

    Parameters
    ----------
    breaks : the run's :class:`~sim.frame.BondBreak` records (positions in m)
    first, last : the run's first frame (the pile surface before loading) and last frame
    scenario : sim.scenario.Scenario
    link, min_slide : m, optional
    """
    if not breaks:
        return None
    grain = scenario.pile.particle_diameter
    link = 3.0 * grain if link is None else link
    min_slide = 0.1 * grain if min_slide is None else min_slide
    pts = np.array([[b.x, b.y] for b in breaks], dtype=np.float64)
    top = scenario.pile_top_y
    half = scenario.plate.width / 2
    edge_x = scenario.plate.x + half  # the face falls to the right (sim.scenario)
    under_plate = (np.abs(pts[:, 0] - scenario.plate.x) <= half + 2 * grain) & (pts[:, 1] >= top - 3 * grain)
    p = first.particles
    face = surface_grains(p.x, p.y, grain) & (p.x > edge_x + grain) & (p.y < top - 3 * grain)
    if not under_plate.any() or not face.any():
        return None
    fx, fy = p.x[face], p.y[face]
    d_face = np.min(np.hypot(pts[:, 0, None] - fx[None, :], pts[:, 1, None] - fy[None, :]), axis=1)
    at_face = (d_face <= 1.5 * grain) & (pts[:, 1] < top - 3 * grain)
    order = np.argsort([b.t for b in breaks], kind="stable")
    found, final = _link_cracks(pts[order], link, under_plate[order], at_face[order])
    if found is None:
        return None
    k, members = found
    members = order[members]
    final[order] = final.copy()  # back to the breaks' own order
    daylight = members[at_face[members]]
    toe = pts[daylight[np.argmin(pts[daylight, 1])]]
    # The first crack through can run inside the block that then slides on a deeper one: the
    # slip surface is where the soil on one side moved and on the other did not. Of the breaks
    # linked to that crack by the end of the run, those with one grain moved and one not mark
    # it (the slid mass breaking up has both moved); the lowest of them at the face is the toe.
    d = displacement(first, last)
    moved = np.nan_to_num(np.linalg.norm(d, axis=1), nan=0.0) > min_slide
    ij = np.array([[b.i, b.j] for b in breaks], dtype=np.int64)
    known = (ij >= 0).all(axis=1) & (ij < len(moved)).all(axis=1)
    boundary = np.zeros(len(breaks), dtype=bool)
    boundary[known] = moved[ij[known, 0]] != moved[ij[known, 1]]
    surface = np.flatnonzero((final == final[members[0]]) & boundary)
    exits = surface[at_face[surface]]
    if exits.size:
        toe = pts[exits[np.argmin(pts[exits, 1])]]
        members = np.union1d(members, surface)
    edge, angle = _chord(edge_x, top, toe)
    # how far the face above the toe moved along the chord, down the slip surface; the median,
    # as the face grains right at the toe may lie just below the crack
    above = np.flatnonzero(face & (p.y > toe[1]))
    a = math.radians(angle)
    d = d[p.id[above]]
    slide = float(np.nanmedian(d[:, 0] * math.cos(a) - d[:, 1] * math.sin(a))) if above.size else 0.0
    if not slide > min_slide:
        return None
    return CrackSurface(angle_deg=angle, edge=edge, toe=toe, breaks=np.sort(members), slide=slide,
                        time=float(breaks[int(order[k])].t))
