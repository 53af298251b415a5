import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from replay import figures  # noqa: E402
from sim.frame import BondBreak  # noqa: E402


def test_e_velocity_marks_alarm_and_peak(tmp_path):
    t = np.linspace(0, 1, 101)
    ax = figures.plot_e_velocity(t, -np.exp(-((t - 0.3) / 0.05) ** 2) * 1e-3, label="B",
                                 alarm_time=0.29, peak_time=0.3)
    labels = [line.get_label() for line in ax.get_lines()]
    assert "B" in labels and any("alarm 0.290" in s for s in labels) and any("E peak 0.300" in s for s in labels)
    assert ax.get_ylabel().endswith("(mm/s)")
    files = figures.save(ax.figure, tmp_path / "fig5")
    assert [f.suffix for f in files] == [".png", ".svg"] and all(f.stat().st_size > 1000 for f in files)
    plt.close("all")


def test_metric_timing_network_field_and_breaks_draw(lattice_frame, hex_pile):
    t = np.linspace(0, 1, 11)
    ax = figures.plot_metric({"II": (t, t), "III": (t, 2 * t)}, metric="avg_shortest_path")
    assert len(ax.get_lines()) == 2 and ax.get_ylabel() == "avg shortest path"
    ax = figures.plot_timing([-52.5, -62.5, -82.5], [0.2, 0.3, None], [0.21, 0.3, 0.5], labels="ABD")
    assert ax.get_xlabel() == "plate position x (mm)"
    frame = lattice_frame(hex_pile(nx=6, ny=4), 0.003)
    edges = np.column_stack([frame.contacts.i, frame.contacts.j])
    region_of = np.where(frame.particles.x < 0.009, 0, 1)
    ax = figures.plot_force_network(frame, edges, region_of=region_of, region_names=["I", "II"])
    assert len(ax.collections) == 3  # edges + two regions
    ax = figures.plot_velocity_field(frame, plate=(0.005, 0.02, 0.01))
    assert ax.get_title() == "t = 0.000 s"
    breaks = [BondBreak(t=0.1, i=0, j=1, mode="tension", x=0, y=0), BondBreak(t=0.15, i=1, j=2, mode="shear", x=0, y=0)]
    ax = figures.plot_bond_breaks(breaks, t_end=0.2, bins=4)
    heights = [r.get_height() for r in ax.patches]
    assert sum(heights) == 2
    plt.close("all")


def test_positions_between_the_named_ones_get_colours_of_their_own():
    colours = figures.position_colours(["A", "-57.5 mm", "B", "-67.5 mm", "C", "-77.5 mm", "D"])
    assert colours["A"] == figures.POSITION_COLOURS["A"] and colours["D"] == figures.POSITION_COLOURS["D"]
    assert len(set(colours.values())) == 7
