import math

import numpy as np
import pytest

from replay.response import crack_surface, displacement, e_peak, fit_line_angle, slip_surface
from sim.frame import BondBreak, Contacts, Frame, Particles, ProbeSample


def _moved_frame(first: Frame, moved: np.ndarray) -> Frame:
    p = first.particles
    return Frame(index=1, t=1.0, contacts=first.contacts, particles=Particles.from_arrays(
        id=p.id, x=moved[:, 0], y=moved[:, 1], vx=p.vx, vy=p.vy, omega=p.omega, radius=p.radius))


@pytest.mark.parametrize("position, angle", [("A", 50.0), ("B", 40.0), ("C", 31.0)])
def test_slip_surface_recovers_the_angle_of_a_sliding_wedge(position, angle, lattice_frame, hex_pile):
    from monitor.synthetic import hex_pile_positions
    from sim.scenario import load_scenario

    s = load_scenario("paper").with_overrides(plate_position=position)
    pos, spacing = hex_pile_positions(s, 1400)
    first = lattice_frame(pos, spacing)
    # The wedge above a plane from the plate's slope-side edge on the top, at `angle`, slides
    # down along it by two grain diameters. (A plane steeper than the 55 deg face would not
    # come out on the face, so A is tried at 50 deg, not the paper's 63.)
    edge_x = s.plate.x + s.plate.width / 2
    t = math.tan(math.radians(angle))
    above = pos[:, 1] > s.pile_top_y - (pos[:, 0] - edge_x) * t
    u = np.array([math.cos(math.radians(angle)), -math.sin(math.radians(angle))])
    moved = pos.copy()
    moved[above] += 2 * 0.003 * u
    slip = slip_surface(first, _moved_frame(first, moved), s, min_displacement=0.003, min_crest_drop=0.001)
    assert slip is not None
    assert slip.angle_deg == pytest.approx(angle, abs=3.0)
    ex, ey = s.probe_e_xy
    crest = np.hypot(pos[:, 0] - ex, pos[:, 1] - ey) <= s.probe_e.radius
    assert slip.crest_drop == pytest.approx(2 * 0.003 * math.sin(math.radians(angle)) * above[crest].mean())
    assert slip.sliding.sum() == above.sum()


def test_no_slip_when_nothing_moves_or_the_crest_heaves(lattice_frame, hex_pile):
    from monitor.synthetic import hex_pile_positions
    from sim.scenario import load_scenario

    s = load_scenario("paper").with_overrides(plate_position="D")
    pos, spacing = hex_pile_positions(s, 1400)
    f = lattice_frame(pos, spacing)
    assert slip_surface(f, f, s, min_displacement=0.003, min_crest_drop=0.003) is None
    heaved = pos.copy()
    heaved[pos[:, 0] > s.plate.x] += np.array([0.004, 0.002])  # pushed towards the slope and up
    assert slip_surface(f, _moved_frame(f, heaved), s, min_displacement=0.003, min_crest_drop=0.003) is None


def test_displacement_matches_ids_not_order(lattice_frame, hex_pile):
    pos = hex_pile(nx=3, ny=2)
    f0 = lattice_frame(pos, 0.003)
    p = f0.particles
    order = np.arange(len(pos))[::-1]
    f1 = Frame(index=1, t=0.1, contacts=f0.contacts, particles=Particles.from_arrays(
        id=p.id[order], x=p.x[order] + 0.001, y=p.y[order], vx=p.vx, vy=p.vy, omega=p.omega, radius=p.radius))
    np.testing.assert_allclose(displacement(f0, f1), np.tile([0.001, 0.0], (len(pos), 1)))


def test_e_peak_is_the_most_downward_velocity():
    samples = [ProbeSample(t=k * 1e-3, vx=0.0, vy=v, n=3) for k, v in enumerate([0.0, 0.01, -0.02, -0.05, -0.01])]
    peak = e_peak(samples)
    assert peak.t == pytest.approx(3e-3) and peak.vy == pytest.approx(-0.05)
    assert e_peak([]) is None


def test_fit_line_angle_horizontal_and_vertical():
    assert fit_line_angle(np.array([[0, 0], [1, 0], [2, 0.0]]))[0] == pytest.approx(0.0)
    assert fit_line_angle(np.array([[0, 0], [0, 1], [0, 2.0]]))[0] == pytest.approx(90.0)


def _crack_case(lattice_frame, position, angle, reach=1.0, slide=0.003, gap=0.0):
    """A hex pile, a line of bond breaks from the plate's slope-side edge at ``angle`` running
    ``reach`` of the way to the face (with an unbroken stretch of ``gap`` m in the middle),
    and the soil above the line moved ``slide`` m down along it."""
    from monitor.synthetic import hex_pile_positions
    from sim.scenario import load_scenario

    s = load_scenario("paper").with_overrides(plate_position=position)
    pos, spacing = hex_pile_positions(s, 1400)
    first = lattice_frame(pos, spacing)
    edge_x = s.plate.x + s.plate.width / 2
    a = math.radians(angle)
    # where the line meets the face: top - (x - edge) tan(a) = top - (x - crest) tan(face)
    tf = math.tan(math.radians(s.pile.slope_angle_deg))
    x_out = (edge_x * math.tan(a) - s.pile.crest_x * tf) / (math.tan(a) - tf)
    length = (x_out - edge_x) / math.cos(a) * reach
    along = np.arange(0.0, length, 0.0015)
    along = along[(along < length / 2 - gap / 2) | (along > length / 2 + gap / 2)]
    breaks = [BondBreak(t=0.1, i=0, j=1, mode="shear", x=edge_x + u * math.cos(a),
                        y=s.pile_top_y - u * math.sin(a)) for u in along]
    above = pos[:, 1] > s.pile_top_y - (pos[:, 0] - edge_x) * math.tan(a)
    moved = pos.copy()
    moved[above] += slide * np.array([math.cos(a), -math.sin(a)])
    return s, breaks, first, _moved_frame(first, moved)


@pytest.mark.parametrize("position, angle", [("A", 45.0), ("B", 40.0), ("C", 31.0)])
def test_crack_surface_recovers_the_angle_of_a_crack_from_the_plate_to_the_face(position, angle, lattice_frame):
    # (A at 45 deg: a crack from A's plate at 50 deg or more would run within a grain of the
    # 55 deg face all the way down)
    s, breaks, first, last = _crack_case(lattice_frame, position, angle, gap=0.007)  # a 7 mm unbroken stretch
    crack = crack_surface(breaks, first, last, s)
    assert crack is not None
    assert crack.angle_deg == pytest.approx(angle, abs=3.0)
    assert crack.slide == pytest.approx(0.003, rel=0.1)
    # the crack as it first ran through: the breaks from the plate up to the face
    assert crack.breaks.tolist() == list(range(len(crack.breaks))) and len(crack.breaks) > len(breaks) / 2


def test_crack_surface_is_the_crack_when_it_first_ran_through(lattice_frame):
    # later breaks further down the face (the slid mass breaking up) do not move its toe
    s, breaks, first, last = _crack_case(lattice_frame, "B", 40.0)
    crack = crack_surface(breaks, first, last, s)
    debris = [BondBreak(t=0.5, i=0, j=1, mode="tension", x=crack.toe[0] + 0.002 * k,
                        y=crack.toe[1] - 0.002 * k * math.tan(math.radians(55))) for k in range(1, 15)]
    later = crack_surface(breaks + debris, first, last, s)
    assert later.toe.tolist() == crack.toe.tolist() and later.time == crack.time == 0.1


def test_no_crack_surface_when_the_crack_stops_short_or_the_face_did_not_slide(lattice_frame):
    s, breaks, first, last = _crack_case(lattice_frame, "B", 40.0, reach=0.3)
    assert crack_surface(breaks, first, last, s) is None  # ends inside the pile
    s, breaks, first, last = _crack_case(lattice_frame, "C", 31.0, gap=0.015)
    assert crack_surface(breaks, first, last, s) is None  # two cracks 15 mm apart are not one
    s, breaks, first, last = _crack_case(lattice_frame, "B", 40.0, slide=0.0001)
    assert crack_surface(breaks, first, last, s) is None  # through, but the face moved 0.1 mm
    s, breaks, first, last = _crack_case(lattice_frame, "B", 40.0, slide=-0.003)
    assert crack_surface(breaks, first, last, s) is None  # pushed up the slope: heave
    assert crack_surface([], first, last, s) is None


def test_crack_surface_follows_the_boundary_of_the_slid_block_not_a_crack_inside_it(lattice_frame):
    # first a shallow crack at 25 deg runs through inside the block (both grains of each broken
    # bond move), then the block slides on a deeper crack at 40 deg (one grain of each bond moves)
    s, deep, first, last = _crack_case(lattice_frame, "B", 40.0)
    pos = np.column_stack([first.particles.x, first.particles.y])
    edge_x = s.plate.x + s.plate.width / 2
    above = pos[:, 1] > s.pile_top_y - (pos[:, 0] - edge_x) * math.tan(math.radians(40.0))

    def nearest(q, side):
        d = np.hypot(*(pos - q).T)
        d[above != side] = np.inf
        return int(np.argmin(d))

    _, shallow, _, _ = _crack_case(lattice_frame, "B", 25.0)
    internal = [BondBreak(t=0.1, i=nearest((b.x, b.y), True), j=nearest((b.x + 0.003, b.y), True),
                          mode="shear", x=b.x, y=b.y) for b in shallow]
    boundary = [BondBreak(t=0.2, i=nearest((b.x, b.y), True), j=nearest((b.x, b.y), False),
                          mode="shear", x=b.x, y=b.y) for b in deep]
    crack = crack_surface(internal + boundary, first, last, s)
    assert crack.time == 0.1  # it first ran through inside the block...
    assert crack.angle_deg == pytest.approx(40.0, abs=3.0)  # ...but the block slid on the deep one
