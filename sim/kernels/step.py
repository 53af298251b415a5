"""One DEM time step, and many of them: the two parallel passes and the step loop.

Integration is the central-difference (leapfrog) scheme of PFC: at step n the forces are
evaluated from the positions ``x_n`` and the velocities ``v_{n-1/2}`` (pass 1: every contact
pair and every bond, in parallel, each writing only its own slots; pass 2: every particle, in
parallel, summing its pairs' and bonds' forces in a fixed order, adding walls, plate and
gravity), then ``v_{n+1/2} = v_{n-1/2} + dt F / m`` and ``x_{n+1} = x_n + dt v_{n+1/2}``.
No pass writes anything another thread reads, so results do not depend on the thread count.

Rolling friction (EDEM type A, torque ``-mu_r F_n R omega_hat`` per contact) is applied as a
resistance that brakes the spin towards zero but never reverses it within a step: the torque
``mu_r R sum(F_n)`` acting on ``|omega|`` is what makes it resist rather than drive.

Fixed grains keep their velocity and spin whatever the forces (kinematic grains; the boundary
layer is the case of zero velocity). They still exert contact forces.

Per-pair arrays (parallel to the neighbour list): ``pair_hist (P, 4)`` = tangential history xi
(m), compressive contact normal force ``max(F_n, 0)`` (N), contact tangential force (N), touching flag (1.0 when the
overlap was >= 0); ``pair_k (P, 2)`` = R* (m) and m* (kg); ``pair_bond (P,)`` int32 = the
bond joining the pair's grains or -1 (a bond is computed with its pair, from one centre
distance; ``lone_bonds`` are the intact bonds stretched beyond the list).
Per-bond arrays: ``bond_ij (B, 2)`` int32, ``bond_status (B,)`` int8 (0 intact, 1 broken in
tension, 2 in shear), ``bond_state (B, 4)`` = elastic normal force (N, + compression),
tangential force (N), bending moment (N m) and damage (0-1, :func:`~sim.kernels.bond.bond_damage`); ``bond_rep (B, 2)`` = normal and tangential force
transmitted (elastic + damping), ``bond_break (B, 3)`` = time (s), x, y (m) of the break.
Gather slots (:func:`~sim.kernels.neighbours.slot_index`): ``slots (S, 4)`` = force on the
grain (x, y, N), torque on it (N m), compressive contact normal force (N; 0 for a bond); grain
k's are ``slot_ptr[k]:slot_ptr[k+1]``, its pairs then its bonds in partner order, and
``pair_slot (P, 2)``, ``bond_slot (B, 2)`` say where pass 1 writes the i and j shares.
Per-particle outputs: ``force (N, 2)``, ``torque (N,)``,
``plate_f (N, 2)`` the force of the plate on the grain. Wall history ``wall_xi (N, 4)``:
left, right, floor, plate.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import params as P
from ._jit import jit, jit_inline, jit_parallel, jit_serial, serial_copy
from .bond import INTACT, bond_clearly_holds, bond_damage, bond_damping, bond_update
from .contact import hertz_mindlin, wall_contact

#: status codes of :func:`run_steps`
OK = 0
REBUILD = 1
NAN = 2
ESCAPED = 3
TOO_FAST = 4


@jit
def crosshead_bottom(prm, t):
    """The prescribed plate motion at time t: y of the bottom, m, and vertical velocity, m/s.

    Down at ``PLATE_SPEED`` for ``PLATE_DURATION`` from ``PLATE_T0``, at rest before and after.
    """
    s = t - prm[P.PLATE_T0]
    if s <= 0.0:
        return prm[P.PLATE_Y0], 0.0
    if s >= prm[P.PLATE_DURATION]:
        return prm[P.PLATE_Y0] - prm[P.PLATE_SPEED] * prm[P.PLATE_DURATION], 0.0
    return prm[P.PLATE_Y0] - prm[P.PLATE_SPEED] * s, -prm[P.PLATE_SPEED]


@jit
def plate_bottom(prm, frame, t):
    """y of the plate's bottom at time t, m, and its vertical velocity, m/s: the prescribed
    motion on a rigid frame, the plate's own state on a compliant one."""
    if frame[P.FRAME_K] > 0.0:
        return frame[P.FRAME_Y], frame[P.FRAME_VY]
    return crosshead_bottom(prm, t)


@jit
def frame_step(t, plate_f, prm, frame):
    """Advance a plate on a compliant loading frame one step, after pass 2 at time ``t``.

    The plate (mass M) feels the soil's push (minus the sum of ``plate_f``, the plate's force
    on each grain) and the frame: a spring k and dashpot c to the prescribed motion
    ``(y_c, v_c)``, M a = F_soil - k (y - y_c) - c (v - v_c). It is stepped as the grains are
    (leapfrog: force from y_n and v_{n-1/2}). Its weight is carried by the frame. Summed in
    grain order on one thread, so the result does not depend on the thread count.
    """
    f = 0.0
    for k in range(plate_f.shape[0]):
        f -= plate_f[k, 1]
    yc, vc = crosshead_bottom(prm, t)
    y = frame[P.FRAME_Y]
    v = frame[P.FRAME_VY]
    f -= frame[P.FRAME_K] * (y - yc) + frame[P.FRAME_C] * (v - vc)
    v += prm[P.DT] * f / frame[P.FRAME_MASS]
    frame[P.FRAME_VY] = v
    frame[P.FRAME_Y] = y + prm[P.DT] * v


@jit_inline
def _put_slots(slots, si, sj, fx, fy, tq_i, tq_j, fn):
    """One pair's or bond's share of the gather: ``(fx, fy)`` is the force on j (i gets its
    negative), torques on i and j, and the compressive contact normal force (0 for a bond)."""
    si = np.uint64(si)
    sj = np.uint64(sj)
    slots[si, 0] = -fx
    slots[si, 1] = -fy
    slots[si, 2] = tq_i
    slots[si, 3] = fn
    slots[sj, 0] = fx
    slots[sj, 1] = fy
    slots[sj, 2] = tq_j
    slots[sj, 3] = fn


@jit_inline
def _separation(i, j, pos):
    """``(d, nx, ny)``: the distance from grain i to grain j (m) and the unit vector along it
    (NaN when the centres coincide)."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    d = math.sqrt(dx * dx + dy * dy)
    return d, dx / d, dy / d


@jit_inline
def _pair_force(p, i, j, d, nx, ny, vel, omega, radius, pair_k, pair_hist, pair_slot, slots, prm):
    """The contact of pair p = (i, j), centres d apart along the unit vector ``(nx, ny)``."""
    delta = radius[i] + radius[j] - d
    if delta < 0.0 or d == 0.0:
        pair_hist[p, 0] = 0.0
        pair_hist[p, 1] = 0.0
        pair_hist[p, 2] = 0.0
        pair_hist[p, 3] = 0.0
        _put_slots(slots, pair_slot[p, 0], pair_slot[p, 1], 0.0, 0.0, 0.0, 0.0, 0.0)
        return
    tx = -ny
    ty = nx
    # contact point in the middle of the overlap: the arms add up to d, so a rigidly
    # co-rotating pair has no relative tangential velocity and angular momentum is conserved
    arm_i = radius[i] - 0.5 * delta
    arm_j = radius[j] - 0.5 * delta
    spin = omega[i] * arm_i + omega[j] * arm_j
    rvx = vel[j, 0] - vel[i, 0] - spin * tx
    rvy = vel[j, 1] - vel[i, 1] - spin * ty
    vn = rvx * nx + rvy * ny
    vt = rvx * tx + rvy * ty
    fn, ft, xi = hertz_mindlin(delta, vn, vt, pair_hist[p, 0], pair_k[p, 0], pair_k[p, 1], prm[P.E_STAR],
                               prm[P.G_STAR], prm[P.DAMP], prm[P.MU], prm[P.DT])
    fn_c = max(fn, 0.0)
    pair_hist[p, 0] = xi
    pair_hist[p, 1] = fn_c
    pair_hist[p, 2] = ft
    pair_hist[p, 3] = 1.0
    _put_slots(slots, pair_slot[p, 0], pair_slot[p, 1], fn * nx + ft * tx, fn * ny + ft * ty,
               -arm_i * ft, -arm_j * ft, fn_c)


@jit_inline
def _bond_force(b, i, j, d, nx, ny, t, pos, vel, omega, radius, mass, inertia, bond_status,
                bond_state, bond_rep, bond_slot, bond_break, slots, inv_area, r_over_i, prm):
    """The intact bond b between grains i and j, centres d apart along ``(nx, ny)``."""
    tx = -ny
    ty = nx
    gap = d - radius[i] - radius[j]
    arm_i = radius[i] + 0.5 * gap  # the bond's centre, midway across the gap
    arm_j = radius[j] + 0.5 * gap
    spin = omega[i] * arm_i + omega[j] * arm_j
    rvx = vel[j, 0] - vel[i, 0] - spin * tx
    rvy = vel[j, 1] - vel[i, 1] - spin * ty
    vn = rvx * nx + rvy * ny
    vt = rvx * tx + rvy * ty
    dw = omega[j] - omega[i]
    area = prm[P.BOND_AREA]
    kn_a = prm[P.BOND_KN] * area
    kt_a = prm[P.BOND_KT] * area
    kn_i = prm[P.BOND_KN] * prm[P.BOND_INERTIA]
    fn, ft, mb = bond_update(bond_state[b, 0], bond_state[b, 1], bond_state[b, 2], vn, vt, dw,
                             kn_a, kt_a, kn_i, prm[P.DT])
    if bond_clearly_holds(fn, ft, mb, inv_area, r_over_i, prm[P.BOND_SIGMA], prm[P.BOND_TAU]):
        # what bond_damage answers below the strength: brittle bonds carry no damage
        mode, damage = INTACT, (bond_state[b, 3] if prm[P.BOND_SOFTENING] > 0.0 else 0.0)
    else:
        mode, damage = bond_damage(fn, ft, mb, area, prm[P.BOND_INERTIA], prm[P.BOND_RADIUS],
                                   prm[P.BOND_SIGMA], prm[P.BOND_TAU], prm[P.BOND_SOFTENING],
                                   bond_state[b, 3])
    if mode != INTACT:
        bond_status[b] = mode
        bond_break[b, 0] = t
        bond_break[b, 1] = pos[i, 0] + arm_i * nx
        bond_break[b, 2] = pos[i, 1] + arm_i * ny
        for c in range(3):
            bond_state[b, c] = 0.0
        bond_state[b, 3] = 1.0
        bond_rep[b, 0] = 0.0
        bond_rep[b, 1] = 0.0
        # from now on the bond's slots hold -0.0, which adds nothing to any sum (x + -0.0 is x
        # for every x, -0.0 included): the same sums as leaving the broken bond out
        for c in range(4):
            slots[bond_slot[b, 0], c] = -0.0
            slots[bond_slot[b, 1], c] = -0.0
        return
    bond_state[b, 0] = fn
    bond_state[b, 1] = ft
    bond_state[b, 2] = mb
    bond_state[b, 3] = damage
    zeta = prm[P.BOND_ZETA]
    if zeta != 0.0:  # undamped bonds (the paper's) skip the two divisions of m* and I*
        m_star = mass[i] * mass[j] / (mass[i] + mass[j])
        i_star = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
        dfn, dft, dmb = bond_damping(vn, vt, dw, m_star, i_star, kn_a, kt_a, kn_i, zeta)
    else:
        dfn, dft, dmb = 0.0, 0.0, 0.0
    keep = 1.0 - damage  # a softened bond transmits (1 - D) of its elastic and damping forces
    fn = keep * (fn + dfn)
    ft = keep * (ft + dft)
    mb = keep * (mb + dmb)
    bond_rep[b, 0] = fn
    bond_rep[b, 1] = ft
    _put_slots(slots, bond_slot[b, 0], bond_slot[b, 1], fn * nx + ft * tx, fn * ny + ft * ty,
               -arm_i * ft - mb, -arm_j * ft + mb, 0.0)


@jit_parallel
def pair_bond_pass(t, pos, vel, omega, radius, mass, inertia, pair_i, pair_j, pair_k, pair_hist,
                   pair_slot, pair_bond, lone_bonds, bond_ij, bond_status, bond_state, bond_rep,
                   bond_slot, bond_break, slots, prm):
    """Pass 1 at time ``t`` (s): every pair's contact force and every intact bond's force,
    each written to its two gather slots (:func:`sim.kernels.neighbours.slot_index`).

    A bond whose pair is in the neighbour list (``pair_bond[p]``, -1 for none) is done with
    its pair, from the same centre distance; the others (``lone_bonds``, stretched beyond
    the list's reach) on their own. ``pair_k (P, 2)`` holds each pair's constants R* and m*
    (:func:`pair_constants`). Updates the histories in place and may break bonds (see
    :mod:`sim.kernels.bond`).
    """
    n_p = pair_i.shape[0]
    n_l = lone_bonds.shape[0]
    # reciprocals for the bonds' division-free strength check (bond_clearly_holds)
    inv_area = 1.0 / prm[P.BOND_AREA]
    r_over_i = prm[P.BOND_RADIUS] / prm[P.BOND_INERTIA]
    # grain, bond and slot numbers as unsigned integers: indexing with them needs no check
    # for Python's negative indices, a dozen instructions an access on this hot path
    for k in numba.prange(n_p + n_l):
        if k < n_p:
            i = np.uint64(pair_i[k])
            j = np.uint64(pair_j[k])
            b = pair_bond[k]
            d, nx, ny = _separation(i, j, pos)
            _pair_force(k, i, j, d, nx, ny, vel, omega, radius, pair_k, pair_hist, pair_slot,
                        slots, prm)
        else:
            b = lone_bonds[k - n_p]
            i = np.uint64(bond_ij[b, 0])
            j = np.uint64(bond_ij[b, 1])
            d, nx, ny = _separation(i, j, pos)
        if b >= 0 and bond_status[b] == INTACT:
            _bond_force(np.uint64(b), i, j, d, nx, ny, t, pos, vel, omega, radius, mass, inertia,
                        bond_status, bond_state, bond_rep, bond_slot, bond_break, slots, inv_area,
                        r_over_i, prm)


@jit
def pair_constants(pair_i, pair_j, radius, mass):
    """``(P, 2)``: each pair's effective radius R* and mass m* (m, kg), fixed while the
    neighbour list lives, so the step does not divide for them (same expressions, same bits)."""
    k = np.empty((pair_i.shape[0], 2))
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        k[p, 0] = radius[i] * radius[j] / (radius[i] + radius[j])
        k[p, 1] = mass[i] * mass[j] / (mass[i] + mass[j])
    return k


@jit_inline
def _gather_one(k, pos, vel, omega, radius, mass, slot_ptr, slots, wall_xi, force, torque,
                plate_f, plate_y, plate_vy, prm):
    """Total force and torque on grain k (stored, and returned with the rolling-resistance
    torque: ``(fx, fy, torque, roll)``, N and N m); the plate's bottom is at ``plate_y`` (m),
    moving at ``plate_vy`` (m/s)."""
    fx = 0.0
    fy = 0.0
    tq = 0.0
    fn_sum = 0.0
    # k's pairs in partner order, then its bonds in partner order (sim.kernels.neighbours.slot_index)
    for e in range(np.uint64(slot_ptr[k]), np.uint64(slot_ptr[k + 1])):  # unsigned: see pass 1
        fx += slots[e, 0]
        fy += slots[e, 1]
        tq += slots[e, 2]
        fn_sum += slots[e, 3]
    x = pos[k, 0]
    y = pos[k, 1]
    vx = vel[k, 0]
    vy = vel[k, 1]
    w = omega[k]
    r = radius[k]
    m = mass[k]
    es = prm[P.E_STAR]
    gs = prm[P.G_STAR]
    damp = prm[P.DAMP]
    muw = prm[P.MU_WALL]
    dt = prm[P.DT]
    # left, right, floor: nearest wall point straight across
    cfx, cfy, ctq, cfn, xi0 = wall_contact(x, y, vx, vy, w, r, m, prm[P.X_MIN], y, 0.0, 0.0,
                                                     wall_xi[k, 0], es, gs, damp, muw, dt)
    wall_xi[k, 0] = xi0
    fx += cfx
    fy += cfy
    tq += ctq
    fn_sum += cfn
    cfx, cfy, ctq, cfn, xi1 = wall_contact(x, y, vx, vy, w, r, m, prm[P.X_MAX], y, 0.0, 0.0,
                                                     wall_xi[k, 1], es, gs, damp, muw, dt)
    wall_xi[k, 1] = xi1
    fx += cfx
    fy += cfy
    tq += ctq
    fn_sum += cfn
    cfx, cfy, ctq, cfn, xi2 = wall_contact(x, y, vx, vy, w, r, m, x, prm[P.Y_FLOOR], 0.0, 0.0,
                                                     wall_xi[k, 2], es, gs, damp, muw, dt)
    wall_xi[k, 2] = xi2
    fx += cfx
    fy += cfy
    tq += ctq
    fn_sum += cfn
    pfx = 0.0
    pfy = 0.0
    if prm[P.PLATE_ON] != 0.0:
        xa = prm[P.PLATE_X] - prm[P.PLATE_HALF_WIDTH]
        xb = prm[P.PLATE_X] + prm[P.PLATE_HALF_WIDTH]
        qx = min(max(x, xa), xb)  # nearest point of the plate segment
        pfx, pfy, ctq, cfn, xi3 = wall_contact(x, y, vx, vy, w, r, m, qx, plate_y, 0.0, plate_vy,
                                                         wall_xi[k, 3], es, gs, damp, muw, dt)
        wall_xi[k, 3] = xi3
        fx += pfx
        fy += pfy
        tq += ctq
        fn_sum += cfn
    plate_f[k, 0] = pfx
    plate_f[k, 1] = pfy
    fx += m * prm[P.GRAVITY_X]
    fy -= m * prm[P.GRAVITY]
    force[k, 0] = fx
    force[k, 1] = fy
    torque[k] = tq
    return fx, fy, tq, prm[P.MU_ROLL] * r * fn_sum


@jit_parallel
def particle_pass(t, pos, vel, omega, radius, mass, inertia, fixed, slot_ptr, slots, wall_xi, force,
                  torque, plate_f, ref_pos, prm, frame):
    """Pass 2: gather forces on every grain at time ``t``, then advance it one step.

    Returns how many grains have moved more than the rebuild distance since ``ref_pos``.
    """
    n = pos.shape[0]
    dt = prm[P.DT]
    lim2 = prm[P.REBUILD_DISP2]
    moved = 0
    plate_y, plate_vy = plate_bottom(prm, frame, t)
    for k in numba.prange(n):
        fx, fy, tq, roll = _gather_one(k, pos, vel, omega, radius, mass, slot_ptr, slots, wall_xi,
                                       force, torque, plate_f, plate_y, plate_vy, prm)
        if not fixed[k]:
            vel[k, 0] += dt * fx / mass[k]
            vel[k, 1] += dt * fy / mass[k]
            w = omega[k] + dt * tq / inertia[k]
            brake = dt * roll / inertia[k]
            if w > brake:
                w -= brake
            elif w < -brake:
                w += brake
            else:
                w = 0.0
            omega[k] = w
        pos[k, 0] += dt * vel[k, 0]
        pos[k, 1] += dt * vel[k, 1]
        dx = pos[k, 0] - ref_pos[k, 0]
        dy = pos[k, 1] - ref_pos[k, 1]
        if dx * dx + dy * dy > lim2:
            moved += 1
    return moved


#: the culprit :func:`check_state` names when it is the plate on a compliant frame, not a grain
PLATE = -2


@jit
def check_state(pos, vel, omega, prm, frame):
    """Blow-up check: ``(status, particle)``; status OK, NAN, ESCAPED or TOO_FAST, particle
    :data:`PLATE` for a plate on a compliant frame (held to the grains' speed limit)."""
    if frame[P.FRAME_K] > 0.0:
        if not (math.isfinite(frame[P.FRAME_Y]) and math.isfinite(frame[P.FRAME_VY])):
            return NAN, PLATE
        if frame[P.FRAME_VY] * frame[P.FRAME_VY] > prm[P.V_LIMIT2]:
            return TOO_FAST, PLATE
    margin = prm[P.ESCAPE_MARGIN]
    for k in range(pos.shape[0]):
        x = pos[k, 0]
        y = pos[k, 1]
        v2 = vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(v2) and math.isfinite(omega[k])):
            return NAN, k
        if x < prm[P.X_MIN] - margin or x > prm[P.X_MAX] + margin or y < prm[P.Y_FLOOR] - margin \
                or y > prm[P.Y_CEILING]:
            return ESCAPED, k
        if v2 > prm[P.V_LIMIT2]:
            return TOO_FAST, k
    return OK, -1


@jit
def run_steps(n_steps, step0, t_origin, check_every, pos, vel, omega, radius, mass, inertia, fixed,
              pair_i, pair_j, pair_k, pair_hist, pair_slot, pair_bond, lone_bonds, bond_ij,
              bond_status, bond_state, bond_rep, bond_slot, bond_break, slot_ptr, slots, wall_xi,
              force, torque, plate_f, ref_pos, prm, frame, out):
    """Take up to ``n_steps`` steps from global step ``step0`` (time ``t_origin + step dt``).

    Stops early after a step that needs a neighbour-list rebuild (status REBUILD) or when the
    blow-up check (every ``check_every`` global steps and after the last step) fails.
    Writes ``out = [steps taken, status, particle]`` (int64).
    """
    dt = prm[P.DT]
    status = OK
    culprit = -1
    s = 0
    while s < n_steps:
        t = t_origin + (step0 + s) * dt
        pair_bond_pass(t, pos, vel, omega, radius, mass, inertia, pair_i, pair_j, pair_k, pair_hist,
                       pair_slot, pair_bond, lone_bonds, bond_ij, bond_status, bond_state, bond_rep,
                       bond_slot, bond_break, slots, prm)
        moved = particle_pass(t, pos, vel, omega, radius, mass, inertia, fixed, slot_ptr, slots,
                              wall_xi, force, torque, plate_f, ref_pos, prm, frame)
        if prm[P.PLATE_ON] != 0.0 and frame[P.FRAME_K] > 0.0:
            frame_step(t, plate_f, prm, frame)
        s += 1
        if (step0 + s) % check_every == 0 or s == n_steps or moved > 0:
            status, culprit = check_state(pos, vel, omega, prm, frame)
            if status != OK:
                break
        if moved > 0:
            status = REBUILD
            break
    out[0] = s
    out[1] = status
    out[2] = culprit



# The same passes and step loop compiled serially: one thread without the threading layer's
# pool (whichever layer is installed, a 1-thread step pays no region start or wake-up).
pair_bond_pass_serial = jit_serial(serial_copy(pair_bond_pass, "pair_bond_pass_serial"))
particle_pass_serial = jit_serial(serial_copy(particle_pass, "particle_pass_serial"))
run_steps_serial = jit_serial(serial_copy(run_steps, "run_steps_serial", pair_bond_pass=pair_bond_pass_serial,
                                          particle_pass=particle_pass_serial))
