"""Hertz-Mindlin (no-slip) contact with Tsuji damping, Coulomb limit and tangential history.

Conventions (one contact seen from its second body, "j"): ``n`` is the unit normal from the
first body to j, ``t = (-n_y, n_x)`` the in-plane tangent; ``delta > 0`` the overlap, m;
``vn`` the relative normal velocity of j (> 0 separating), ``vt`` the relative tangential
velocity of j's surface at the contact point, m/s; ``xi`` the tangential overlap history
along ``t``, m. The force on j is ``fn n + ft t`` (the first body gets the opposite).

EDEM / Tsuji, Tanaka & Ishida (1992) formulas, with ``damp = -2 sqrt(5/6) beta`` and
``beta = ln e / sqrt(ln^2 e + pi^2)``::

    S_n = 2 E* sqrt(R* delta)      F_n = 4/3 E* sqrt(R*) delta^1.5 - damp sqrt(S_n m*) vn
    S_t = 8 G* sqrt(R* delta)      F_t = -S_t xi - damp sqrt(S_t m*) vt,  |F_t| <= mu F_n

The normal force is not clamped at zero: as in EDEM, the damping may pull briefly while an
impact ends, and only then does the set restitution come out exactly (clamping raises e = 0.4
to 0.47). The Coulomb limit, the rolling resistance and the force reported in frames use the
compressive part ``max(F_n, 0)``. When the Coulomb limit is
reached the force is ``mu F_n`` against the trial force and the spring is reset to carry it
(``xi = -F_t / S_t``), so sliding is exactly Coulomb.
"""

from __future__ import annotations

import math

from ._jit import jit_inline


@jit_inline
def hertz_mindlin(delta, vn, vt, xi, r_star, m_star, e_star, g_star, damp, mu, dt):
    """One Hertz-Mindlin contact; returns ``(fn, ft, xi_new)`` (N, N, m); ``fn`` may be < 0.

    Parameters are scalars in SI (see the module docstring); ``delta`` must be > 0.
    """
    sqrt_rd = math.sqrt(r_star * delta)
    sn = 2.0 * e_star * sqrt_rd
    fn = sn * delta * (2.0 / 3.0) - damp * math.sqrt(sn * m_star) * vn
    st = 8.0 * g_star * sqrt_rd
    xi = xi + vt * dt
    ft = -st * xi - damp * math.sqrt(st * m_star) * vt
    limit = mu * max(fn, 0.0)
    if abs(ft) > limit:
        ft = math.copysign(limit, ft)
        xi = -ft / st
    return fn, ft, xi


@jit_inline
def wall_contact(x, y, vx, vy, w, r, m, qx, qy, wvx, wvy, xi, e_star, g_star, damp, mu, dt):
    """A grain against a rigid flat body (wall or plate) whose nearest point to the grain
    centre is ``(qx, qy)`` and which moves at ``(wvx, wvy)`` m/s.

    Returns ``(fx, fy, torque, fn, xi_new)``: the force (N) and torque about z (N m) on the
    grain, the compressive normal force ``max(F_n, 0)`` (N) and the new tangential history (m; 0 when not touching).
    The wall is of the grain material (E*, G* as for two grains), R* = r, m* = m.
    """
    dx = x - qx
    dy = y - qy
    # most grains are far from every wall: skip the square root when one coordinate alone
    # puts the body beyond the radius (then dist > r for sure and the answer is the same zeros)
    far = r * (1.0 + 1e-9)
    if abs(dx) > far or abs(dy) > far:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    dist = math.sqrt(dx * dx + dy * dy)
    delta = r - dist
    if delta <= 0.0 or dist == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    nx = dx / dist
    ny = dy / dist
    tx = -ny
    ty = nx
    # the contact point sits in the middle of the overlap, half an overlap inside the grain
    arm = r - 0.5 * delta
    rvx = vx - w * arm * tx - wvx
    rvy = vy - w * arm * ty - wvy
    vn = rvx * nx + rvy * ny
    vt = rvx * tx + rvy * ty
    fn, ft, xi = hertz_mindlin(delta, vn, vt, xi, r, m, e_star, g_star, damp, mu, dt)
    return fn * nx + ft * tx, fn * ny + ft * ty, -arm * ft, max(fn, 0.0), xi
