"""The DEM engine: state arrays of the slope plus the numba kernels that advance them.

Model: quasi-2D. Spheres whose centres stay in the x-y plane translate in x, y and rotate
about z; mass and moment of inertia are those of the sphere (m = rho 4/3 pi r^3,
I = 2/5 m r^2). Contacts are Hertz-Mindlin (no-slip) with Tsuji damping, Coulomb friction and
rolling friction (:mod:`sim.kernels.contact`); bonds are parallel bonds (Potyondy & Cundall
2004, EDEM "Hertz-Mindlin with bonding", :mod:`sim.kernels.bond`) added on top of the base
contact. Walls: left, right, floor of the scenario box; a rigid horizontal plate of finite
width, driven down at constant speed for the loading period, either rigidly (displacement
control) or through a compliant loading frame (a spring and dashpot: the plate then has a
mass and follows the soil when it gives way, as under a load). Everything is SI.

Choices the paper leaves open (documented here once):

* walls and the plate are rigid in geometry and have the grains' elastic constants (E*, G*
  of two grains of Tab. 1, R* = r, m* = m): the paper's plate is metal, but a steel-stiff plate
  would only stiffen the contacts of the few grains under it while halving the stable time step;
  on a rigid frame the plate is a kinematic boundary, what matters is its prescribed motion;
  on a compliant frame its contacts still treat it as infinitely heavy (m* = m: the paper
  plate's mass is ~85 grains', so m* would differ by ~1 %);
* grain-wall and grain-plate friction is ``material.wall_friction``, not strength-reduced (k
  reduces the soil's friction, eq. 14, not the soil-steel interface);
* the automatic time step is ``run.dt_safety`` times the smallest of the Rayleigh time step
  ``pi r sqrt(rho / G) / (0.1631 nu + 0.8766)`` and the bond spring periods
  ``sqrt(m / (k_n A))``, ``sqrt(m / (k_t A))``, ``sqrt(I_p / (k_n I))``,
  ``sqrt(I_p / (k_t A r^2))`` (I_p the grain's moment of inertia). The bond terms count
  whenever the scenario's bond stiffness is > 0, bonds formed or not, so a pile keeps one
  time step before and after bonding;
* a run has blown up (:class:`BlowUpError`) when a value is not finite, a grain is more than
  two diameters beyond a wall or the floor or ten box heights above the floor, or a grain moves
  more than a tenth of the smallest radius in one step (the contacts are then unresolved: this
  is the "energy exploding" check, by speed).

Examples
--------
>>> import numpy as np
>>> from sim.scenario import load_scenario
>>> s = load_scenario("quick")
>>> e = Engine(s, np.array([[0.0, s.box.y_floor + 0.0015]]), np.array([0.0015]))
>>> e.advance(10)
>>> e.steps, len(e.particles()), len(e.contacts())
(10, 1, 0)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from .frame import BondBreak, Contacts, Particles
from .kernels import layer
from .kernels import neighbours as nb
from .kernels import params as P
from .kernels import step as ks
from .kernels.bond import BROKEN_SHEAR, BROKEN_TENSION, INTACT
from .scenario import Scenario


class BlowUpError(RuntimeError):
    """The integration became unstable (NaN, grains leaving the box, energy exploding).

    The message names the step and time and suggests a smaller time step.
    """

    def __init__(self, step: int, t: float, reason: str, dt: float):
        self.step, self.t, self.reason, self.dt = step, t, reason, dt
        super().__init__(
            f"simulation blew up at step {step} (t = {t:.6f} s): {reason}; "
            f"try a smaller time step (run.dt_s < {dt:.3g})"
        )


@dataclass(frozen=True)
class PlateMotion:
    """The plate: centre x, bottom y at t = 0, width (m), downward speed (m/s), moving time (s).

    The speed and moving time prescribe the loading frame's motion (the crosshead). With
    ``frame_stiffness`` = 0 (rigid) the plate moves exactly so. With ``frame_stiffness`` > 0
    (N/m) the plate is a body of ``mass`` (kg) tied to that motion by a spring and a dashpot of
    critical-damping ratio ``frame_damping``: it follows the soil when the soil gives way.
    """

    x_center: float
    y_bottom0: float
    width: float
    speed: float
    load_duration: float
    frame_stiffness: float = 0.0
    mass: float = 0.0
    frame_damping: float = 0.0


#: neighbour-list skin as a fraction of the smallest radius (rebuild after skin/2 of travel)
SKIN_FRACTION = 0.2
#: below this many grains the kernels run on one thread (see ``threads``)
PARALLEL_MIN_PARTICLES = 400
#: blow-up check interval, steps (plus after every advance and every rebuild)
CHECK_EVERY = 256
_MODES = {BROKEN_TENSION: "tension", BROKEN_SHEAR: "shear"}
_STATE_VERSION = 2  # 2: bond_state gained the damage column (version 1 is read with damage 0)


def rayleigh_time_step(radius: float, density: float, shear_modulus: float, poisson: float) -> float:
    """Rayleigh time step ``pi r sqrt(rho / G) / (0.1631 nu + 0.8766)``, s."""
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


def automatic_time_step(scenario: Scenario, radii: np.ndarray) -> float:
    """The time step the engine uses when ``scenario.run.dt == 0``, s (see module docstring)."""
    mat, bond = scenario.material, scenario.bond
    r = float(np.min(radii))
    limits = [rayleigh_time_step(r, mat.density, mat.shear_modulus, mat.poisson_ratio)]
    m = mat.density * 4.0 / 3.0 * math.pi * r**3
    ip = 0.4 * m * r**2
    kn = bond.normal_stiffness * bond.stiffness_scale
    kt = bond.tangential_stiffness * bond.stiffness_scale
    area, inertia = bond.area, bond.polar_moment / 2
    for mass, k in ((m, kn * area), (m, kt * area), (ip, kn * inertia), (ip, kt * area * r**2)):
        if k > 0:
            limits.append(math.sqrt(mass / k))
    return scenario.run.dt_safety * min(limits)


class Engine:
    """DEM state and stepping.

    Parameters
    ----------
    scenario : Scenario
        Material, bond, box, gravity, time-step and strength-reduction parameters.
    positions : (N, 2) float64, m
    radii : (N,) float64, m
    fixed : (N,) bool, optional
        Grains held fixed (zero velocity) -- the boundary layer at the walls.
    velocities : (N, 2) float64, m/s, optional
    omega : (N,) float64, rad/s, optional
    t : float, s
        Time of the given state.
    threads : int, optional
        Threads for the parallel kernels. Default: below :data:`PARALLEL_MIN_PARTICLES` grains
        (or with one numba thread) 1, since for a few grains waking threads every step costs
        more than the work; above, chosen by timing (:class:`sim.kernels.layer.ThreadChooser`:
        all threads or one, whichever advances faster on this machine, layer and load). Setting
        :attr:`threads` fixes the count.

    Raises
    ------
    ValueError
        Arrays of the wrong shape, non-finite values, radii <= 0, grains more than half a radius
        into a wall or the floor.

    Notes
    -----
    Velocities are those of the leapfrog half step (``v_{n-1/2}``); the contact forces that
    :meth:`contacts` reports are those of the last force evaluation, i.e. at the positions
    one step before the current ones (one step of drift, well under a micrometre).
    """

    def __init__(self, scenario: Scenario, positions: np.ndarray, radii: np.ndarray,
                 fixed: np.ndarray | None = None, velocities: np.ndarray | None = None,
                 omega: np.ndarray | None = None, t: float = 0.0, *, threads: int | None = None):
        self.scenario = scenario
        pos = _array(positions, "positions", (None, 2))
        n = pos.shape[0]
        self._pos = pos
        self._radius = _array(radii, "radii", (n,))
        if np.any(self._radius <= 0):
            raise ValueError("radii must all be > 0")
        self._vel = np.zeros((n, 2)) if velocities is None else _array(velocities, "velocities", (n, 2))
        self._omega = np.zeros(n) if omega is None else _array(omega, "omega", (n,))
        if fixed is None:
            self._fixed = np.zeros(n, np.bool_)
        else:
            f = np.asarray(fixed)
            if f.shape != (n,):
                raise ValueError(f"fixed must have shape ({n},), got {f.shape}")
            self._fixed = np.ascontiguousarray(f, dtype=np.bool_)
        box = scenario.box
        r_max = float(self._radius.max()) if n else 0.0
        # centres must lie inside the walls and above the floor by more than half a radius
        # (resting grains overlap a wall by a Hertz overlap, far less than that)
        half = 0.5 * self._radius
        outside = (pos[:, 0] - half < box.x_min) | (pos[:, 0] + half > box.x_max) | (
            pos[:, 1] - half < box.y_floor)
        if np.any(outside):
            k = int(np.flatnonzero(outside)[0])
            raise ValueError(f"grain {k} at ({pos[k, 0]:.6g}, {pos[k, 1]:.6g}) m with radius "
                             f"{self._radius[k]:.3g} m lies (half) beyond a wall or the floor of the box")
        self._vel[self._fixed] = 0.0
        self._omega[self._fixed] = 0.0
        self._chooser: layer.ThreadChooser | None = None
        if threads is None:
            many = numba.config.NUMBA_NUM_THREADS
            if n >= PARALLEL_MIN_PARTICLES and many > 1:
                self._chooser = layer.ThreadChooser(many)
            self._threads = 1
        else:
            self.threads = threads
        mat = scenario.material
        self._mass = mat.density * 4.0 / 3.0 * math.pi * self._radius**3
        self._inertia = 0.4 * self._mass * self._radius**2
        self.dt = float(scenario.run.dt) if scenario.run.dt > 0 else (
            automatic_time_step(scenario, self._radius) if n else 1e-6)
        self._t_origin = float(t)
        self._k = 0  # steps since _t_origin
        self.steps = 0
        self._skin = SKIN_FRACTION * (float(self._radius.min()) if n else 1e-3)
        self._prm = self._parameters(r_max)
        self._wall_xi = np.zeros((n, 4))
        self._force = np.zeros((n, 2))
        self._torque = np.zeros(n)
        self._plate_f = np.zeros((n, 2))
        self._plate = np.zeros(7)  # on, x, y0, width, speed, duration, t0
        self._frame = np.zeros(P.N_FRAME)  # the plate's loading frame (rigid: all 0)
        self._gptr = None  # no neighbour list yet
        self._set_bonds(np.zeros((0, 2), np.int32), np.zeros(0, np.int8), np.zeros((0, 3)),
                        np.zeros((0, 2)), np.zeros((0, 3)))
        self._rebuild(carry=False)
        self._reported = np.zeros(0, np.bool_)
        self._refresh_reports()

    # --- parameters ----------------------------------------------------------------------
    def _parameters(self, r_max: float) -> np.ndarray:
        s = self.scenario
        mat, bond, box = s.material, s.bond, s.box
        e_mod = 2.0 * mat.shear_modulus * (1.0 + mat.poisson_ratio)
        prm = np.zeros(P.N_PARAMS)
        prm[P.DT] = self.dt
        prm[P.GRAVITY] = s.run.gravity
        prm[P.E_STAR] = e_mod / (2.0 * (1.0 - mat.poisson_ratio**2))
        prm[P.G_STAR] = mat.shear_modulus / (2.0 * (2.0 - mat.poisson_ratio))
        ln_e = math.log(mat.restitution)
        prm[P.DAMP] = -2.0 * math.sqrt(5.0 / 6.0) * ln_e / math.sqrt(ln_e**2 + math.pi**2)
        prm[P.MU] = s.effective_friction
        prm[P.MU_ROLL] = s.effective_rolling_friction
        prm[P.MU_WALL] = mat.wall_friction
        prm[P.X_MIN], prm[P.X_MAX], prm[P.Y_FLOOR] = box.x_min, box.x_max, box.y_floor
        prm[P.BOND_KN] = bond.normal_stiffness * bond.stiffness_scale
        prm[P.BOND_KT] = bond.tangential_stiffness * bond.stiffness_scale
        prm[P.BOND_RADIUS] = bond.radius
        prm[P.BOND_AREA] = bond.area
        prm[P.BOND_INERTIA] = bond.polar_moment / 2.0
        prm[P.BOND_SIGMA] = s.effective_normal_strength
        prm[P.BOND_TAU] = s.effective_shear_strength
        prm[P.BOND_ZETA] = bond.damping
        prm[P.BOND_SOFTENING] = bond.softening
        prm[P.REBUILD_DISP2] = (0.5 * self._skin) ** 2
        r_min = float(self._radius.min()) if self._radius.size else 1e-3
        prm[P.V_LIMIT2] = (0.1 * r_min / self.dt) ** 2
        prm[P.ESCAPE_MARGIN] = 4.0 * r_max
        prm[P.Y_CEILING] = box.y_floor + 10.0 * box.height
        return prm

    # --- time --------------------------------------------------------------------------
    dt: float  # s, the time step in use (automatic when scenario.run.dt == 0)
    steps: int  # steps taken since construction

    @property
    def t(self) -> float:
        """Simulated time, s (``t_origin + k dt``, so it does not drift with rounding)."""
        return self._t_origin + self._k * self.dt

    @t.setter
    def t(self, value: float) -> None:
        # the plate's start time moves with the clock so its travel is unchanged
        self._plate[6] += float(value) - self.t
        self._prm[P.PLATE_T0] = self._plate[6]
        self._t_origin = float(value)
        self._k = 0

    @property
    def threads(self) -> int:
        """Threads of the next advance (chosen by timing unless set; see the constructor)."""
        return self._chooser.best if self._chooser is not None else self._threads

    @threads.setter
    def threads(self, value: int) -> None:
        if not 1 <= int(value) <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"threads must be in 1..{numba.config.NUMBA_NUM_THREADS}, got {value}")
        self._threads = int(value)
        self._chooser = None

    def advance(self, n_steps: int) -> None:
        """Take ``n_steps`` time steps. Raises :class:`BlowUpError`."""
        n_steps = int(n_steps)
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        out = np.zeros(3, np.int64)
        if self._chooser is None:
            self._advance_on(self._threads, n_steps, out)
            return
        while n_steps > 0:  # the chooser's runs: short timed probes, the rest on the cheaper option
            threads, steps, timed = self._chooser.plan(n_steps)
            start = time.perf_counter()
            self._advance_on(threads, steps, out)
            if timed:  # wall time: the speed the user gets
                self._chooser.record(threads, steps, time.perf_counter() - start)
            n_steps -= steps

    def _advance_on(self, threads: int, n_steps: int, out: np.ndarray) -> None:
        if threads == 1:  # the serial kernels: the threading layer is not started or asked
            self._advance(n_steps, out, serial=True)
            return
        threads_before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            self._advance(n_steps, out, serial=False)
        finally:
            numba.set_num_threads(threads_before)

    def _advance(self, left: int, out: np.ndarray, serial: bool) -> None:
        # one thread: the serially compiled step, which leaves the threading layer's pool alone
        run_steps = ks.run_steps_serial if serial else ks.run_steps
        while left > 0:
            run_steps(left, self._k, self._t_origin, CHECK_EVERY, self._pos, self._vel, self._omega,
                      self._radius, self._mass, self._inertia, self._fixed, self._pair_i, self._pair_j,
                      self._pair_k, self._pair_hist, self._pair_slot, self._pair_bond, self._lone_bonds,
                      self._bond_ij, self._bond_status, self._bond_state, self._bond_rep,
                      self._bond_slot, self._bond_break, self._slot_ptr, self._slots, self._wall_xi,
                      self._force, self._torque, self._plate_f, self._ref_pos, self._prm, self._frame, out)
            done, status, culprit = int(out[0]), int(out[1]), int(out[2])
            self._k += done
            self.steps += done
            left -= done
            if status == ks.REBUILD:
                self._rebuild(carry=True)
            elif status != ks.OK:
                raise BlowUpError(self.steps, self.t, self._reason(status, culprit), self.dt)

    def _reason(self, status: int, k: int) -> str:
        if k == ks.PLATE:
            if status == ks.NAN:
                return "the plate's position or velocity is not finite (is its loading frame too stiff for its mass?)"
            return (f"the plate moves at {abs(self._frame[P.FRAME_VY]):.3g} m/s, more than a tenth of a "
                    f"grain radius per step (its loading frame is too stiff for its mass)")
        x, y = self._pos[k]
        v = math.hypot(*self._vel[k])
        if status == ks.NAN:
            return f"grain {k} has a non-finite position, velocity or spin"
        if status == ks.ESCAPED:
            return f"grain {k} left the box (at x = {x * 1e3:.1f} mm, y = {y * 1e3:.1f} mm)"
        return (f"grain {k} moves at {v:.3g} m/s, more than a tenth of a radius per step "
                f"(kinetic energy exploding)")

    def _rebuild(self, carry: bool) -> None:
        ptr, pi, pj = nb.build_pairs(self._pos, self._radius, self._skin)
        hist = np.zeros((pj.shape[0], 4))
        if carry:
            nb.carry_pair_arrays(self._ptr, self._pair_j, self._pair_hist, ptr, pj, hist)
        self._set_pairs(ptr, pi, pj, hist)
        self._ref_pos = self._pos.copy()

    def _set_pairs(self, ptr, pi, pj, hist) -> None:
        """Install a neighbour list with its history, and what the step derives from it."""
        self._ptr, self._pair_i, self._pair_j, self._pair_hist = ptr, pi, pj, hist
        self._pair_k = ks.pair_constants(pi, pj, self._radius, self._mass)
        self._gptr, self._gcodes = nb.gather_index(self.n_particles, pi, pj)
        self._index_slots()

    def _index_slots(self) -> None:
        """The gather slots of the current pairs and bonds (:func:`sim.kernels.neighbours.slot_index`)
        and which bond goes with which pair (:func:`sim.kernels.neighbours.pair_bonds`).

        Pass 1 writes every pair's and intact bond's slots before pass 2 reads them; a broken
        bond's are never written, and hold -0.0, which adds nothing to a sum.
        """
        if self._gptr is None:  # the constructor installs the bonds before the first list
            return
        self._pair_bond, self._lone_bonds = nb.pair_bonds(self._ptr, self._pair_j, self._bond_ij,
                                                          self._bond_status)
        self._slot_ptr, self._pair_slot, self._bond_slot = nb.slot_index(
            self._gptr, self._gcodes, self._bptr, self._bcodes, self._pair_i.shape[0], self._bond_ij.shape[0])
        self._slots = np.empty((int(self._slot_ptr[-1]), 4))
        self._slots[self._bond_slot[self._bond_status != INTACT].ravel()] = -0.0

    def _refresh_reports(self) -> None:
        """Evaluate the contact and bond forces of the current state without touching it (so
        :meth:`contacts` is meaningful before the first step)."""
        hist = self._pair_hist.copy()
        status = self._bond_status.copy()
        ks.pair_bond_pass_serial(self.t, self._pos, self._vel, self._omega, self._radius, self._mass,
                                 self._inertia, self._pair_i, self._pair_j, self._pair_k, hist,
                                 self._pair_slot, self._pair_bond, self._lone_bonds, self._bond_ij, status,
                                 self._bond_state.copy(), self._bond_rep, self._bond_slot,
                                 self._bond_break.copy(), self._slots.copy(), self._prm)
        # keep the reported forces, not the history increments of this trial evaluation
        self._pair_hist[:, 1:] = hist[:, 1:]

    # --- set-up ------------------------------------------------------------------------
    def _set_bonds(self, ij, status, state, rep, brk) -> None:
        n = self._pos.shape[0]
        self._bond_ij = np.ascontiguousarray(ij, np.int32)
        self._bond_status = np.ascontiguousarray(status, np.int8)
        self._bond_state = np.ascontiguousarray(state, np.float64)
        self._bond_rep = np.ascontiguousarray(rep, np.float64)
        self._bond_break = np.ascontiguousarray(brk, np.float64)
        self._bptr, self._bcodes = nb.gather_index(n, self._bond_ij[:, 0].copy(), self._bond_ij[:, 1].copy())
        self._index_slots()

    def form_bonds(self, gap: float) -> int:
        """Bond every pair whose surfaces are within ``gap`` (m) of touching; returns how many.

        Bond forces and moments start at zero (EDEM Bonding V2). Bonds form once: calling
        this again raises ``RuntimeError``.
        """
        if gap < 0 or not math.isfinite(gap):
            raise ValueError(f"bond gap must be a finite length >= 0 m, got {gap!r}")
        if self._bond_ij.shape[0]:
            raise RuntimeError("bonds have already been formed (they form once, at the bond time)")
        _, pi, pj = nb.build_pairs(self._pos, self._radius, float(gap))
        ij = np.stack([pi, pj], axis=1)
        nb_ = ij.shape[0]
        self._set_bonds(ij, np.zeros(nb_, np.int8), np.zeros((nb_, 4)), np.zeros((nb_, 2)),
                        np.zeros((nb_, 3)))
        self._reported = np.zeros(nb_, np.bool_)
        return nb_

    def set_plate(self, plate: PlateMotion | None) -> None:
        """Put the plate in (it starts moving at the current time ``t``) or take it out."""
        self._frame[:] = 0.0
        if plate is None:
            self._plate[:] = 0.0
        else:
            vals = (plate.x_center, plate.y_bottom0, plate.width, plate.speed, plate.load_duration)
            frame = (plate.frame_stiffness, plate.mass, plate.frame_damping)
            if not all(math.isfinite(v) for v in vals + frame) or plate.width <= 0 or plate.speed < 0 \
                    or plate.load_duration < 0 or min(frame) < 0 or (plate.frame_stiffness > 0 >= plate.mass):
                raise ValueError(f"bad plate motion {plate} (need finite values, width > 0, "
                                 f"speed >= 0, load_duration >= 0, frame values >= 0 and a mass "
                                 f"on a compliant frame)")
            self._plate[:] = (1.0, *vals, self.t)
            if plate.frame_stiffness > 0:
                k, m = plate.frame_stiffness, plate.mass
                self._frame[:] = (k, m, 2.0 * plate.frame_damping * math.sqrt(k * m), plate.y_bottom0, 0.0)
        self._plate_to_params()
        self._wall_xi[:, 3] = 0.0
        self._plate_f[:] = 0.0

    def prescribe_motion(self, ids, velocities, omega) -> None:
        """Hold grains ``ids`` on a prescribed constant velocity ``(k, 2)`` m/s and spin
        ``(k,)`` rad/s, whatever the forces (they become fixed; the boundary layer is the case
        of zero velocity). Used to load bonds at a known rate."""
        ids = np.asarray(ids, dtype=np.int64)
        self._fixed[ids] = True
        self._vel[ids] = np.asarray(velocities, dtype=np.float64).reshape(len(ids), 2)
        self._omega[ids] = np.asarray(omega, dtype=np.float64).reshape(len(ids))

    def set_gravity(self, gx: float, gy: float) -> None:
        """Set the gravity vector (m/s^2; the scenario's is ``(0, -run.gravity)``).

        Tilting gravity by theta is the same as tilting the floor by theta: the tests of
        sliding and rolling on an incline use this.
        """
        self._prm[P.GRAVITY_X] = float(gx)
        self._prm[P.GRAVITY] = -float(gy)

    def _plate_to_params(self) -> None:
        on, x, y0, w, v, dur, t0 = self._plate
        self._prm[P.PLATE_ON] = on
        self._prm[P.PLATE_X] = x
        self._prm[P.PLATE_Y0] = y0
        self._prm[P.PLATE_HALF_WIDTH] = 0.5 * w
        self._prm[P.PLATE_SPEED] = v
        self._prm[P.PLATE_DURATION] = dur
        self._prm[P.PLATE_T0] = t0

    # --- views of the state (copies) ----------------------------------------------------
    @property
    def parameters(self) -> np.ndarray:
        """The kernels' parameter vector (layout in :mod:`sim.kernels.params`), copy."""
        return self._prm.copy()

    @property
    def n_particles(self) -> int:
        return int(self._pos.shape[0])

    def particles(self) -> Particles:
        """Particle arrays in the frame contract; ``id`` = index into the arrays."""
        n = self.n_particles
        return Particles.from_arrays(id=np.arange(n, dtype=np.int32), x=self._pos[:, 0].copy(),
                                     y=self._pos[:, 1].copy(), vx=self._vel[:, 0].copy(),
                                     vy=self._vel[:, 1].copy(), omega=self._omega.copy(),
                                     radius=self._radius.copy())

    @property
    def fixed(self) -> np.ndarray:
        """(N,) bool, the grains held fixed (copy)."""
        return self._fixed.copy()

    def contacts(self) -> Contacts:
        """Touching or bonded pairs in the frame contract (:mod:`sim.frame`)."""
        n = np.int64(max(self.n_particles, 1))
        touch = self._pair_hist[:, 3] != 0.0
        ci = self._pair_i[touch].astype(np.int64)
        cj = self._pair_j[touch].astype(np.int64)
        cfn = self._pair_hist[touch, 1]
        cft = self._pair_hist[touch, 2]
        intact = self._bond_status == INTACT
        bi = self._bond_ij[intact, 0].astype(np.int64)
        bj = self._bond_ij[intact, 1].astype(np.int64)
        keys_c = ci * n + cj
        keys_b = bi * n + bj
        keys = np.union1d(keys_c, keys_b)
        m = keys.shape[0]
        fn_c = np.zeros(m)
        ft_c = np.zeros(m)
        fn_b = np.zeros(m)
        ft_b = np.zeros(m)
        bonded = np.zeros(m, np.uint8)
        pc = np.searchsorted(keys, keys_c)
        fn_c[pc] = cfn
        ft_c[pc] = cft
        pb = np.searchsorted(keys, keys_b)
        fn_b[pb] = self._bond_rep[intact, 0]
        ft_b[pb] = self._bond_rep[intact, 1]
        bonded[pb] = 1
        return Contacts.from_arrays(i=(keys // n).astype(np.int32), j=(keys % n).astype(np.int32),
                                    fn=fn_c + fn_b, fn_contact=fn_c, fn_bond=fn_b,
                                    ft=np.abs(ft_c + ft_b), bonded=bonded)

    def pop_bond_breaks(self) -> list[BondBreak]:
        """Bond breaks since the last call, in time order (ties by bond pair)."""
        new = np.flatnonzero((self._bond_status != INTACT) & ~self._reported)
        if new.size == 0:
            return []
        self._reported[new] = True
        new = new[np.argsort(self._bond_break[new, 0], kind="stable")]
        return [BondBreak(t=float(self._bond_break[b, 0]), i=int(self._bond_ij[b, 0]),
                          j=int(self._bond_ij[b, 1]), mode=_MODES[int(self._bond_status[b])],
                          x=float(self._bond_break[b, 1]), y=float(self._bond_break[b, 2]))
                for b in new]

    def bond_tally(self) -> tuple[int, int, int]:
        """(intact bonds, broken in tension, broken in shear)."""
        s = self._bond_status
        return (int(np.count_nonzero(s == INTACT)), int(np.count_nonzero(s == BROKEN_TENSION)),
                int(np.count_nonzero(s == BROKEN_SHEAR)))

    def plate_force(self) -> tuple[float, float]:
        """(fx, fy) the soil exerts on the plate, N (fy > 0 pushes the plate up)."""
        f = self._plate_f.sum(axis=0)
        return (-float(f[0]) + 0.0, -float(f[1]) + 0.0)

    def plate_position(self) -> tuple[float, float]:
        """(x centre, y bottom) of the plate, m (at the current time)."""
        y, _ = ks.plate_bottom(self._prm, self._frame, self.t)
        return (float(self._plate[1]), float(y))

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of the grains, J."""
        return float(0.5 * np.sum(self._mass * np.sum(self._vel**2, axis=1))
                     + 0.5 * np.sum(self._inertia * self._omega**2))

    # --- persistence (the packed-pile cache) ---------------------------------------------
    _STATE_KEYS = ("positions", "radii", "fixed", "velocities", "omega", "clock", "pair_ptr", "pair_i",
                   "pair_j", "pair_hist", "ref_pos", "wall_xi", "plate_f", "plate", "bond_ij",
                   "bond_status", "bond_state", "bond_rep", "bond_break", "bond_reported", "version")

    def state(self) -> dict[str, np.ndarray]:
        """Every array needed to resume exactly (grains, bonds with their forces, contact
        history), for ``np.savez``; plain numeric arrays only (no pickle)."""
        arrays = {
            "positions": self._pos, "radii": self._radius, "fixed": self._fixed,
            "velocities": self._vel, "omega": self._omega,
            "clock": np.array([self._t_origin, float(self._k), float(self.steps), self.dt]),
            "pair_ptr": self._ptr, "pair_i": self._pair_i, "pair_j": self._pair_j,
            "pair_hist": self._pair_hist, "ref_pos": self._ref_pos, "wall_xi": self._wall_xi,
            "plate_f": self._plate_f, "plate": self._plate, "bond_ij": self._bond_ij,
            "bond_status": self._bond_status, "bond_state": self._bond_state,
            "bond_rep": self._bond_rep, "bond_break": self._bond_break,
            "bond_reported": self._reported, "version": np.array([_STATE_VERSION]),
            "plate_frame": self._frame,
        }
        return {k: np.array(v, copy=True) for k, v in arrays.items()}

    @classmethod
    def from_state(cls, scenario: Scenario, state: dict[str, np.ndarray]) -> "Engine":
        """Inverse of :meth:`state`; the parameters (k, dt, ...) come from ``scenario``.

        With the scenario the state was saved under, stepping the restored engine gives
        bit-identical results to stepping the original.
        """
        missing = [k for k in cls._STATE_KEYS if k not in state]
        if missing:
            raise ValueError(f"engine state: missing array(s) {', '.join(missing)}")
        version = int(np.asarray(state["version"]).ravel()[0])
        if version not in (1, _STATE_VERSION):
            raise ValueError(f"engine state: version {version} is not 1 or {_STATE_VERSION}")
        # copies: an engine must never share arrays with the dict it was restored from, or two
        # runs from one cached pile would step each other's state
        g = {k: np.array(state[k], copy=True) for k in cls._STATE_KEYS}
        e = cls(scenario, g["positions"], g["radii"], fixed=g["fixed"])
        e._vel = np.array(g["velocities"], np.float64)  # fixed grains may have a prescribed motion
        e._omega = np.array(g["omega"], np.float64)
        t_origin, k, steps, dt_saved = (float(v) for v in g["clock"])
        e._k = int(k) if e.dt == dt_saved else 0
        e._t_origin = t_origin if e.dt == dt_saved else t_origin + int(k) * dt_saved
        e.steps = int(steps)
        e._set_pairs(np.ascontiguousarray(g["pair_ptr"], np.int64),
                     np.ascontiguousarray(g["pair_i"], np.int32),
                     np.ascontiguousarray(g["pair_j"], np.int32), np.array(g["pair_hist"], np.float64))
        e._ref_pos = np.array(g["ref_pos"], np.float64)
        e._wall_xi = np.array(g["wall_xi"], np.float64)
        e._plate_f = np.array(g["plate_f"], np.float64)
        e._plate = np.array(g["plate"], np.float64)
        e._plate_to_params()
        if "plate_frame" in state:  # states saved before compliant frames had a rigid one
            e._frame = np.array(state["plate_frame"], np.float64).reshape(P.N_FRAME)
        bond_state = g["bond_state"].reshape(-1, 3 if version == 1 else 4)
        if version == 1:  # no damage column yet: brittle bonds, intact ones undamaged
            bond_state = np.column_stack([bond_state, (g["bond_status"] != 0).astype(np.float64)])
        e._set_bonds(g["bond_ij"], g["bond_status"], bond_state, g["bond_rep"], g["bond_break"])
        e._reported = np.array(g["bond_reported"], np.bool_)
        return e


def _array(a, name: str, shape: tuple) -> np.ndarray:
    arr = np.array(a, dtype=np.float64, copy=True)
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return np.ascontiguousarray(arr)
