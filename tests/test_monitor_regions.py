"""Region layout, user regions from TOML, membership."""

import numpy as np
import pytest

from monitor.regions import Membership, Region, RegionError, default_regions, load_regions
from sim.scenario import load_scenario


@pytest.fixture(params=["paper", "quick"])
def scenario(request):
    return load_scenario(request.param)


def test_default_layout_tiles_the_box(scenario):
    layout = default_regions(scenario)
    box = scenario.box
    rng = np.random.default_rng(0)
    x = rng.uniform(box.x_min, box.x_max, 20000)
    y = rng.uniform(box.y_floor, box.y_floor + box.height, 20000)
    # the cut lines themselves too: points on shared edges must land in exactly one region
    cuts_x = [r.polygon[:, 0] for r in layout.regions]
    cuts_y = [r.polygon[:, 1] for r in layout.regions]
    ux, uy = np.unique(np.concatenate(cuts_x)), np.unique(np.concatenate(cuts_y))
    ux = ux[(ux >= box.x_min) & (ux <= box.x_max)]
    uy = uy[(uy >= box.y_floor) & (uy <= box.y_floor + box.height)]
    gx, gy = np.meshgrid(np.concatenate([ux, [box.x_min, box.x_max]]),
                         np.concatenate([uy, [box.y_floor, box.y_floor + box.height]]))
    x, y = np.concatenate([x, gx.ravel()]), np.concatenate([y, gy.ravel()])
    counts = layout.masks(x, y).sum(axis=0)
    assert (counts == 1).all()


def test_region_ii_holds_the_crest_and_e(scenario):
    layout = default_regions(scenario)
    ii = layout.regions[layout.names.index("II")]
    ex, ey = scenario.probe_e_xy
    assert ii.contains([ex, scenario.pile.crest_x + 0.002], [ey, scenario.pile_top_y - 0.004]).all()
    # the left wall's top corner is region I, the floor under the toe region V
    assert layout.regions[0].contains([scenario.box.x_min + 0.002], [scenario.pile_top_y - 0.002])[0]
    assert layout.regions[4].contains([scenario.toe_x], [scenario.box.y_floor + 0.002])[0]
    assert layout.alarm_region == "II"


def test_paper_layout_numbers():
    s = load_scenario("paper")
    ii = default_regions(s).regions[1]
    # II: from a quarter of the 110 mm pile height left of the crest, down a third of it
    assert ii.polygon[:, 0].min() == pytest.approx(s.pile.crest_x - 0.0275)
    assert ii.polygon[:, 1].min() == pytest.approx(s.pile_top_y - 0.110 / 3)


def test_polygon_contains_matches_hand_made_triangle():
    tri = Region("t", [[0, 0], [1, 0], [0, 1]])
    assert tri.contains([0.2, 0.6, -0.1, 0.4], [0.2, 0.6, 0.5, 0.4]).tolist() == [True, False, False, True]


def test_load_regions_in_mm(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text('alarm_region = "top"\n[[region]]\nname = "top"\n'
                 'polygon_mm = [[-50, 0], [0, 0], [0, 50], [-50, 50]]\n'
                 '[[region]]\nname = "low"\npolygon_mm = [[-50, -50], [0, -50], [0, 0]]\n')
    layout = load_regions(p)
    assert layout.names == ("top", "low") and layout.alarm_region == "top"
    assert layout.regions[0].contains([-0.010], [0.010])[0]
    assert not layout.regions[0].contains([-0.060], [0.010])[0]


@pytest.mark.parametrize("text, message", [
    ("", "needs at least one"),
    ('[[region]]\nname = "a"\npolygon_mm = [[0, 0], [1, 1]]\n', "polygon_mm must be"),
    ('[[region]]\nname = "a"\npolygon_mm = [[0, 0], [1, 0], [0, 1]]\ncolour = 1\n', "only name"),
    ('alarm_region = "b"\n[[region]]\nname = "a"\npolygon_mm = [[0, 0], [1, 0], [0, 1]]\n', "alarm region"),
    ('[[region]]\nname = "a"\npolygon_mm = [[0, 0], [1, 0], [0, 1]]\n' * 2, "unique"),
    ("x = [", "invalid TOML"),
])
def test_load_regions_errors_name_the_file(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(RegionError, match=message) as err:
        load_regions(p)
    assert str(p) in str(err.value)


def test_missing_region_file(tmp_path):
    with pytest.raises(RegionError, match="no such region file"):
        load_regions(tmp_path / "none.toml")


def test_membership_initial_follows_the_soil_current_does_not():
    layout = default_regions(load_scenario("paper"))
    ids = np.array([0, 1, 2])
    x0, y0 = np.array([-0.09, -0.04, 0.0]), np.array([0.045, 0.045, -0.055])
    x1 = np.array([-0.09, -0.09, 0.0])   # grain 1 moved from II into I
    initial, current = Membership(layout, "initial"), Membership(layout, "current")
    first = initial.masks(ids, x0, y0).copy()
    assert first[:, 1].tolist() == [False, True, False, False, False]
    assert (initial.masks(ids, x1, y0) == first).all()
    current.masks(ids, x0, y0)
    assert current.masks(ids, x1, y0)[:, 1].tolist() == [True, False, False, False, False]
    with pytest.raises(ValueError):
        Membership(layout, "later")
