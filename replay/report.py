"""Every figure set of slopewatch, in one place.

One run's figures (``replay --plots``), the A-D comparison (``validate --report``), the demo's
figure, the strength-reduction E speeds (``srm --report``) and the sweep plots (``sweep``).
Each set is a function that takes results and a folder and returns the files it wrote (PNG
and SVG); the panels themselves are the ``ax`` functions of :mod:`replay.figures`. matplotlib
is imported here only, with the Agg backend (files, no window), when a set is drawn.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .session import ReplayResult

#: The paper's metric names for axis labels.
METRIC_LABELS = {
    "avg_degree": "average degree <k>",
    "clustering": "clustering coefficient C",
    "avg_shortest_path": "average shortest path L",
}


def _plt():
    """matplotlib.pyplot on the Agg backend: the one ``matplotlib.use`` of slopewatch."""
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


def demo_figure(log_path: Path, metrics_path: Path, summary, stem: Path) -> list[Path]:
    """E probe velocity (top) and zone II average shortest path (bottom), alarm and peak marked."""
    import pyarrow.parquet as pq

    from sim.frame import ProbeSample
    from sim.log import open_log

    from . import figures
    from .response import e_probe_series

    plt = _plt()

    with open_log(log_path) as log:
        t, _, vy = e_probe_series(log.scalars(ProbeSample))
    table = pq.read_table(metrics_path).to_pydict()
    region = summary.alarm_region
    rows = [k for k, r in enumerate(table["region"]) if r == region]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, layout="constrained")
    figures.plot_e_velocity(t, vy, label="E probe", alarm_time=summary.alarm_time_s,
                            peak_time=summary.e_peak_time_s, ax=ax1)
    figures.plot_metric({f"zone {region}": ([table["t"][k] for k in rows],
                                            [table["avg_shortest_path"][k] for k in rows])},
                        metric="average shortest path", alarm_time=summary.alarm_time_s,
                        peak_time=summary.e_peak_time_s, ax=ax2)
    fig.suptitle("slopewatch demo: the alarm against the slope-top velocity peak")
    files = figures.save(fig, stem)
    plt.close(fig)
    return files



def srm_figure(result, folder: str | Path) -> list[Path]:
    """E's speed across k, one panel per position (as the paper describes): the followed
    grains' speed that each run's verdict read (:attr:`replay.studies.srm.SrmResult.e_speed`),
    whatever the log's /probe_e carries.

    ``result`` is a :class:`replay.studies.srm.SrmResult` (its ``positions``, ``rows``,
    ``e_speed``, ``velocity_threshold`` and ``fs_bound`` are used).
    """
    import matplotlib

    from . import figures

    plt = _plt()

    pos = list(result.positions)
    fig, axes = plt.subplots(len(pos), 1, figsize=(7, 2.6 * len(pos)), sharex=True, layout="constrained",
                             squeeze=False)
    cmap = matplotlib.colormaps["viridis"]
    ks = sorted({r["k"] for r in result.rows})
    for ax, p in zip(axes[:, 0], pos):
        for r in sorted((r for r in result.rows if r["position"] == p), key=lambda r: r["k"]):
            t, v = result.e_speed[(p, r["k"])]
            colour = cmap((ks.index(r["k"])) / max(1, len(ks) - 1))
            ax.plot(t, v * figures.MM, color=colour, lw=1, ls="-" if r["failed"] else "--",
                    label=f"k = {r['k']:.4g}" + (" (failed)" if r["failed"] else ""))
        ax.axhline(result.velocity_threshold * figures.MM, color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"{p}: E speed (mm/s)")
        ax.set_yscale("log")
        ax.legend(fontsize="x-small", ncols=2)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"E's followed grains across strength-reduction factors (F_s {result.fs_bound})")
    files = figures.save(fig, Path(folder) / "srm_e_speed")
    plt.close(fig)
    return files


def sweep_figures(rows: list[dict[str, Any]], parameters: list[str], folder: str | Path) -> list[Path]:
    """For each swept parameter: alarm time, E peak time, lead time, slip angle against it."""
    from . import figures

    plt = _plt()

    files: list[Path] = []
    shown = [("alarm_time_s", "alarm onset (s)"), ("e_peak_time_s", "E peak (s)"),
             ("lead_time_s", "lead time (s)"), ("slip_angle_deg", "slip angle (deg)")]
    for p in parameters:
        fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3), layout="constrained")
        values = [r[p] for r in rows]
        cats = sorted({str(v) for v in values}) if any(isinstance(v, str) for v in values) else None
        for ax, (col, label) in zip(axes, shown):
            x = [cats.index(str(r[p])) if cats else r[p] for r in rows if r.get(col) is not None]
            y = [r[col] for r in rows if r.get(col) is not None]
            ax.plot(x, y, "o", mfc="none")
            if cats:
                ax.set_xticks(range(len(cats)), cats)
            ax.set_xlabel(p)
            ax.set_ylabel(label)
        files += figures.save(fig, Path(folder) / f"sweep_{p.replace('.', '_')}")
        plt.close(fig)
    return files
