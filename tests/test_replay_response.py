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


@pytest.mark.parametrize("angle", [31.0, 40.0, 63.0])
def test_slip_surface_recovers_the_angle_of_a_sliding_wedge(angle):
    d = 0.003
    pos = _hex_pile(d)
    # A wedge above a line through (x0, 0) at `angle` slides down along it by 2 grain diameters.
    x0 = 0.03
    u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    above = (pos[:, 1] - (pos[:, 0] - x0) * math.tan(math.radians(angle))) > 0
    first = _lattice_frame(pos, d)
    moved = pos.copy()
    moved[above] -= 2 * d * u  # along the line, down-slope
    last = Frame(index=1, t=1.0, particles=Particles.from_arrays(
        id=first.particles.id, x=moved[:, 0], y=moved[:, 1], vx=first.particles.vx,
        vy=first.particles.vy, omega=first.particles.omega, radius=first.particles.radius),
        contacts=first.contacts)
    s = slip_surface(first, last, plate_right_edge=-1.0, min_displacement=d / 2)
    assert s is not None
    assert s.angle_deg == pytest.approx(angle, abs=3.0)
    assert s.sliding.sum() == above.sum()


def test_no_slip_when_nothing_moves():
    pos = _hex_pile()
    f = _lattice_frame(pos, 0.003)
    assert slip_surface(f, f, plate_right_edge=-1.0, min_displacement=0.0015) is None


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
