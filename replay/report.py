"""Figure sets: one run's figures (``replay --plots``) and the A-D comparison (``validate --report``)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .session import ReplayResult

#: The paper's metric names for axis labels.
METRIC_LABELS = {
    "avg_degree": "average degree <k>",
    "clustering": "clustering coefficient C",
    "avg_shortest_path": "average shortest path L",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def region_series(result: ReplayResult, metric: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{region: (t, value)}`` of one metric from a replay's metrics table."""
    table = result.metrics.to_pydict()
    region = np.array(table["region"])
    t = np.array(table["t"], dtype=float)
    v = np.array([np.nan if x is None else x for x in table[metric]], dtype=float)
    return {r: (t[region == r], v[region == r]) for r in dict.fromkeys(table["region"])}


def run_figures(result: ReplayResult, folder: str | Path) -> list[Path]:
    """Write one run's figures into ``folder`` (PNG + SVG each); returns the files.

    e_velocity (Fig. 5), network_regions (Fig. 6), metrics_<name> for every region (Figs. 7-9),
    velocity_<k> at the snapshot times (Figs. 2/4), slip_surface and bond_breaks.
    """
    from monitor.regions import Membership

    from . import figures

    plt = _plt()
    folder = Path(folder)
    files: list[Path] = []
    s = result.summary
    tag = _run_tag(result)

    from .response import e_probe_series

    t, _, vy = e_probe_series(result.probe)
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    figures.plot_e_velocity(t, vy, label=f"E probe ({tag})", alarm_time=s.alarm_time_s,
                            peak_time=s.e_peak_time_s, ax=ax)
    files += figures.save(fig, folder / "e_velocity")
    plt.close(fig)

    if result.first_frame is not None:
        from monitor.network import make_edge_rule
        from monitor.regions import default_regions

        layout = default_regions(result.scenario)
        frame = result.first_frame
        edges = make_edge_rule("all").edges(frame.contacts)
        masks = Membership(layout, "initial").masks(frame.particles.id, frame.particles.x, frame.particles.y)
        region_of = np.full(masks.shape[1], -1)
        for k, m in enumerate(masks):
            region_of[m] = k
        fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
        figures.plot_force_network(frame, edges, region_of=region_of, region_names=layout.names, ax=ax)
        ax.set_title(f"contact-force network at t = {frame.t:.3f} s and regions I-V ({tag})")
        files += figures.save(fig, folder / "network_regions")
        plt.close(fig)

    for metric, label in METRIC_LABELS.items():
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        figures.plot_metric(region_series(result, metric), metric=label, alarm_time=s.alarm_time_s,
                            peak_time=s.e_peak_time_s, ax=ax)
        ax.set_title(f"{label} by region ({tag})")
        files += figures.save(fig, folder / f"metrics_{metric}")
        plt.close(fig)

    plate = result.scenario.plate
    for k, (when, frame) in enumerate(sorted(result.snapshots.items())):
        fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
        py = _plate_y_at(result, frame.t)
        figures.plot_velocity_field(frame, ax=ax, plate=None if py is None else (plate.x, py, plate.width))
        files += figures.save(fig, folder / f"velocity_{k}")
        plt.close(fig)

    if result.first_frame is not None and result.last_frame is not None:
        fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
        figures.plot_slip_surface(result.first_frame, result.last_frame, result.breaks, result.slip, ax=ax)
        ax.set_title(f"{ax.get_title()} ({tag})")
        files += figures.save(fig, folder / "slip_surface")
        plt.close(fig)

    t_end = result.last_frame.t if result.last_frame is not None else 0.0
    if t_end > 0:
        fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
        figures.plot_bond_breaks(result.breaks, t_end=t_end, ax=ax)
        if s.alarm_time_s is not None:
            ax.axvline(s.alarm_time_s, color="k", ls="--", lw=1, label="alarm onset")
        ax.set_title(f"bond breaks ({tag})")
        files += figures.save(fig, folder / "bond_breaks")
        plt.close(fig)
    return files


def _run_tag(result: ReplayResult) -> str:
    p = result.scenario.plate
    name = p.position or f"x = {p.x * 1e3:.1f} mm"
    return f"{result.scenario.name}, plate {name}, seed {result.scenario.seed}"


def _plate_y_at(result: ReplayResult, t: float) -> float | None:
    best = None
    for sample in result.plate:
        if sample.t <= t + 1e-12:
            best = sample.y
    return best


def comparison_figures(results: Sequence[ReplayResult], folder: str | Path) -> list[Path]:
    """Figures over plate positions: E velocity for each (Fig. 5), zone II metrics for each
    (Figs. 10-12), and alarm onset and E peak times against plate position (Fig. 13)."""
    from . import figures

    plt = _plt()
    folder = Path(folder)
    files: list[Path] = []
    label = {id(r): (r.scenario.plate.position or f"{r.scenario.plate.x * 1e3:.1f} mm") for r in results}
    colours = figures.position_colours([label[id(r)] for r in results])

    from .response import e_probe_series

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for r in results:
        t, _, vy = e_probe_series(r.probe)
        figures.plot_e_velocity(t, vy, label=label[id(r)], colour=colours[label[id(r)]], ax=ax)
    ax.set_title("E probe y-velocity by plate position")
    files += figures.save(fig, folder / "fig05_e_velocity")
    plt.close(fig)

    for n, (metric, mlabel) in zip((10, 12, 11), METRIC_LABELS.items()):
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        series = {}
        for r in results:
            region = r.summary.alarm_region
            series[label[id(r)]] = region_series(r, metric).get(region, (np.array([]), np.array([])))
        figures.plot_metric(series, metric=mlabel, colours=colours, ax=ax)
        for r in results:
            if r.summary.alarm_time_s is not None:
                ax.axvline(r.summary.alarm_time_s, color=colours[label[id(r)]], ls="--", lw=0.8)
        ax.set_title(f"zone II {mlabel} by plate position (dashed: alarm onset)")
        files += figures.save(fig, folder / f"fig{n:02d}_zone_ii_{metric}")
        plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    figures.plot_timing([r.scenario.plate.x * 1e3 for r in results],
                        [r.summary.alarm_time_s for r in results],
                        [r.summary.e_peak_time_s for r in results],
                        labels=[label[id(r)] for r in results], ax=ax)
    ax.set_title("alarm onset and E peak time against plate position")
    files += figures.save(fig, folder / "fig13_timing")
    plt.close(fig)
    return files
