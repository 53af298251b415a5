"""The ParaView export: the series reads back with meshio and holds the frames' values."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from monitor.regions import default_regions
from sim.scenario import Scenario
from slopewatch.cli import main
from tests.log_samples import SCENARIO, as_v2, make_records, write_log

meshio = pytest.importorskip("meshio", reason="meshio (the VTK writer) is not installed")


@pytest.fixture
def log(tmp_path):
    records = make_records(6, seed=3, n=15, m=25)
    path = tmp_path / "run.mcap"
    write_log(path, records)
    return path, [r for r in records if r.__class__.__name__ == "Frame"]


def test_series_reads_back_with_meshio(runner, log, tmp_path):
    path, frames = log
    out = tmp_path / "vtk"
    result = runner.invoke(main, ["log", "export", str(path), "--vtk", str(out), "--every", "2"])
    assert result.exit_code == 0, result.output
    pvd = ET.parse(out / "run.pvd").getroot()
    sets = pvd.findall("./Collection/DataSet")
    frames = [as_v2(f) for f in frames]  # what the (version-2, float32) log stores
    kept = frames[::2]
    assert [float(s.get("timestep")) for s in sets if s.get("part") == "0"] == [f.t for f in kept]
    layout = default_regions(Scenario.from_dict(SCENARIO))
    first = frames[0].particles
    for f in kept:
        p, c = f.particles, f.contacts
        g = meshio.read(out / f"grains_{f.index:06d}.vtu")
        np.testing.assert_array_equal(g.points[:, :2], np.column_stack((p.x, p.y)))
        np.testing.assert_array_equal(g.point_data["radius"], p.radius)
        np.testing.assert_array_equal(g.point_data["velocity"][:, :2], np.column_stack((p.vx, p.vy)))
        # ids are 0..n-1 in every sample frame, so the displacement is a plain difference
        np.testing.assert_allclose(g.point_data["displacement"][:, :2],
                                   np.column_stack((p.x - first.x, p.y - first.y)), atol=1e-15)
        # membership is fixed at the log's first frame, as the monitor counts it
        masks = layout.masks(first.x, first.y)
        want = np.where(masks.any(axis=0), masks.argmax(axis=0), -1)
        np.testing.assert_array_equal(g.point_data["region"], want)
        k = meshio.read(out / f"contacts_{f.index:06d}.vtu")
        np.testing.assert_array_equal(k.cells_dict["line"], np.column_stack((c.i, c.j)))
        for name in ("fn", "fn_contact", "fn_bond", "ft"):
            np.testing.assert_array_equal(k.cell_data[name][0], getattr(c, name))
        np.testing.assert_array_equal(k.cell_data["bonded"][0], c.bonded)
    assert re.search(r"wrote .*run\.pvd: 3 frames", result.stdout)


def test_export_needs_a_target(runner, log):
    result = runner.invoke(main, ["log", "export", str(log[0])])
    assert result.exit_code == 2 and "--out" in result.output and "--vtk" in result.output
