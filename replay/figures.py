"""The paper's figures (and better), each a function that draws into an ``ax`` and returns it.

Inputs are plain arrays and records, so a user can draw any of them from Python for their own
runs. Units on axes: mm for positions, mm/s for velocities, s for time (SI inside).
:func:`save` writes a figure as PNG and SVG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from sim.frame import BondBreak, Frame

MM = 1e3  # m -> mm, for axes only

#: One colour per plate position, reused in every figure so A-D read the same everywhere.
POSITION_COLOURS = {"A": "tab:red", "B": "tab:blue", "C": "tab:green", "D": "tab:gray"}
#: Colours for plate positions given as x (between or beyond A-D), none of A-D's.
_OTHER_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def position_colours(labels: Sequence[str]) -> dict[str, str]:
    """A colour per plate-position label: A-D their own, the others from a palette of
    colours A-D do not use, in the order given (cycling after six)."""
    out, k = {}, 0
    for label in labels:
        if label in out:
            continue
        if label in POSITION_COLOURS:
            out[label] = POSITION_COLOURS[label]
        else:
            out[label] = _OTHER_COLOURS[k % len(_OTHER_COLOURS)]
            k += 1
    return out


def _ax(ax=None):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    return ax


def _mark_times(ax, alarm_time: float | None, peak_time: float | None, colour: str = "k") -> None:
    if alarm_time is not None:
        ax.axvline(alarm_time, color=colour, ls="--", lw=1, label=f"alarm {alarm_time:.3f} s")
    if peak_time is not None:
        ax.axvline(peak_time, color=colour, ls=":", lw=1, label=f"E peak {peak_time:.3f} s")


def plot_e_velocity(t: np.ndarray, vy: np.ndarray, *, label: str = "E", colour: str | None = None,
                    alarm_time: float | None = None, peak_time: float | None = None, ax=None):
    """Mean y-velocity of the E probe against time (paper Fig. 5), mm/s."""
    ax = _ax(ax)
    line, = ax.plot(t, np.asarray(vy) * MM, color=colour, lw=1.2, label=label)
    _mark_times(ax, alarm_time, peak_time, line.get_color())
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("E probe mean $v_y$ (mm/s)")
    ax.legend(fontsize="small")
    return ax


def plot_metric(series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, metric: str,
                alarm_time: float | None = None, peak_time: float | None = None,
                colours: Mapping[str, str] | None = None, ax=None):
    """One network metric against time for several curves (regions, or positions for II).

    ``series`` maps a curve label to ``(t, value)``; ``metric`` names the y axis.
    """
    ax = _ax(ax)
    for label, (t, v) in series.items():
        ax.plot(t, v, lw=1.1, label=label, color=(colours or {}).get(label))
    _mark_times(ax, alarm_time, peak_time)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(metric.replace("_", " "))
    ax.legend(fontsize="small", ncols=2)
    return ax


def plot_timing(positions_mm: Sequence[float], alarm_times: Sequence[float | None],
                peak_times: Sequence[float | None], *, labels: Sequence[str] | None = None, ax=None):
    """Alarm onset time and E peak time against plate position (paper Fig. 13)."""
    ax = _ax(ax)
    x = np.asarray(positions_mm, dtype=float)
    a = np.array([np.nan if v is None else v for v in alarm_times], dtype=float)
    p = np.array([np.nan if v is None else v for v in peak_times], dtype=float)
    ax.plot(x, a, "o", ms=8, mfc="none", label="alarm onset (avg. shortest path jump)")
    ax.plot(x, p, "x", ms=8, label="E probe downward-velocity peak")
    for k, xv in enumerate(x):
        if np.isnan(a[k]):
            ax.annotate("no alarm", (xv, np.nanmax(np.r_[p, a, 0.0]) * 0.05), ha="center", fontsize="small")
        if labels is not None:
            ax.annotate(labels[k], (xv, 0), xytext=(0, 4), textcoords="offset points", ha="center")
    ax.set_xlabel("plate position x (mm)")
    ax.set_ylabel("time (s)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize="small")
    return ax


def plot_velocity_field(frame: Frame, *, scale_mm_s: float | None = None, ax=None,
                        plate: tuple[float, float, float] | None = None):
    """Velocity vectors of the grains at one frame (paper Figs. 2 and 4).

    ``plate`` is ``(x_centre, y_bottom, width)`` in m to draw the plate.
    """
    ax = _ax(ax)
    p = frame.particles
    speed = np.hypot(p.vx, p.vy) * MM
    q = ax.quiver(p.x * MM, p.y * MM, p.vx * MM, p.vy * MM, speed, cmap="viridis",
                  angles="xy", scale_units="xy", scale=scale_mm_s or None, width=0.002)
    ax.figure.colorbar(q, ax=ax, label="speed (mm/s)")
    if plate is not None:
        xc, yb, w = plate
        ax.plot([(xc - w / 2) * MM, (xc + w / 2) * MM], [yb * MM, yb * MM], color="k", lw=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"t = {frame.t:.3f} s")
    return ax


def plot_force_network(frame: Frame, edges: np.ndarray, *, region_of: np.ndarray | None = None,
                       region_names: Sequence[str] | None = None, ax=None):
    """The force-chain network of a frame: edges as segments, grains coloured by region (Fig. 6).

    ``edges`` is an ``(E, 2)`` array of particle ids; ``region_of`` an ``(N,)`` int array of
    region index per particle id (-1 = none).
    """
    from matplotlib.collections import LineCollection

    ax = _ax(ax)
    p = frame.particles
    n = int(p.id.max()) + 1
    xy = np.full((n, 2), np.nan)
    xy[p.id] = np.column_stack([p.x, p.y]) * MM
    segs = np.stack([xy[edges[:, 0]], xy[edges[:, 1]]], axis=1) if len(edges) else np.zeros((0, 2, 2))
    ax.add_collection(LineCollection(segs, colors="k", linewidths=0.5))
    if region_of is not None:
        cmap = __import__("matplotlib").colormaps["tab10"]
        for k, name in enumerate(region_names or []):
            sel = region_of[p.id] == k
            ax.scatter(p.x[sel] * MM, p.y[sel] * MM, s=4, color=cmap(k), label=name)
        ax.legend(fontsize="small", markerscale=3, loc="upper right")
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    return ax


def plot_slip_surface(first: Frame, last: Frame, breaks: Sequence[BondBreak], crack=None, *, ax=None):
    """Where the slope slid (paper Figs. 2-4): each grain at its start, coloured by how far it
    moved (log scale, 1 um - 10 mm), every broken bond as a cross, the crack that reached the
    face in red and its chord (the slip angle) as a dashed line.

    ``crack`` is a :class:`replay.response.CrackSurface` or None (no slip).
    """
    from matplotlib.colors import LogNorm

    from .response import displacement

    ax = _ax(ax)
    p = first.particles
    moved = np.linalg.norm(displacement(first, last)[p.id], axis=1) * MM
    sc = ax.scatter(p.x * MM, p.y * MM, c=np.clip(np.nan_to_num(moved), 1e-3, 10), s=6, cmap="viridis",
                    norm=LogNorm(1e-3, 10))
    ax.figure.colorbar(sc, ax=ax, label="displacement over the run (mm)")
    if breaks:
        xy = np.array([[b.x, b.y] for b in breaks]) * MM
        ax.plot(xy[:, 0], xy[:, 1], "x", color="0.4", ms=3, label=f"broken bonds ({len(breaks)})")
        if crack is not None:
            c = xy[crack.breaks]
            ax.plot(c[:, 0], c[:, 1], "x", color="tab:red", ms=4, label="crack to the face")
            ax.plot([crack.edge[0] * MM, crack.toe[0] * MM], [crack.edge[1] * MM, crack.toe[1] * MM], "--",
                    color="tab:red", lw=1.5, label=f"slip surface {crack.angle_deg:.1f} deg")
        ax.legend(fontsize="small", loc="lower left")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title("no slip surface" if crack is None else
                 f"slip surface {crack.angle_deg:.1f} deg, face slid {crack.slide * MM:.2f} mm")
    return ax


def plot_bond_breaks(breaks: Sequence[BondBreak], *, t_end: float, bins: int = 100, ax=None):
    """Bond breaks over time by mode (tension, shear), as a stacked histogram."""
    from .response import bond_break_counts

    ax = _ax(ax)
    edges = np.linspace(0.0, t_end, bins + 1)
    counts = bond_break_counts(breaks, edges)
    width = edges[1] - edges[0]
    ax.bar(edges[:-1], counts["tension"], width=width, align="edge", label="tension", color="tab:orange")
    ax.bar(edges[:-1], counts["shear"], width=width, align="edge", bottom=counts["tension"],
           label="shear", color="tab:purple")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"bond breaks per {width * 1e3:.1f} ms")
    ax.legend(fontsize="small")
    return ax


def save(fig, path: str | Path) -> list[Path]:
    """Write ``fig`` as ``path`` with .png and .svg suffixes; returns the files written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for suffix in (".png", ".svg"):
        target = path.with_suffix(suffix)
        fig.savefig(target, dpi=150)
        out.append(target)
    return out
