import math

import numpy as np
import pytest

from replay.response import displacement, e_peak, fit_line_angle, slip_surface
from sim.frame import Contacts, Frame, Particles, ProbeSample


def _lattice_frame(positions: np.ndarray, d: float, index: int = 0, t: float = 0.0) -> Frame:
    n = len(positions)
    parts = Particles.from_arrays(id=np.arange(n), x=positions[:, 0], y=positions[:, 1],
                                  vx=np.zeros(n), vy=np.zeros(n), omega=np.zeros(n),
                                  radius=np.full(n, d / 2))
    diff = positions[:, None, :] - positions[None, :, :]
    dist = np.linalg.norm(diff, axis=2)
    i, j = np.nonzero(np.triu(dist < 1.01 * d, k=1))
    m = len(i)
    cons = Contacts.from_arrays(i=i, j=j, fn=np.ones(m), fn_contact=np.ones(m), fn_bond=np.zeros(m),
                                ft=np.zeros(m), bonded=np.ones(m))
    return Frame(index=index, t=t, particles=parts, contacts=cons)


def _hex_pile(d=0.003, nx=40, ny=25):
    pts = [((ix + 0.5 * (iy % 2)) * d, iy * d * math.sqrt(3) / 2) for iy in range(ny) for ix in range(nx)]
    return np.array(pts)


def _moved_frame(first: Frame, moved: np.ndarray) -> Frame:
    p = first.particles
    return Frame(index=1, t=1.0, contacts=first.contacts, particles=Particles.from_arrays(
        id=p.id, x=moved[:, 0], y=moved[:, 1], vx=p.vx, vy=p.vy, omega=p.omega, radius=p.radius))


@pytest.mark.parametrize("position, angle", [("A", 50.0), ("B", 40.0), ("C", 31.0)])
def test_slip_surface_recovers_the_angle_of_a_sliding_wedge(position, angle):
    from monitor.synthetic import hex_pile_positions
    from sim.scenario import load_scenario

    s = load_scenario("paper").with_overrides(plate_position=position)
    pos, spacing = hex_pile_positions(s, 1400)
    first = _lattice_frame(pos, spacing)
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


def test_no_slip_when_nothing_moves_or_the_crest_heaves():
    from monitor.synthetic import hex_pile_positions
    from sim.scenario import load_scenario

    s = load_scenario("paper").with_overrides(plate_position="D")
    pos, spacing = hex_pile_positions(s, 1400)
    f = _lattice_frame(pos, spacing)
    assert slip_surface(f, f, s, min_displacement=0.003, min_crest_drop=0.003) is None
    heaved = pos.copy()
    heaved[pos[:, 0] > s.plate.x] += np.array([0.004, 0.002])  # pushed towards the slope and up
    assert slip_surface(f, _moved_frame(f, heaved), s, min_displacement=0.003, min_crest_drop=0.003) is None


def test_displacement_matches_ids_not_order():
    pos = _hex_pile(nx=3, ny=2)
    f0 = _lattice_frame(pos, 0.003)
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
