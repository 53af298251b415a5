"""Parallel bonds of the bonded-particle model (Potyondy & Cundall 2004; EDEM Bonding V2).

A bond between grains i and j carries a normal force ``fn`` (N, + compression), a tangential
force ``ft`` along ``t`` (N, on j) and a bending moment ``mb`` about z (N m, on j). They start
at zero when the bond forms and grow incrementally from the relative motion (paper eqs. 1-6,
in 2D: no twist)::

    dF_n = -k_n A vn dt      dF_t = -k_t A vt dt      dM_b = -k_n I (w_j - w_i) dt

with k_n, k_t the stiffnesses per area (N/m^3), A = pi R_B^2, I = J/2 = pi R_B^4 / 4. Optional
viscous bond damping with critical-damping ratio zeta adds ``-2 zeta sqrt(m* k A) v`` (and
``-2 zeta sqrt(I* k_n I) (w_j - w_i)`` to the moment); it is transmitted but not part of the
stress a bond fails at.

Failure: the paper's eqs. 7-8 are garbled (both use F_t); implemented are the standard
Potyondy-Cundall parallel-bond criteria,

    sigma = -F_n / A + |M_b| R_B / I  >  normal strength   -> "tension" (mode 1)
    tau   = |F_t| / A                 >  shear strength    -> "shear"   (mode 2)

(in 2D the twisting term |M_t| R_B / J of tau is zero). If both are exceeded in one step the
larger ratio stress/strength names the mode. A broken bond is gone for good; from the step it
breaks the pair interacts through its Hertz-Mindlin contact alone.

Softening (``softening = s > 0``; not in EDEM's Bonding V2, which is brittle, ``s = 0``): a
bond that reaches its strength does not snap but softens, as the cohesive bonds of a clay do.
With ``r = max(sigma / sigma_c, tau / tau_c)`` the stress ratio of the *elastic* forces (the
incremental springs above), the bond carries ``(1 - D)`` times them, with a damage

    D = 1 - (r_f - r) / (r (r_f - 1)),   r_f = 1 + s,   for 1 <= r <= r_f

(never decreasing), so the force it transmits falls linearly from its peak at the strength
(r = 1) to zero at ``1 + s`` times the stretch at the peak, where it breaks (bilinear cohesive
law). It unloads along the secant (damage stays). The work of the softening branch,
``s/2 * F_peak * u_peak`` per loading mode, is dissipated gradually instead of being released
into the grains in one step.
"""

from __future__ import annotations

import math

from ._jit import jit_inline

INTACT = 0
BROKEN_TENSION = 1
BROKEN_SHEAR = 2


@jit_inline
def bond_update(fn, ft, mb, vn, vt, dw, kn_a, kt_a, kn_i, dt):
    """Incremental elastic update; returns the new ``(fn, ft, mb)``."""
    return fn - kn_a * vn * dt, ft - kt_a * vt * dt, mb - kn_i * dw * dt


@jit_inline
def bond_failure(fn, ft, mb, area, inertia, radius, sigma_c, tau_c):
    """0 if the bond holds, else 1 (tension) or 2 (shear); see the module docstring."""
    sigma = -fn / area + abs(mb) * radius / inertia
    tau = abs(ft) / area
    rs = sigma / sigma_c
    rt = tau / tau_c
    if rs <= 1.0 and rt <= 1.0:
        return INTACT
    if rs >= rt:
        return BROKEN_TENSION
    return BROKEN_SHEAR


#: relative margin of :func:`bond_clearly_holds`: far above the few-ulp difference between a
#: reciprocal product and a division, far below any stress a bond is ever loaded to near its strength
CLEAR_MARGIN = 1e-9


@jit_inline
def bond_clearly_holds(fn, ft, mb, inv_area, r_over_i, sigma_c, tau_c):
    """True when the bond's stresses are below ``(1 - CLEAR_MARGIN)`` times its strengths,
    computed without dividing (``inv_area = 1/A``, ``r_over_i = R_B/I``).

    The step asks this before :func:`bond_damage`: when it is True, the exact ratios of
    :func:`bond_failure` and :func:`bond_damage` are both < 1 (the products differ from the
    divisions by a few ulp of ``|F_n|/A + |M_b| R_B/I``, which the margin term covers even
    under cancellation), so the answer is "intact, damage unchanged" in either, bit for bit.
    When it is False (near the strength, or NaN) the exact functions decide.
    """
    a = -fn * inv_area
    b = abs(mb) * r_over_i
    tau = abs(ft) * inv_area
    keep = 1.0 - CLEAR_MARGIN
    return (a + b + CLEAR_MARGIN * (abs(a) + b) < keep * sigma_c
            and tau * (1.0 + CLEAR_MARGIN) < keep * tau_c)


@jit_inline
def bond_damage(fn, ft, mb, area, inertia, radius, sigma_c, tau_c, softening, damage):
    """``(mode, damage)`` of a bond with elastic forces ``(fn, ft, mb)`` and its damage so far.

    ``mode`` is 0 while it holds, else 1 (tension) or 2 (shear); with ``softening == 0`` this
    is :func:`bond_failure` and the damage stays 0 (see the module docstring).
    """
    if softening <= 0.0:
        return bond_failure(fn, ft, mb, area, inertia, radius, sigma_c, tau_c), 0.0
    rs = (-fn / area + abs(mb) * radius / inertia) / sigma_c
    rt = (abs(ft) / area) / tau_c
    r = max(rs, rt)
    if r <= 1.0:
        return INTACT, damage
    rf = 1.0 + softening
    if r >= rf:
        return (BROKEN_TENSION if rs >= rt else BROKEN_SHEAR), 1.0
    d = 1.0 - (rf - r) / (r * (rf - 1.0))
    return INTACT, max(damage, d)


@jit_inline
def bond_damping(vn, vt, dw, m_star, i_star, kn_a, kt_a, kn_i, zeta):
    """Viscous bond damping ``(dfn, dft, dmb)`` for critical-damping ratio ``zeta``."""
    if zeta == 0.0:
        return 0.0, 0.0, 0.0
    return (-2.0 * zeta * math.sqrt(m_star * kn_a) * vn,
            -2.0 * zeta * math.sqrt(m_star * kt_a) * vt,
            -2.0 * zeta * math.sqrt(i_star * kn_i) * dw)
