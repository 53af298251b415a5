"""The DEM engine: state arrays of the slope plus the numba kernels that advance them.

CONTRACT STUB (written first so packing, the run loop and the kernels can be built side by
side). The sim/physics work replaces every ``NotImplementedError`` and may add methods, but
keeps these names, arguments and units.

Model: quasi-2D. Spheres whose centres stay in the x-y plane translate in x, y and rotate
about z; mass and moment of inertia are those of the sphere (m = rho 4/3 pi r^3,
I = 2/5 m r^2). Contacts are Hertz-Mindlin (no-slip) with Tsuji damping, Coulomb friction and
rolling friction; bonds are parallel bonds (Potyondy & Cundall 2004, EDEM "Hertz-Mindlin with
bonding") added on top of the base contact. Walls: left, right, floor of the scenario box; a
rigid horizontal plate of finite width moving down at constant speed for the loading period.
Everything is SI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frame import BondBreak, Contacts, Particles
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
    """The plate: centre x, bottom y at t = 0, width (m), downward speed (m/s), moving time (s)."""

    x_center: float
    y_bottom0: float
    width: float
    speed: float
    load_duration: float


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
    """

    def __init__(self, scenario: Scenario, positions: np.ndarray, radii: np.ndarray,
                 fixed: np.ndarray | None = None, velocities: np.ndarray | None = None,
                 omega: np.ndarray | None = None, t: float = 0.0):
        raise NotImplementedError

    # --- time --------------------------------------------------------------------------
    dt: float  # s, the time step in use (automatic when scenario.run.dt == 0)
    t: float  # s
    steps: int  # steps taken since construction

    def advance(self, n_steps: int) -> None:
        """Take ``n_steps`` time steps. Raises :class:`BlowUpError`."""
        raise NotImplementedError

    # --- set-up ------------------------------------------------------------------------
    def form_bonds(self, gap: float) -> int:
        """Bond every pair whose surfaces are within ``gap`` (m) of touching; returns how many.

        Bond forces and moments start at zero (EDEM Bonding V2).
        """
        raise NotImplementedError

    def set_plate(self, plate: PlateMotion | None) -> None:
        """Put the plate in (it starts moving at the current time ``t``) or take it out."""
        raise NotImplementedError

    # --- views of the state (copies) ----------------------------------------------------
    def particles(self) -> Particles:
        """Particle arrays in the frame contract; ``id`` = index into the arrays."""
        raise NotImplementedError

    def contacts(self) -> Contacts:
        """Touching or bonded pairs in the frame contract (:mod:`sim.frame`)."""
        raise NotImplementedError

    def pop_bond_breaks(self) -> list[BondBreak]:
        """Bond breaks since the last call, in time order."""
        raise NotImplementedError

    def bond_tally(self) -> tuple[int, int, int]:
        """(intact bonds, broken in tension, broken in shear)."""
        raise NotImplementedError

    def plate_force(self) -> tuple[float, float]:
        """(fx, fy) the soil exerts on the plate, N (fy > 0 pushes the plate up)."""
        raise NotImplementedError

    def plate_position(self) -> tuple[float, float]:
        """(x centre, y bottom) of the plate, m."""
        raise NotImplementedError

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of the grains, J."""
        raise NotImplementedError

    # --- persistence (the packed-pile cache) ---------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """Every array needed to resume exactly (grains, bonds with their forces, contact
        history), for ``np.savez``; plain numeric arrays only (no pickle)."""
        raise NotImplementedError

    @classmethod
    def from_state(cls, scenario: Scenario, state: dict[str, np.ndarray]) -> "Engine":
        """Inverse of :meth:`state`."""
        raise NotImplementedError
