"""Each kernel against an independent naive O(N^2) numpy version on small random states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.engine import Engine, PlateMotion
from sim.kernels import neighbours as nb
from sim.kernels import params as P
from sim.kernels import step as ks
from sim.kernels.bond import CLEAR_MARGIN, INTACT, bond_clearly_holds, bond_damage, bond_failure
from sim.scenario import load_scenario

R = 0.0015


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("quick")


def random_state(scenario, n=40, seed=0, spread=0.3, size=0.04):
    """Grains in a loose random cluster near the left floor corner (so walls are touched),
    with random overlaps, velocities and spins."""
    rng = np.random.default_rng(seed)
    box = scenario.box
    radius = R * rng.uniform(1 - spread, 1 + spread, n)
    pos = np.empty((n, 2))
    k = 0
    while k < n:  # random sequential placement allowing overlaps up to 2% of a radius
        p = np.array([rng.uniform(box.x_min + 0.99 * R, box.x_min + size),
                      rng.uniform(box.y_floor + 0.99 * R, box.y_floor + size)])
        d = np.hypot(*(pos[:k] - p).T)
        if np.all(d > (radius[:k] + radius[k]) * 0.98):
            pos[k] = p
            k += 1
    vel = rng.normal(0, 0.05, (n, 2))
    omega = rng.normal(0, 30, n)
    return pos, radius, vel, omega


def naive_forces(pos, vel, omega, radius, prm, t, pairs_xi=None, bonds=None, plate=True):
    """All pairs i < j brute force, vectorised numpy, zero tangential history.

    Returns force (N, 2), torque (N,), rolling torque magnitude (N,), plate force on grains.
    """
    n = len(pos)
    rho_mass = prm["mass"]
    m = rho_mass
    dt = prm[P.DT]
    force = np.zeros((n, 2))
    torque = np.zeros(n)
    fn_sum = np.zeros(n)
    damp = prm[P.DAMP]

    def hm(delta, vn, vt, r_s, m_s, mu):
        sn = 2 * prm[P.E_STAR] * np.sqrt(r_s * delta)
        fn = 4 / 3 * prm[P.E_STAR] * np.sqrt(r_s) * delta**1.5 - damp * np.sqrt(sn * m_s) * vn
        st = 8 * prm[P.G_STAR] * np.sqrt(r_s * delta)
        ft = -st * (vt * dt) - damp * np.sqrt(st * m_s) * vt
        lim = mu * np.maximum(fn, 0)
        ft = np.clip(ft, -lim, lim)
        return fn, ft

    I, J = np.triu_indices(n, 1)
    d = pos[J] - pos[I]
    dist = np.hypot(d[:, 0], d[:, 1])
    delta = radius[I] + radius[J] - dist
    c = delta > 0
    I, J, d, dist, delta = I[c], J[c], d[c], dist[c], delta[c]
    nrm = d / dist[:, None]
    tan = np.stack([-nrm[:, 1], nrm[:, 0]], 1)
    ai, aj = radius[I] - delta / 2, radius[J] - delta / 2
    vrel = vel[J] - vel[I] - (omega[I] * ai + omega[J] * aj)[:, None] * tan
    vn, vt = np.sum(vrel * nrm, 1), np.sum(vrel * tan, 1)
    fn, ft = hm(delta, vn, vt, radius[I] * radius[J] / (radius[I] + radius[J]), m[I] * m[J] / (m[I] + m[J]),
                prm[P.MU])
    f = fn[:, None] * nrm + ft[:, None] * tan
    np.add.at(force, J, f)
    np.add.at(force, I, -f)
    np.add.at(torque, I, -ai * ft)
    np.add.at(torque, J, -aj * ft)
    np.add.at(fn_sum, I, np.maximum(fn, 0))
    np.add.at(fn_sum, J, np.maximum(fn, 0))
    # walls and plate: nearest points
    yb = prm[P.PLATE_Y0] - prm[P.PLATE_SPEED] * min(max(t - prm[P.PLATE_T0], 0), prm[P.PLATE_DURATION])
    moving = 0 < t - prm[P.PLATE_T0] < prm[P.PLATE_DURATION]
    walls = [(np.column_stack([np.full(n, prm[P.X_MIN]), pos[:, 1]]), 0.0),
             (np.column_stack([np.full(n, prm[P.X_MAX]), pos[:, 1]]), 0.0),
             (np.column_stack([pos[:, 0], np.full(n, prm[P.Y_FLOOR])]), 0.0)]
    if plate:
        qx = np.clip(pos[:, 0], prm[P.PLATE_X] - prm[P.PLATE_HALF_WIDTH], prm[P.PLATE_X] + prm[P.PLATE_HALF_WIDTH])
        walls.append((np.column_stack([qx, np.full(n, yb)]), -prm[P.PLATE_SPEED] if moving else 0.0))
    plate_f = np.zeros((n, 2))
    for w, (q, wvy) in enumerate(walls):
        d = pos - q
        dist = np.hypot(d[:, 0], d[:, 1])
        delta = radius - dist
        c = delta > 0
        nrm = d[c] / dist[c, None]
        tan = np.stack([-nrm[:, 1], nrm[:, 0]], 1)
        arm = radius[c] - delta[c] / 2
        vrel = vel[c] - (omega[c] * arm)[:, None] * tan - np.array([0.0, wvy])
        fn, ft = hm(delta[c], np.sum(vrel * nrm, 1), np.sum(vrel * tan, 1), radius[c], m[c], prm[P.MU_WALL])
        f = fn[:, None] * nrm + ft[:, None] * tan
        force[c] += f
        torque[c] += -arm * ft
        fn_sum[c] += np.maximum(fn, 0)
        if w == 3:
            plate_f[c] = f
    if bonds is not None:
        bi, bj = bonds[:, 0], bonds[:, 1]
        d = pos[bj] - pos[bi]
        dist = np.hypot(d[:, 0], d[:, 1])
        nrm = d / dist[:, None]
        tan = np.stack([-nrm[:, 1], nrm[:, 0]], 1)
        gap = dist - radius[bi] - radius[bj]
        ai, aj = radius[bi] + gap / 2, radius[bj] + gap / 2
        vrel = vel[bj] - vel[bi] - (omega[bi] * ai + omega[bj] * aj)[:, None] * tan
        a = prm[P.BOND_AREA]
        fn = -prm[P.BOND_KN] * a * np.sum(vrel * nrm, 1) * dt
        ft = -prm[P.BOND_KT] * a * np.sum(vrel * tan, 1) * dt
        mb = -prm[P.BOND_KN] * prm[P.BOND_INERTIA] * (omega[bj] - omega[bi]) * dt
        f = fn[:, None] * nrm + ft[:, None] * tan
        np.add.at(force, bj, f)
        np.add.at(force, bi, -f)
        np.add.at(torque, bi, -ai * ft - mb)
        np.add.at(torque, bj, -aj * ft + mb)
    force[:, 1] -= m * prm[P.GRAVITY]
    return force, torque, prm[P.MU_ROLL] * radius * fn_sum, plate_f


def kernel_step(eng, t):
    """One step through the kernels directly, on copies of the engine's arrays."""
    e = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(eng).items()}
    out = np.zeros(3, np.int64)
    ks.run_steps(1, 0, t, 1000, e["_pos"], e["_vel"], e["_omega"], e["_radius"], e["_mass"], e["_inertia"],
                 e["_fixed"], e["_pair_i"], e["_pair_j"], e["_pair_k"], e["_pair_hist"], e["_pair_slot"],
                 e["_pair_bond"], e["_lone_bonds"], e["_bond_ij"], e["_bond_status"], e["_bond_state"], e["_bond_rep"], e["_bond_slot"],
                 e["_bond_break"], e["_slot_ptr"], e["_slots"], e["_wall_xi"], e["_force"],
                 e["_torque"], e["_plate_f"], e["_ref_pos"], e["_prm"], e["_frame"], out)
    return e, out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("bonded", [False, True])
def test_step_forces_match_naive_numpy(scenario, seed, bonded):
    pos, radius, vel, omega = random_state(scenario, seed=seed)
    eng = Engine(scenario, pos, radius, velocities=vel, omega=omega)
    # a moving plate pressing on the cluster top
    top = int(np.argmax(pos[:, 1] + radius))
    eng.set_plate(PlateMotion(x_center=float(pos[top, 0]) + 0.002, y_bottom0=float(pos[top, 1] + radius[top]) - 2e-5,
                              width=0.006, speed=0.01, load_duration=1.0))
    if bonded:
        assert eng.form_bonds(1.5e-3) > 10  # generous gap: many bonds in a loose cluster
        # both kinds: bonds done with their pair and bonds beyond the neighbour list's reach
        assert eng._lone_bonds.size > 0 and np.any(eng._pair_bond >= 0)
    t = 0.3e-3  # plate moving
    e, out = kernel_step(eng, t)
    prm = dict(enumerate(eng.parameters))
    prm["mass"] = eng._mass
    f, tq, roll, plate_f = naive_forces(pos, vel, omega, radius, prm, t,
                                        bonds=eng._bond_ij if bonded else None)
    scale = np.abs(f).max()
    assert np.allclose(e["_force"], f, rtol=1e-10, atol=1e-12 * scale)
    assert np.allclose(e["_torque"], tq, rtol=1e-10, atol=1e-12 * np.abs(tq).max())
    assert np.allclose(e["_plate_f"], plate_f, rtol=1e-10, atol=1e-12 * scale)
    assert np.abs(plate_f).max() > 0  # the plate does touch
    # the leapfrog update with the rolling brake
    dt = eng.dt
    v1 = vel + dt * f / eng._mass[:, None]
    w = omega + dt * tq / eng._inertia
    brake = dt * roll / eng._inertia
    w1 = np.where(np.abs(w) > brake, w - np.sign(w) * brake, 0.0)
    assert np.allclose(e["_vel"], v1, rtol=1e-12, atol=1e-15)
    assert np.allclose(e["_omega"], w1, rtol=1e-10, atol=1e-12)
    assert np.allclose(e["_pos"], pos + dt * v1, rtol=0, atol=1e-18)


def test_broken_bonds_add_nothing_to_the_step(scenario):
    # a broken bond's gather slots hold -0.0: the step equals the naive forces of the intact
    # bonds alone (one of them paired with a contact, one lone)
    pos, radius, vel, omega = random_state(scenario, seed=1)
    eng = Engine(scenario, pos, radius, velocities=vel, omega=omega)
    eng.form_bonds(1.5e-3)
    broken = np.array([eng._pair_bond[eng._pair_bond >= 0][0], eng._lone_bonds[0]])
    status = eng._bond_status.copy()
    status[broken] = 1
    eng._set_bonds(eng._bond_ij, status, eng._bond_state, eng._bond_rep, eng._bond_break)
    assert broken[0] not in eng._pair_bond and broken[1] not in eng._lone_bonds
    t = 0.3e-3
    e, _ = kernel_step(eng, t)
    prm = dict(enumerate(eng.parameters))
    prm["mass"] = eng._mass
    f, tq, _, _ = naive_forces(pos, vel, omega, radius, prm, t, bonds=eng._bond_ij[status == 0], plate=False)
    assert np.allclose(e["_force"], f, rtol=1e-10, atol=1e-12 * np.abs(f).max())
    assert np.allclose(e["_torque"], tq, rtol=1e-10, atol=1e-12 * np.abs(tq).max())


def test_slot_index_gives_each_grain_its_pairs_then_its_bonds_in_partner_order():
    pi = np.array([0, 0, 1, 2], np.int32)
    pj = np.array([1, 3, 2, 3], np.int32)
    bi = np.array([0, 1], np.int32)
    bj = np.array([2, 3], np.int32)
    gptr, gcodes = nb.gather_index(4, pi, pj)
    bptr, bcodes = nb.gather_index(4, bi, bj)
    slot_ptr, pair_slot, bond_slot = nb.slot_index(gptr, gcodes, bptr, bcodes, 4, 2)
    owner = np.repeat(np.arange(4), np.diff(slot_ptr))
    # what each slot holds, read back: ("p" or "b", index, partner)
    held = {}
    for p in range(4):
        held[pair_slot[p, 0]] = ("p", p, int(pj[p]))
        held[pair_slot[p, 1]] = ("p", p, int(pi[p]))
        assert owner[pair_slot[p, 0]] == pi[p] and owner[pair_slot[p, 1]] == pj[p]
    for b in range(2):
        held[bond_slot[b, 0]] = ("b", b, int(bj[b]))
        held[bond_slot[b, 1]] = ("b", b, int(bi[b]))
        assert owner[bond_slot[b, 0]] == bi[b] and owner[bond_slot[b, 1]] == bj[b]
    assert sorted(held) == list(range(int(slot_ptr[-1])))  # every slot used once
    rows = [[held[q] for q in range(slot_ptr[k], slot_ptr[k + 1])] for k in range(4)]
    assert rows == [[("p", 0, 1), ("p", 1, 3), ("b", 0, 2)],
                    [("p", 0, 0), ("p", 2, 2), ("b", 1, 3)],
                    [("p", 2, 1), ("p", 3, 3), ("b", 0, 0)],
                    [("p", 1, 0), ("p", 3, 2), ("b", 1, 1)]]


def test_pair_bonds_matches_each_intact_bond_to_its_pair_or_calls_it_lone(scenario):
    pos, radius, _, _ = random_state(scenario, n=200, seed=5, spread=0.4, size=0.1)
    ptr, pi, pj = nb.build_pairs(pos, radius, 3e-4)
    _, bi, bj = nb.build_pairs(pos, radius, 1e-3)  # a wider reach: some bonds are not pairs
    bond_ij = np.stack([bi, bj], axis=1)
    status = (np.arange(len(bi)) % 7 == 3).astype(np.int8)  # a few broken
    pair_bond, lone = nb.pair_bonds(ptr, pj, bond_ij, status)
    where = {(int(a), int(b)): p for p, (a, b) in enumerate(zip(pi, pj))}
    expect_pair = np.full(len(pi), -1)
    expect_lone = []
    for b, (i, j) in enumerate(bond_ij.tolist()):
        if status[b]:
            continue
        if (i, j) in where:
            expect_pair[where[(i, j)]] = b
        else:
            expect_lone.append(b)
    assert pair_bond.tolist() == expect_pair.tolist()
    assert lone.tolist() == expect_lone
    assert len(expect_lone) > 0 and np.any(expect_pair >= 0)


def test_bond_clearly_holds_only_when_the_exact_check_says_intact():
    # around the strength (ratios 1 +- 1e-6 .. 1e-15), far below, in compression with bending
    # (cancellation) and NaN: whenever the division-free check says "holds", the exact
    # criteria say intact with the damage unchanged
    rng = np.random.default_rng(3)
    area, inertia, radius, sigma_c, tau_c = 1.3e-7, 2.1e-15, 2.0e-4, 2.7e5, 1.9e5
    inv_area, r_over_i = 1.0 / area, radius / inertia
    near = 1.0 + rng.choice([-1, 1], 4000) * 10.0 ** rng.uniform(-15, -6, 4000)
    cases = []
    for k, r in enumerate(near):
        which = k % 4
        if which == 0:  # tension at the strength
            cases.append((-r * sigma_c * area, 0.0, 0.0))
        elif which == 1:  # shear at the strength
            cases.append((0.0, r * tau_c * area * rng.choice([-1, 1]), 0.0))
        elif which == 2:  # strong compression against bending: sigma is a difference
            fn = 1e6 * sigma_c * area
            mb = (r * sigma_c + fn / area) * inertia / radius
            cases.append((fn, 0.0, mb))
        else:  # far below
            cases.append((-0.3 * r * sigma_c * area, 0.2 * tau_c * area, 0.1 * sigma_c * inertia / radius))
    cases.append((float("nan"), 0.0, 0.0))
    held = 0
    for fn, ft, mb in cases:
        if bond_clearly_holds(fn, ft, mb, inv_area, r_over_i, sigma_c, tau_c):
            held += 1
            assert bond_failure(fn, ft, mb, area, inertia, radius, sigma_c, tau_c) == INTACT
            for softening in (0.0, 2.0):
                assert bond_damage(fn, ft, mb, area, inertia, radius, sigma_c, tau_c, softening, 0.25) \
                    == (INTACT, 0.25 if softening else 0.0)
    assert 1000 < held < len(cases)  # it does say "holds" for most sound bonds, not for all
    assert CLEAR_MARGIN < 1e-6


def test_neighbour_list_matches_brute_force(scenario):
    pos, radius, _, _ = random_state(scenario, n=200, seed=4, spread=0.4, size=0.1)
    skin = 3e-4
    ptr, pi, pj = nb.build_pairs(pos, radius, skin)
    I, J = np.triu_indices(len(pos), 1)
    close = np.hypot(*(pos[J] - pos[I]).T) < radius[I] + radius[J] + skin
    assert list(zip(pi.tolist(), pj.tolist())) == list(zip(I[close].tolist(), J[close].tolist()))
    assert np.array_equal(ptr, np.concatenate([[0], np.cumsum(np.bincount(pi, minlength=len(pos)))]))


def test_gather_index_lists_each_pair_for_both_partners_in_partner_order():
    pi = np.array([0, 0, 1, 2], np.int32)
    pj = np.array([1, 3, 2, 3], np.int32)
    gptr, codes = nb.gather_index(4, pi, pj)
    rows = [codes[gptr[k]:gptr[k + 1]].tolist() for k in range(4)]
    assert rows == [[0, 2], [1, 4], [5, 6], [3, 7]]  # 2p: k is i, 2p+1: k is j


def test_carry_pair_arrays_keeps_history_of_surviving_pairs():
    old_ptr = np.array([0, 2, 3, 3], np.int64)
    old_j = np.array([1, 2, 2], np.int32)
    old = np.array([[1.0], [2.0], [3.0]])
    new_ptr = np.array([0, 1, 3, 3], np.int64)
    new_j = np.array([2, 0, 2], np.int32)  # (0,2) survives, (1,0) is new (never in a real list), (1,2) survives
    new = np.full((3, 1), np.nan)
    nb.carry_pair_arrays(old_ptr, old_j, old, new_ptr, new_j, new)
    assert new.ravel().tolist() == [2.0, 0.0, 3.0]


@pytest.mark.parametrize("fn, ft, mb, expected", [
    (0.0, 0.0, 0.0, 0),
    (-0.99e-3, 0.0, 0.0, 0),  # sigma just below 1 (area 1e-3, strengths 1)
    (-1.01e-3, 0.0, 0.0, 1),
    (0.0, 1.01e-3, 0.0, 2),
    (-0.6e-3, 0.0, 0.5e-3 * 0.25e-3 / 1e-3 * 1.01, 1),  # tension + bending together
    (-1.1e-3, 1.3e-3, 0.0, 2),  # both exceeded: the larger ratio names the mode
])
def test_bond_failure_criteria(fn, ft, mb, expected):
    # area 1e-3 m^2, inertia 0.25e-3 m^4 ... radius 1 m: sigma = -fn/A + |mb| R / I
    assert bond_failure(fn, ft, mb, 1e-3, 0.25e-3, 1.0, 1.0, 1.0) == expected


def test_many_steps_match_naive_integration(scenario):
    # 50 steps of the kernels against 50 steps of the naive version (history carried by
    # recomputing from the kernels' own xi is not possible naively, so use frictionless
    # grains, where the tangential history has no effect)
    from dataclasses import replace
    s = replace(scenario, material=replace(scenario.material, friction=0.0, wall_friction=0.0))
    pos, radius, vel, omega = random_state(s, n=25, seed=7)
    eng = Engine(s, pos, radius, velocities=vel, omega=omega)
    prm = dict(enumerate(eng.parameters))
    prm["mass"] = eng._mass
    dt = eng.dt
    x, v, w = pos.copy(), vel.copy(), omega.copy()
    for k in range(50):
        f, tq, roll, _ = naive_forces(x, v, w, radius, prm, k * dt, plate=False)
        v = v + dt * f / eng._mass[:, None]
        wt = w + dt * tq / eng._inertia
        brake = dt * roll / eng._inertia
        w = np.where(np.abs(wt) > brake, wt - np.sign(wt) * brake, 0.0)
        x = x + dt * v
    eng.advance(50)
    p = eng.particles()
    assert np.allclose(np.column_stack([p.x, p.y]), x, rtol=0, atol=1e-15)
    assert np.allclose(np.column_stack([p.vx, p.vy]), v, rtol=1e-9, atol=1e-12)
    assert math.isfinite(eng.kinetic_energy())


def test_kernels_run_as_plain_python_with_jit_disabled():
    # the kernels are plain Python under NUMBA_DISABLE_JIT=1 (debuggable, coverage-able):
    # one naive comparison in a child process proves they give the same forces there
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__,
         "-k", "test_step_forces_match_naive_numpy and True-0"],
        env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "1 passed" in proc.stdout
