"""Engine physics against analytic results: Hertz impacts, incline friction, conservation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.engine import BlowUpError, Engine, PlateMotion, automatic_time_step, rayleigh_time_step
from sim.scenario import load_scenario

R = 0.0015  # m, the paper's grain radius


@pytest.fixture(scope="module")
def base():
    return load_scenario("quick")


def scenario(base, **run_and_material):
    """quick scenario with run/material/bond fields replaced (names looked up per section)."""
    sections = {"run": {}, "material": {}, "bond": {}}
    for key, value in run_and_material.items():
        sec = next(s for s in sections if hasattr(getattr(base, s), key))
        sections[sec][key] = value
    return replace(base, **{s: replace(getattr(base, s), **kw) for s, kw in sections.items()})


def hertz_constants(s, r1=R, r2=R):
    mat = s.material
    e_mod = 2 * mat.shear_modulus * (1 + mat.poisson_ratio)
    e_star = e_mod / (2 * (1 - mat.poisson_ratio**2))
    m1, m2 = (mat.density * 4 / 3 * math.pi * r**3 for r in (r1, r2))
    return e_star, r1 * r2 / (r1 + r2), m1 * m2 / (m1 + m2)


def collide(s, v0, r1=R, r2=R):
    """Head-on impact at relative speed v0; returns (contact time s, restitution)."""
    pos = np.array([[-r1 - 2e-6, 0.0], [r2 + 2e-6, 0.0]])
    vel = np.array([[v0 / 2, 0.0], [-v0 / 2, 0.0]])
    eng = Engine(s, pos, np.array([r1, r2]), velocities=vel)
    touching = 0
    for _ in range(200000):
        eng.advance(1)
        if len(eng.contacts()):
            touching += 1
        elif touching:
            break
    p = eng.particles()
    return touching * eng.dt, (p.vx[1] - p.vx[0]) / v0


@pytest.mark.parametrize("r2", [R, 0.7 * R])
def test_hertz_contact_time(base, r2):
    s = scenario(base, gravity=0.0, restitution=1.0, dt=2e-8)
    v0 = 0.5
    t_c, e = collide(s, v0, R, r2)
    e_star, r_star, m_star = hertz_constants(s, R, r2)
    expected = 2.868 * (m_star**2 / (r_star * e_star**2 * v0)) ** 0.2
    assert t_c == pytest.approx(expected, rel=0.01)
    assert e == pytest.approx(1.0, abs=2e-3)  # elastic: energy comes back


@pytest.mark.parametrize("restitution", [0.3, 0.4, 0.7])
def test_tsuji_damping_gives_the_set_restitution(base, restitution):
    s = scenario(base, gravity=0.0, restitution=restitution, dt=1e-7)
    for v0 in (0.05, 1.0):  # Hertz + Tsuji damping: e independent of impact speed
        _, e = collide(s, v0)
        assert e == pytest.approx(restitution, rel=0.02)


def test_momentum_conserved_in_free_many_body_collision(base):
    s = scenario(base, gravity=0.0, restitution=0.5)
    rng = np.random.default_rng(3)
    # a loose 6x6 lattice of mixed radii in the middle of the box, random velocities
    g = np.stack(np.meshgrid(np.arange(6), np.arange(6)), -1).reshape(-1, 2) * 3.05e-3
    pos = g - g.mean(0) + rng.uniform(-1e-4, 1e-4, g.shape)
    radii = rng.uniform(0.8, 1.0, len(pos)) * R
    vel = rng.normal(0, 0.3, pos.shape)
    eng = Engine(s, pos, radii, velocities=vel, omega=rng.normal(0, 50, len(pos)))
    m = s.material.density * 4 / 3 * math.pi * radii**3
    inertia = 0.4 * m * radii**2

    def momenta():
        p = eng.particles()
        lin = np.array([np.sum(m * p.vx), np.sum(m * p.vy)])
        # angular momentum about the origin; positions advanced half a step to match the
        # leapfrog velocities v_{n-1/2}
        x, y = p.x - 0.5 * eng.dt * p.vx, p.y - 0.5 * eng.dt * p.vy
        ang = np.sum(m * (x * p.vy - y * p.vx) + inertia * p.omega)
        return lin, ang

    lin0, ang0 = momenta()
    ke0 = eng.kinetic_energy()
    eng.advance(3000)
    # the grains did collide (restitution 0.5 took energy away), and none is lost to a wall
    assert eng.kinetic_energy() < 0.9 * ke0
    lin1, ang1 = momenta()
    scale = np.sum(m * np.abs(vel).sum(1))
    assert np.allclose(lin1, lin0, atol=1e-12 * scale)
    # rolling friction is off in a free collision only if mu_r = 0; it acts on spins alone
    # and so changes angular momentum: check with mu_r = 0 separately
    s0 = scenario(base, gravity=0.0, restitution=0.5, rolling_friction=0.0)
    eng = Engine(s0, pos, radii, velocities=vel, omega=rng.normal(0, 50, len(pos)))
    lin0, ang0 = momenta()
    eng.advance(3000)
    lin1, ang1 = momenta()
    assert np.allclose(lin1, lin0, atol=1e-12 * scale)
    assert ang1 == pytest.approx(ang0, rel=1e-6, abs=1e-15)


def incline(s, theta_deg, grains):
    """Grains resting on the floor under gravity tilted by theta; returns (engine, along)."""
    th = math.radians(theta_deg)
    eng = grains(s)
    eng.set_gravity(s.run.gravity * math.sin(th), -s.run.gravity * math.cos(th))
    return eng


def one_grain(s):
    return Engine(s, np.array([[0.0, s.box.y_floor + R - 1e-7]]), np.array([R]))


def bonded_dimer(s):
    y = s.box.y_floor + R - 1e-7
    eng = Engine(s, np.array([[-R, y], [R, y]]), np.array([R, R]))
    assert eng.form_bonds(1e-6) == 1
    return eng


def mean_acceleration(eng, settle=2000, steps=20000):
    eng.advance(settle)
    v0 = eng.particles().vx.mean()
    eng.advance(steps)
    return (eng.particles().vx.mean() - v0) / (steps * eng.dt)


@pytest.mark.parametrize("theta_deg, mu", [(20.0, 0.5), (35.0, 0.5), (30.0, 0.2)])
def test_bonded_block_sticks_below_and_slides_above_coulomb(base, theta_deg, mu):
    # a bonded dimer lying on the floor cannot roll: it sticks when tan(theta) < mu and
    # slides with a = g (sin - mu cos) above
    s = scenario(base, wall_friction=mu, rolling_friction=0.0, restitution=0.3)
    eng = incline(s, theta_deg, bonded_dimer)
    a = mean_acceleration(eng)
    th = math.radians(theta_deg)
    g = s.run.gravity
    if math.tan(th) < mu:
        assert abs(a) < 1e-3 * g
        assert abs(eng.particles().vx).max() < 1e-3
    else:
        assert a == pytest.approx(g * (math.sin(th) - mu * math.cos(th)), rel=0.01)
    assert eng.bond_tally() == (1, 0, 0)


@pytest.mark.parametrize("theta_deg", [20.0, 40.0])
def test_sphere_rolls_at_five_sevenths_or_slips(base, theta_deg):
    # a sphere rolls without slipping when tan(theta) <= 7/2 mu (a = 5/7 g sin) and slips
    # above (a = g (sin - mu cos)); mu = 0.1 puts the limit at 19.3 deg
    mu = 0.1
    s = scenario(base, wall_friction=mu, rolling_friction=0.0, restitution=0.3)
    th = math.radians(theta_deg)
    g = s.run.gravity
    a = mean_acceleration(incline(s, theta_deg, one_grain))
    if math.tan(th) <= 3.5 * mu:
        assert a == pytest.approx(5 / 7 * g * math.sin(th), rel=0.01)
    else:
        assert a == pytest.approx(g * (math.sin(th) - mu * math.cos(th)), rel=0.01)


def test_rolling_friction_brakes_a_rolling_sphere(base):
    # rolling without slip with resistance mu_r F_n R: a = 5/7 g (sin - mu_r cos)
    mu_r = 0.05
    s = scenario(base, wall_friction=0.5, rolling_friction=mu_r, restitution=0.3)
    th = math.radians(10.0)
    a = mean_acceleration(incline(s, 10.0, one_grain))
    assert a == pytest.approx(5 / 7 * s.run.gravity * (math.sin(th) - mu_r * math.cos(th)), rel=0.02)
    # strength reduction of the rolling resistance: mu_r / k (only when the scenario asks for it)
    reduced = replace(s, strength_reduction=2.0, strength_reduction_rolling=True)
    a = mean_acceleration(incline(reduced, 10.0, one_grain))
    assert a == pytest.approx(5 / 7 * s.run.gravity * (math.sin(th) - mu_r / 2 * math.cos(th)), rel=0.02)
    # below the resistance the sphere stops and stays
    eng = incline(s, 2.0, one_grain)
    eng.advance(20000)
    assert abs(eng.particles().vx[0]) < 1e-6


def test_grain_comes_to_rest_on_the_floor_at_hertz_overlap(base):
    s = scenario(base, restitution=0.3)
    eng = Engine(s, np.array([[0.0, s.box.y_floor + R + 1e-4]]), np.array([R]))
    eng.advance(int(0.05 / eng.dt))
    p = eng.particles()
    e_star, _, m = hertz_constants(s)
    m = s.material.density * 4 / 3 * math.pi * R**3
    # static Hertz overlap against the wall: m g = 4/3 E* sqrt(R) delta^1.5
    delta = (m * s.run.gravity / (4 / 3 * e_star * math.sqrt(R))) ** (2 / 3)
    assert p.y[0] == pytest.approx(s.box.y_floor + R - delta, abs=1e-3 * delta)
    assert abs(p.vy[0]) < 1e-6


def test_determinism_same_inputs_same_arrays(base):
    rng = np.random.default_rng(5)
    y0 = base.box.y_floor
    pos = np.stack([rng.uniform(-0.02, 0.02, 60), rng.uniform(y0 + 0.002, y0 + 0.03, 60)], 1)
    keep = np.ones(60, bool)
    for a in range(60):  # drop overlapping starts
        d = np.hypot(*(pos[:a] - pos[a]).T)
        keep[a] = not np.any(d[keep[:a]] < 2.1 * R)
    pos = pos[keep]
    runs = []
    for _ in range(2):
        eng = Engine(base, pos, np.full(len(pos), R))
        eng.advance(3000)
        runs.append((eng.state(), eng.contacts()))
    (s1, c1), (s2, c2) = runs
    for k in s1:
        assert np.array_equal(s1[k], s2[k]), k
    assert np.array_equal(c1.fn, c2.fn) and np.array_equal(c1.i, c2.i)


def test_time_step_is_the_smaller_of_rayleigh_and_bond_limits(base):
    s = scenario(base, dt=0.0)
    m = s.material
    t_r = rayleigh_time_step(R, m.density, m.shear_modulus, m.poisson_ratio)
    assert t_r == pytest.approx(1.042e-5, rel=1e-3)
    # quick: bonds scaled 100x down, the Hertz limit rules
    assert automatic_time_step(s, np.array([R])) == pytest.approx(s.run.dt_safety * t_r)
    # table 2 as printed: the bond normal spring rules, sqrt(m / (k_n A))
    stiff = replace(s, bond=replace(s.bond, stiffness_scale=1.0))
    mass = m.density * 4 / 3 * math.pi * R**3
    t_b = math.sqrt(mass / (1670e9 * math.pi * 0.0008**2 * 0.4 / 0.4))
    got = automatic_time_step(stiff, np.array([R]))
    assert got < s.run.dt_safety * t_b * 1.0001
    assert Engine(stiff, np.array([[0.0, 0.0]]), np.array([R])).dt == got


@pytest.mark.parametrize("kwargs, message", [
    (dict(positions=np.zeros((3, 3)), radii=np.full(3, R)), "positions must have shape"),
    (dict(positions=np.zeros((3, 2)), radii=np.full(2, R)), "radii must have shape"),
    (dict(positions=np.zeros((1, 2)), radii=np.array([-R])), "radii must all be > 0"),
    (dict(positions=np.array([[np.nan, 0.0]]), radii=np.array([R])), "non-finite"),
    (dict(positions=np.array([[-0.0995, 0.0]]), radii=np.array([R])), "beyond a wall"),
    (dict(positions=np.zeros((1, 2)), radii=np.array([R]), fixed=np.zeros(2, bool)), "fixed must have shape"),
])
def test_construction_errors_are_clear(base, kwargs, message):
    with pytest.raises(ValueError, match=message):
        Engine(base, **kwargs)


def test_blow_up_is_reported_with_step_and_time(base):
    # a time step 50x the stable one: two overlapping grains explode
    s = scenario(base, dt=1e-4, gravity=0.0)
    eng = Engine(s, np.array([[0.0, 0.0], [2 * R - 2e-4, 0.0]]), np.array([R, R]))
    with pytest.raises(BlowUpError, match=r"blew up at step \d+ \(t = .*smaller time step"):
        eng.advance(1000)


# --- bonds --------------------------------------------------------------------------------


def bonded_pair(s, v1, w0=0.0, w1=0.0):
    """Two touching grains, bonded; grain 0 held, grain 1 moved at v1 (m/s), spins given."""
    eng = Engine(s, np.array([[0.0, 0.0], [2 * R, 0.0]]), np.array([R, R]))
    assert eng.form_bonds(1e-9) == 1
    eng.prescribe_motion([0, 1], [[0.0, 0.0], v1], [w0, w1])
    return eng


def run_until_break(eng, max_steps=100000):
    """Step until the bond breaks; returns (break record, last contact row before the break)."""
    last = None
    for _ in range(max_steps):
        eng.advance(1)
        breaks = eng.pop_bond_breaks()
        if breaks:
            return breaks[0], last
        c = eng.contacts()
        last = (float(c.fn_bond[0]), float(c.ft[0]), eng.t)
    raise AssertionError("bond never broke")


def test_bond_breaks_in_tension_at_its_normal_strength(base):
    s = scenario(base, gravity=0.0)
    v = 1e-3
    eng = bonded_pair(s, [v, 0.0])
    a = s.bond.area
    kn_a = s.bond.normal_stiffness * s.bond.stiffness_scale * a
    brk, (fn_last, _, t_last) = run_until_break(eng)
    assert brk.mode == "tension" and (brk.i, brk.j) == (0, 1)
    strength = s.effective_normal_strength * a  # N
    increment = kn_a * v * eng.dt
    assert -fn_last <= strength < -fn_last + increment * 1.000001
    # the break is at the step whose force evaluation crossed the strength
    n_cross = math.floor(strength / increment) + 1
    assert brk.t == pytest.approx(n_cross * eng.dt - eng.dt, abs=1.5 * eng.dt)
    assert brk.x == pytest.approx(R + 0.5 * (brk.t + eng.dt) * v, abs=2 * v * eng.dt)
    assert eng.bond_tally() == (0, 1, 0)
    assert len(eng.contacts()) == 0  # apart, unbonded: no longer listed


def test_bond_breaks_in_shear_at_its_shear_strength_reduced_by_k(base):
    for k in (1.0, 2.0):
        s = replace(scenario(base, gravity=0.0), strength_reduction=k)
        v = 1e-3
        eng = bonded_pair(s, [0.0, v])
        a = s.bond.area
        kt_a = s.bond.tangential_stiffness * s.bond.stiffness_scale * a
        brk, (_, ft_last, _) = run_until_break(eng)
        assert brk.mode == "shear"
        strength = s.bond.shear_strength * s.bond.strength_scale / k * a
        assert ft_last <= strength < ft_last + kt_a * v * eng.dt * 1.000001
        assert eng.bond_tally() == (0, 0, 1)


def test_bond_breaks_in_bending_at_its_normal_strength(base):
    # opposite spins: no tangential slip at the bond centre, pure bending about z
    s = scenario(base, gravity=0.0)
    w = 0.5
    eng = bonded_pair(s, [0.0, 0.0], -w, w)
    b = s.bond
    inertia = math.pi * b.radius**4 / 4
    kn_i = b.normal_stiffness * b.stiffness_scale * inertia
    last_m = 0.0
    for _ in range(100000):
        eng.advance(1)
        breaks = eng.pop_bond_breaks()
        if breaks:
            break
        last_m = abs(eng._bond_state[0, 2])
    assert breaks[0].mode == "tension"
    m_limit = s.effective_normal_strength * inertia / b.radius  # N m
    assert last_m <= m_limit < last_m + kn_i * 2 * w * eng.dt * 1.000001


def test_damped_bond_carries_a_hanging_grain_below_strength(base):
    # a grain hanging from a held grain by its bond: with bond damping the oscillation dies
    # and the bond carries the weight, stretched by m g / (k_n A), without breaking
    s = scenario(base, damping=0.5)
    eng = Engine(s, np.array([[0.0, 0.0], [0.0, -2 * R]]), np.array([R, R]))
    eng.form_bonds(1e-9)
    eng.prescribe_motion([0], [[0.0, 0.0]], [0.0])
    eng.advance(20000)
    c = eng.contacts()
    m = s.material.density * 4 / 3 * math.pi * R**3
    assert c.bonded[0] == 1 and eng.bond_tally() == (1, 0, 0)
    assert c.fn_bond[0] == pytest.approx(-m * s.run.gravity, rel=1e-3)
    b = s.bond
    stretch = m * s.run.gravity / (b.normal_stiffness * b.stiffness_scale * b.area)
    assert eng.particles().y[1] == pytest.approx(-2 * R - stretch, abs=1e-3 * stretch)


# --- plate ------------------------------------------------------------------------------


def test_plate_presses_a_grain_with_the_hertz_force_of_its_overlap(base):
    # a grain on the floor; the plate comes down onto it and stops: at rest the plate
    # force is the Hertz force of the plate overlap, and the floor carries it plus the weight
    s = scenario(base, restitution=0.3)
    y = s.box.y_floor + R
    eng = Engine(s, np.array([[0.0, y]]), np.array([R]))
    speed, duration = 0.01, 2e-3
    y0 = y + R + 5e-6
    eng.set_plate(PlateMotion(x_center=0.001, y_bottom0=y0, width=0.004, speed=speed, load_duration=duration))
    n = int(0.02 / eng.dt)
    eng.advance(n)
    xp, yp = eng.plate_position()
    assert (xp, yp) == (0.001, pytest.approx(y0 - speed * duration, abs=1e-15))
    fx, fy = eng.plate_force()
    e_star, _, _ = hertz_constants(s)
    gy = eng.particles().y[0]
    delta_plate = R - (yp - gy)
    assert delta_plate > 0
    assert fy == pytest.approx(4 / 3 * e_star * math.sqrt(R) * delta_plate**1.5, rel=1e-3)
    m = s.material.density * 4 / 3 * math.pi * R**3
    delta_floor = R - (gy - s.box.y_floor)
    assert 4 / 3 * e_star * math.sqrt(R) * delta_floor**1.5 == pytest.approx(fy + m * s.run.gravity, rel=1e-3)
    assert abs(fx) < 1e-9 * fy


def test_plate_edge_pushes_a_grain_sideways(base):
    # a grain just outside the plate's right edge, below it: the edge (a corner) pushes it
    # down and to the right, and the grain pushes the plate up and to the left
    s = scenario(base, gravity=0.0, restitution=0.3)
    eng = Engine(s, np.array([[0.003, 0.0]]), np.array([R]))
    # the corner (0.002, 0.00101) is 1.42 mm from the centre: 80 um of overlap
    eng.set_plate(PlateMotion(x_center=0.0, y_bottom0=0.00101, width=0.004, speed=0.05, load_duration=1.0))
    eng.advance(1)
    fx, fy = eng.plate_force()
    assert fx < 0 < fy
    assert fx / fy == pytest.approx(-1.0 / 1.01, rel=1e-6)  # along the corner-centre line
    eng.advance(2000)
    p = eng.particles()
    assert p.vx[0] > 0 and p.vy[0] < 0


@pytest.mark.parametrize("zeta", [0.0, 1.0])
def test_plate_on_a_compliant_frame_lags_its_crosshead_as_a_damped_oscillator(base, zeta):
    # no grain in reach: the plate (mass M) hangs on the frame spring k and dashpot c from a
    # crosshead that starts down at speed v. The lag e = y - y_c obeys M e'' + c e' + k e = 0,
    # e(0) = 0, e'(0) = v: e = (v / w) sin(w t) undamped, e = v t exp(-w t) critically damped
    s = scenario(base, gravity=0.0)
    eng = Engine(s, np.array([[0.02, 0.0]]), np.array([R]))
    k, mass, v, y0 = 5000.0, 0.0024, 0.005, 0.04
    eng.set_plate(PlateMotion(x_center=-0.02, y_bottom0=y0, width=0.01, speed=v, load_duration=1.0,
                              frame_stiffness=k, mass=mass, frame_damping=zeta))
    w = math.sqrt(k / mass)
    for t_end in (0.3 / w, 1.0 / w, 2.5 / w):
        eng.advance(int(round(t_end / eng.dt)) - eng.steps)
        t = eng.t
        lag = eng.plate_position()[1] - (y0 - v * t)
        want = v * t * math.exp(-w * t) if zeta else v / w * math.sin(w * t)
        assert lag == pytest.approx(want, abs=2e-3 * v / w)
    assert eng.plate_force() == (0.0, 0.0)


def test_plate_on_a_compliant_frame_comes_to_rest_where_spring_and_grain_balance(base):
    # a grain on the floor; the crosshead comes down 60 um past first touch and stops. At rest
    # the plate's force on the grain is what the frame spring holds, k (y_plate - y_crosshead),
    # and it is the Hertz force of the plate's overlap
    s = scenario(base, restitution=0.3)
    y = s.box.y_floor + R
    eng = Engine(s, np.array([[0.0, y]]), np.array([R]))
    k, speed, duration = 2000.0, 0.01, 6.5e-3
    y0 = y + R + 5e-6
    eng.set_plate(PlateMotion(x_center=0.001, y_bottom0=y0, width=0.004, speed=speed, load_duration=duration,
                              frame_stiffness=k, mass=0.0024, frame_damping=1.0))
    eng.advance(int(0.05 / eng.dt))
    _, yp = eng.plate_position()
    fx, fy = eng.plate_force()
    crosshead = y0 - speed * duration
    assert yp > crosshead  # the grain holds the plate above the crosshead: the spring is pressed
    assert fy == pytest.approx(k * (yp - crosshead), rel=1e-6)
    e_star, _, _ = hertz_constants(s)
    delta_plate = R - (yp - eng.particles().y[0])
    assert fy == pytest.approx(4 / 3 * e_star * math.sqrt(R) * delta_plate**1.5, rel=1e-3)
    assert 0.05 < fy < k * (y0 - crosshead)  # the grain took a real share of the travel


def test_a_plate_whose_frame_is_too_stiff_for_its_mass_blows_up_with_a_message(base):
    # omega dt = sqrt(k / M) dt >> 2: the leapfrog plate diverges, and the check names the plate
    eng = Engine(base, np.array([[0.02, 0.0]]), np.array([R]))
    eng.set_plate(PlateMotion(x_center=-0.02, y_bottom0=0.02, width=0.004, speed=0.01, load_duration=1.0,
                              frame_stiffness=1e6, mass=1e-12, frame_damping=0.0))
    with pytest.raises(BlowUpError, match="the plate.* too stiff for its mass"):
        eng.advance(2000)


def test_the_blow_up_check_holds_a_compliant_plate_to_the_grains_speed_limit(base):
    from sim.kernels import params as P
    from sim.kernels import step as ks

    eng = Engine(base, np.array([[0.0, 0.0]]), np.array([R]))
    prm = eng.parameters
    frame = np.zeros(P.N_FRAME)
    frame[[P.FRAME_K, P.FRAME_MASS]] = 1000.0, 0.0024
    limit = math.sqrt(prm[P.V_LIMIT2])
    state = (eng._pos, eng._vel, eng._omega, prm)
    frame[P.FRAME_VY] = -0.99 * limit
    assert ks.check_state(*state, frame)[0] == ks.OK
    frame[P.FRAME_VY] = -1.01 * limit
    assert tuple(ks.check_state(*state, frame)) == (ks.TOO_FAST, ks.PLATE)
    frame[P.FRAME_K] = 0.0  # a rigid frame's plate moves as prescribed: nothing to check
    assert ks.check_state(*state, frame)[0] == ks.OK


def test_a_compliant_frame_needs_a_plate_mass(base):
    eng = Engine(base, np.array([[0.0, 0.0]]), np.array([R]))
    with pytest.raises(ValueError, match="mass"):
        eng.set_plate(PlateMotion(x_center=0.0, y_bottom0=0.01, width=0.004, speed=0.01, load_duration=1.0,
                                  frame_stiffness=1000.0, mass=0.0))


# --- persistence --------------------------------------------------------------------------


def small_bonded_pile(s, n_side=8):
    """A bonded hex block of grains on the floor, bottom row fixed."""
    pos = []
    for row in range(n_side):
        for col in range(n_side):
            pos.append((-n_side * R + (2 * col + row % 2) * R, s.box.y_floor + R + row * math.sqrt(3) * R))
    pos = np.array(pos)
    fixed = pos[:, 1] < s.box.y_floor + 1.5 * R
    eng = Engine(s, pos, np.full(len(pos), R), fixed=fixed)
    eng.form_bonds(1e-5)
    return eng


@pytest.mark.parametrize("frame_stiffness", [0.0, 3000.0])
def test_state_round_trip_resumes_bit_identically(base, tmp_path, frame_stiffness):
    s = replace(base, bond=replace(base.bond, strength_scale=0.002))  # weak bonds: some break
    eng = small_bonded_pile(s)
    top = float(eng.particles().y.max()) + R
    eng.set_plate(PlateMotion(x_center=0.0, y_bottom0=top + 1e-5, width=0.006, speed=0.2, load_duration=1.0,
                              frame_stiffness=frame_stiffness, mass=0.0024, frame_damping=0.5))
    eng.advance(1500)
    path = tmp_path / "pile.npz"
    np.savez(path, **eng.state())
    with np.load(path, allow_pickle=False) as z:
        resumed = Engine.from_state(s, dict(z))
    for e in (eng, resumed):
        e.advance(700)
        e.advance(1800)
    a, b = eng.state(), resumed.state()
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert eng.t == resumed.t and eng.steps == resumed.steps
    assert eng.plate_force() == resumed.plate_force()
    ca, cb = eng.contacts(), resumed.contacts()
    assert np.array_equal(ca.fn, cb.fn) and np.array_equal(ca.bonded, cb.bonded)
    breaks = eng.pop_bond_breaks()
    assert breaks == resumed.pop_bond_breaks()
    assert len(breaks) > 0 and eng.bond_tally()[1] + eng.bond_tally()[2] == len(breaks)
    assert all(b1.t <= b2.t for b1, b2 in zip(breaks, breaks[1:]))


_ADVANCE_2_THREADS = """
import sys, numpy as np
from sim.engine import Engine
from sim.scenario import Scenario
import json
s = Scenario.from_dict(json.loads(open(sys.argv[1]).read()))
with np.load(sys.argv[2], allow_pickle=False) as z:
    eng = Engine.from_state(s, dict(z))
eng.threads = 2
eng.advance(1000)
np.savez(sys.argv[3], **eng.state())
"""


def test_threads_do_not_change_results(base, tmp_path):
    """1 thread here, 2 threads in a child process (numba fixes its thread count at import,
    and the suite runs with NUMBA_NUM_THREADS=1)."""
    import json
    import os
    import subprocess
    import sys

    s = replace(base, bond=replace(base.bond, strength_scale=0.002))
    start = small_bonded_pile(s).state()
    np.savez(tmp_path / "start.npz", **start)
    (tmp_path / "s.json").write_text(json.dumps(s.to_dict()))
    subprocess.run([sys.executable, "-c", _ADVANCE_2_THREADS, str(tmp_path / "s.json"),
                    str(tmp_path / "start.npz"), str(tmp_path / "two.npz")], check=True,
                   env={**os.environ, "NUMBA_NUM_THREADS": "2"})
    eng = Engine.from_state(s, start)
    eng.threads = 1
    eng.advance(1000)
    one = eng.state()
    with np.load(tmp_path / "two.npz", allow_pickle=False) as two:
        for k in one:
            assert np.array_equal(one[k], two[k]), k


def test_bonded_pile_settles_to_rest(base):
    eng = small_bonded_pile(base)
    eng.advance(int(0.01 / eng.dt))
    ke1 = eng.kinetic_energy()
    p1 = eng.particles()
    eng.advance(int(0.01 / eng.dt))
    p2 = eng.particles()
    assert eng.kinetic_energy() <= ke1
    assert np.abs(np.hypot(p2.vx, p2.vy)).max() < 1e-3
    assert np.abs(p2.x - p1.x).max() < 1e-6  # no drift


def test_contacts_follow_the_frame_contract(base):
    # three grains in a row: 0-1 overlapping and bonded, 1-2 bonded across a gap, 0-2 apart
    s = scenario(base, gravity=0.0)
    gap = 5e-5
    pos = np.array([[0.0, 0.0], [2 * R - 1e-6, 0.0], [4 * R - 1e-6 + gap, 0.0]])
    eng = Engine(s, pos, np.full(3, R), velocities=np.array([[0.0, 0.0], [0.0, 0.0], [1e-3, 0.0]]))
    assert eng.form_bonds(2 * gap) == 2
    eng.advance(50)
    c = eng.contacts()
    assert c.i.tolist() == [0, 1] and c.j.tolist() == [1, 2]
    assert c.bonded.tolist() == [1, 1]
    assert np.array_equal(c.fn, c.fn_contact + c.fn_bond)
    assert c.fn_contact[0] > 0 and c.fn_contact[1] == 0.0  # 1-2 do not touch
    assert c.fn_bond[1] < 0  # grain 2 pulls away: the bond is in tension
    assert np.all(c.ft >= 0)


# --- softening bonds (bond.softening > 0) --------------------------------------------------


def _pull(eng, v, steps):
    """(stretch m, bond normal force N) per step while grain 1 moves at v (fn_bond < 0 = tension)."""
    out = []
    for _ in range(steps):
        eng.advance(1)
        c = eng.contacts()
        fn = float(c.fn_bond[0]) if len(c) else 0.0
        p = eng.particles()
        out.append((float(p.x[1] - p.x[0]) - 2 * R, fn))
        if eng.pop_bond_breaks():
            break
    return np.array(out)


@pytest.mark.parametrize("softening", [0.5, 2.0])
def test_softening_bond_follows_the_bilinear_law_and_dissipates_its_area(base, softening):
    """Pulled apart at constant speed, the bond force rises to the strength, then falls linearly to
    zero at (1 + s) x the peak stretch, where the bond breaks; the work done on it is the area of
    that triangle, s/2 x larger than the brittle bond's elastic energy at the peak."""
    s = scenario(base, gravity=0.0, softening=softening)
    v = 1e-3
    eng = bonded_pair(s, [v, 0.0])
    a = s.bond.area
    kn_a = s.bond.normal_stiffness * s.bond.stiffness_scale * a
    peak = s.effective_normal_strength * a  # N
    u_peak = peak / kn_a
    curve = _pull(eng, v, 400000)
    u, f = curve[:, 0], -curve[:, 1]  # tension positive
    assert eng.bond_tally() == (0, 1, 0)
    # broke at (1 + s) u_peak, within a step's stretch
    assert u[-1] == pytest.approx((1 + softening) * u_peak, abs=2 * v * eng.dt + 1e-3 * u_peak)
    expected = np.where(u <= u_peak, kn_a * u, peak * ((1 + softening) * u_peak - u) / (softening * u_peak))
    assert np.max(np.abs(f[:-1] - expected[:-1])) < 2e-3 * peak + kn_a * v * eng.dt
    assert f.max() == pytest.approx(peak, rel=1e-3)
    work = np.trapezoid(f, u)
    assert work == pytest.approx(0.5 * peak * u_peak * (1 + softening), rel=5e-3)


def test_softened_bond_unloads_along_the_secant_and_keeps_its_damage(base):
    s = scenario(base, gravity=0.0, softening=1.0)
    v = 1e-3
    eng = bonded_pair(s, [v, 0.0])
    kn_a = s.bond.normal_stiffness * s.bond.stiffness_scale * s.bond.area
    u_peak = s.effective_normal_strength * s.bond.area / kn_a
    steps = int(round(1.5 * u_peak / (v * eng.dt)))  # halfway down the softening branch
    curve = _pull(eng, v, steps)
    u1, f1 = curve[-1, 0], -curve[-1, 1]
    assert 0 < f1 < kn_a * u1 * 0.9  # softened
    eng.prescribe_motion([0, 1], [[0.0, 0.0], [-v, 0.0]], [0.0, 0.0])  # push back half way
    back = _pull(eng, -v, steps // 3)
    u2, f2 = back[-1, 0], -back[-1, 1]
    assert f2 == pytest.approx(f1 * u2 / u1, rel=2e-3)  # on the secant through the origin
    assert eng.bond_tally() == (1, 0, 0)


def test_zero_softening_is_the_brittle_bond_bit_for_bit(base):
    """softening = 0 must leave the committed brittle model exactly as it was."""
    v = 1e-3
    runs = []
    for s in (scenario(base, gravity=0.0), scenario(base, gravity=0.0, softening=0.0)):
        eng = bonded_pair(s, [v, 0.3 * v])
        runs.append(_pull(eng, v, 200000))
    assert np.array_equal(runs[0], runs[1])
    assert runs[0][-1, 0] < 1.01 * runs[0][np.argmax(-runs[0][:, 1]), 0] + 2 * v * 1e-5  # snapped at the peak
