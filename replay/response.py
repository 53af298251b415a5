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
    """The fitted slip (crack) surface: a straight band through the slope.

    Attributes
    ----------
    angle_deg : float
        Angle of the band to the horizontal, degrees in (0, 90].
    points : (K, 2) float64, m
        Midpoints of the bonded/touching pairs that separate the sliding mass from the
        stationary soil, to the slope side of the plate.
    centre : (2,) float64, m
        A point on the fitted line.
    sliding : (N,) bool
        Grains (by particle id) classed as part of the sliding mass.
    """

    angle_deg: float
    points: np.ndarray
    centre: np.ndarray
    sliding: np.ndarray


def displacement(first: Frame, last: Frame) -> np.ndarray:
    """(N, 2) displacement of each grain (by id) between two frames, m."""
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


def slip_surface(first: Frame, last: Frame, *, plate_right_edge: float,
                 min_displacement: float, min_points: int = 8) -> SlipSurface | None:
    """Find the slip surface from the displacement field between two frames.

    A grain belongs to the sliding mass when it moved more than ``min_displacement`` (m).
    The slip surface is where sliding and stationary grains that were in contact (or bonded)
    in ``first`` meet; only pairs to the slope side of the plate (x > ``plate_right_edge``)
    count, since the grains pressed straight down under the plate also move and would add the
    plate's vertical punching edges. Returns None (no slip) when fewer than ``min_points``
    such pairs exist.
    """
    d = displacement(first, last)
    moved = np.linalg.norm(d, axis=1)
    sliding = np.nan_to_num(moved, nan=0.0) > min_displacement
    c = first.contacts
    p = first.particles
    pos = np.full((len(sliding), 2), np.nan)
    pos[p.id] = np.column_stack([p.x, p.y])
    across = sliding[c.i] != sliding[c.j]
    mid = 0.5 * (pos[c.i[across]] + pos[c.j[across]])
    mid = mid[mid[:, 0] > plate_right_edge]
    if len(mid) < min_points:
        return None
    angle, centre = fit_line_angle(mid)
    return SlipSurface(angle_deg=angle, points=mid, centre=centre, sliding=sliding)
