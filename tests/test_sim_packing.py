import math
from dataclasses import replace

import numpy as np
import pytest

from sim import packing
from sim.packing import (
    PackedPile,
    boundary_mask,
    drop_lattice,
    inside_profile,
    load_or_build_pile,
    pile_key,
)
from sim.scenario import load_scenario


@pytest.fixture
def paper():
    return load_scenario("paper")


# --- carving ----------------------------------------------------------------------------------


def test_inside_profile_flat_top_keeps_grains_one_radius_below(paper):
    r = 0.0015
    top = paper.pile_top_y
    x = np.full(3, paper.box.x_min + 0.02)
    y = np.array([top - r, top - r + 1e-6, top - 0.05])
    assert inside_profile(paper, x, y, np.full(3, r)).tolist() == [True, False, True]


def test_inside_profile_face_uses_perpendicular_distance(paper):
    r = 0.0015
    a = math.radians(paper.pile.slope_angle_deg)
    # points on the face line, then moved inwards along the inward normal by r -+ 1 um
    s = np.linspace(0.01, 0.05, 5)
    fx = paper.pile.crest_x + s * math.cos(a)
    fy = paper.pile_top_y - s * math.sin(a)
    nx, ny = -math.sin(a), -math.cos(a)
    inside = inside_profile(paper, fx + (r + 1e-6) * nx, fy + (r + 1e-6) * ny, np.full(5, r))
    outside = inside_profile(paper, fx + (r - 1e-6) * nx, fy + (r - 1e-6) * ny, np.full(5, r))
    assert inside.all() and not outside.any()


def test_inside_profile_vertical_face():
    s = load_scenario("paper")
    s = replace(s, pile=replace(s.pile, slope_angle_deg=90.0))
    x = np.array([s.pile.crest_x - 0.0016, s.pile.crest_x - 0.0014])
    y = np.full(2, s.box.y_floor + 0.01)
    assert inside_profile(s, x, y, np.full(2, 0.0015)).tolist() == [True, False]


def test_carved_area_matches_the_profile_area(paper):
    # a fine grid of tiny "grains" fills the profile: its area is the trapezoid's
    h = 2e-4
    gx, gy = np.meshgrid(np.arange(paper.box.x_min, paper.box.x_max, h) + h / 2,
                         np.arange(paper.box.y_floor, paper.box.y_floor + paper.box.height, h) + h / 2)
    keep = inside_profile(paper, gx.ravel(), gy.ravel(), np.zeros(gx.size))
    expected = (paper.pile.crest_x - paper.box.x_min) * paper.pile.height + \
        paper.pile.height**2 / (2 * math.tan(math.radians(paper.pile.slope_angle_deg)))
    assert keep.sum() * h * h == pytest.approx(expected, rel=0.01)


# --- fixed layer ---------------------------------------------------------------------------------


def test_boundary_mask_marks_grains_near_left_right_and_floor_only(paper):
    fb = paper.pile.fixed_boundary
    b = paper.box
    x = np.array([b.x_min + fb * 0.99, b.x_max - fb * 0.99, 0.0, 0.0, 0.0])
    y = np.array([0.0, 0.0, b.y_floor + fb * 0.99, b.y_floor + fb * 1.01, 0.0])
    assert boundary_mask(paper, x, y).tolist() == [True, True, True, False, False]


def test_boundary_mask_off_when_zero(paper):
    s = replace(paper, pile=replace(paper.pile, fixed_boundary=0.0))
    assert not boundary_mask(s, np.array([s.box.x_min]), np.array([s.box.y_floor])).any()


# --- deposition ----------------------------------------------------------------------------------


def test_drop_lattice_grains_do_not_overlap_and_stay_in_the_box(paper):
    y_start = paper.box.y_floor + 0.08
    pos, r = drop_lattice(paper, np.random.default_rng(3), y_start, 10**6)
    b = paper.box
    assert pos.shape[0] > 100
    assert (pos[:, 0] - r >= b.x_min - 1e-12).all() and (pos[:, 0] + r <= b.x_max + 1e-12).all()
    assert (pos[:, 1] - r >= y_start - 1e-12).all() and (pos[:, 1] + r <= b.y_floor + packing.RAIN_TOP * b.height + 1e-12).all()
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert (d - (r[:, None] + r[None, :]) > 0).all()


def test_drop_lattice_is_seeded_and_capped(paper):
    y0 = paper.box.y_floor
    a = drop_lattice(paper, np.random.default_rng(5), y0, 50)
    b = drop_lattice(paper, np.random.default_rng(5), y0, 50)
    c = drop_lattice(paper, np.random.default_rng(6), y0, 50)
    assert a[0].shape == (50, 2)
    assert np.array_equal(a[0], b[0]) and not np.array_equal(a[0], c[0])


# --- cache keys ----------------------------------------------------------------------------------


def test_pile_key_ignores_run_only_fields(paper):
    key = pile_key(paper)
    varied = [
        paper.with_overrides(plate_position="D"),
        paper.with_overrides(strength_reduction=1.3),
        paper.with_overrides(duration=0.1, frame_interval=0.01),
        paper.with_overrides(dt=1e-7),
        replace(paper, name="renamed", probe_e=replace(paper.probe_e, radius=0.01)),
        replace(paper, plate=replace(paper.plate, speed=0.05, width=0.02)),
    ]
    assert all(pile_key(s) == key for s in varied)


@pytest.mark.parametrize("change", [
    lambda s: s.with_overrides(seed=s.seed + 1),
    lambda s: replace(s, pile=replace(s.pile, crest_x=s.pile.crest_x + 0.001)),
    lambda s: replace(s, pile=replace(s.pile, bond_gap=s.pile.bond_gap * 2)),
    lambda s: replace(s, pile=replace(s.pile, fixed_boundary=0.0)),
    lambda s: replace(s, bond=replace(s.bond, strength_scale=0.5)),
    lambda s: replace(s, material=replace(s.material, restitution=0.9)),
    lambda s: replace(s, packing=replace(s.packing, rest_time=0.5)),
])
def test_pile_key_changes_with_packing_fields(paper, change):
    assert pile_key(change(paper)) != pile_key(paper)


def test_bed_key_ignores_carving_and_bonding(paper):
    carved = replace(paper, pile=replace(paper.pile, crest_x=-0.03, slope_angle_deg=50.0, bond_gap=3e-4,
                                         fixed_boundary=0.0))
    assert pile_key(carved, "bed") == pile_key(paper, "bed")
    assert pile_key(carved, "pile") != pile_key(paper, "pile")
    assert pile_key(replace(paper, pile=replace(paper.pile, height=0.09)), "bed") != pile_key(paper, "bed")


def test_pile_key_is_stable_across_calls_and_tracks_the_source(paper, monkeypatch):
    assert pile_key(paper) == pile_key(load_scenario("paper"))
    monkeypatch.setattr(packing, "source_fingerprint", lambda: "changed-engine")  # an edited engine
    changed = pile_key(paper)
    monkeypatch.undo()
    assert changed != pile_key(paper)


def test_default_cache_dir_honours_env(monkeypatch, tmp_path):
    monkeypatch.setenv("SLOPEWATCH_CACHE", str(tmp_path))
    assert packing.default_cache_dir() == tmp_path / "piles"
    monkeypatch.delenv("SLOPEWATCH_CACHE")
    assert packing.default_cache_dir().parts[-3:] == (".cache", "slopewatch", "piles")


def test_packed_pile_round_trips_without_pickle(tmp_path):
    pile = PackedPile(state={"x": np.arange(4.0), "pairs": np.zeros((2, 2), np.int32)}, key="abc",
                      facts={"particles": 4, "cached": False})
    pile.save(tmp_path / "p.npz")
    back = PackedPile.load(tmp_path / "p.npz")
    assert back.key == "abc" and back.facts == pile.facts
    assert set(back.state) == {"x", "pairs"} and np.array_equal(back.state["x"], pile.state["x"])
    assert back.state["pairs"].dtype == np.int32


def test_load_or_build_uses_the_cache(tmp_path, monkeypatch):
    s = load_scenario("quick")
    built = PackedPile(state={"x": np.ones(2)}, key=pile_key(s), facts={"particles": 2})
    calls = []
    monkeypatch.setattr(packing, "build_bed", lambda sc, progress=None: calls.append("bed") or
                        PackedPile(state={}, key=pile_key(sc, "bed"), facts={"particles": 0}))
    monkeypatch.setattr(packing, "build_pile", lambda sc, progress=None, bed=None: calls.append("pile") or built)
    first = load_or_build_pile(s, tmp_path)
    second = load_or_build_pile(s.with_overrides(plate_position="A", strength_reduction=1.1), tmp_path)
    assert calls == ["bed", "pile"]
    assert first.facts["cached"] is False and second.facts["cached"] is True
    assert np.array_equal(second.state["x"], built.state["x"])
    # a new carving reuses the cached bed
    load_or_build_pile(replace(s, pile=replace(s.pile, bond_gap=s.pile.bond_gap * 2)), tmp_path)
    assert calls == ["bed", "pile", "pile"]


def test_code_text_ignores_docstrings_and_comments_but_not_code(tmp_path):
    from sim.packing import code_text

    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Module."""\ndef f(x):\n    """Doc."""\n    return x + 1  # one\n')
    b.write_text('"""Other words."""\n\ndef f(x):\n    # a comment\n    """Changed doc."""\n    return x + 1\n')
    c.write_text('"""Module."""\ndef f(x):\n    """Doc."""\n    return x + 2\n')
    assert code_text(a) == code_text(b)
    assert code_text(a) != code_text(c)
