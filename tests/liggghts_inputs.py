"""LIGGGHTS input scripts for the bridge tests."""

from __future__ import annotations

import math


def settling_input(d: float = 0.003, steps: int = 2000, every: int = 200) -> str:
    """A small triangle of spheres (6, 5, 4, 3, 2 in the x-z plane) settling on a floor,
    dumping atoms and pairs every ``every`` steps (``atoms.*.dump``, ``pairs.*.dump``)."""
    atoms = []
    for row in range(5):
        for c in range(6 - row):
            x = -0.0075 + (c + row / 2) * d * 0.98
            z = d / 2 + row * d * 0.98 * math.sqrt(3) / 2
            atoms.append(f"create_atoms 1 single {x:.6f} 0.0 {z:.6f} units box")
    pc = " ".join(f"c_pc[{i}]" for i in range(1, 13))
    return "\n".join([
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si",
        "region domain block -0.02 0.02 -0.005 0.005 -0.001 0.03 units box", "create_box 1 domain",
        "neighbor 0.0005 bin", "neigh_modify delay 0",
        "fix m1 all property/global youngsModulus peratomtype 5e7",
        "fix m2 all property/global poissonsRatio peratomtype 0.35",
        "fix m3 all property/global coefficientRestitution peratomtypepair 1 0.4",
        "fix m4 all property/global coefficientFriction peratomtypepair 1 0.5",
        "pair_style gran model hertz tangential history", "pair_coeff * *", "timestep 1e-6",
        "fix gravi all gravity 9.81 vector 0.0 0.0 -1.0",
        "fix zwall all wall/gran model hertz tangential history primitive type 1 zplane 0.0",
        *atoms, f"set atom * diameter {d} density 2000", "fix integr all nve/sphere",
        "compute pc all pair/gran/local pos id force",
        f"dump da all custom {every} atoms.*.dump id x y z vx vy vz omegax omegay omegaz radius",
        f"dump dp all local {every} pairs.*.dump {pc}", f"run {steps}", ""])
