"""Write a LIGGGHTS 3.8 input for a slopewatch scenario's slope loaded by a plate.

    python examples/liggghts/make_input.py --scenario paper --plate B --out run/

writes ``run/in.slope`` and ``run/plate.stl``: the scenario's settled pile (slopewatch packs
it, or reads it from its cache) as one layer of spheres in the x-z plane between two y walls,
the grains slopewatch holds fixed frozen, floor and side walls, and the plate as a mesh
moving down at the scenario's speed (``fix move/mesh``). After a short settle the step counter
is reset, so step 0 is the start of loading; atoms and pairs are dumped every frame interval
in the form ``slopewatch log from-liggghts`` reads.

Not the paper's model: LIGGGHTS 3.8 (public) has no parallel bonds, so the pile is held by
SJKR cohesion (``--cohesion``, J/m^3, not calibrated) and the grains are spheres, not disks.
The geometry, grains, material (Tab. 1), plate and loading are the scenario's.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np


def stl_box(x0, x1, y0, y1, z0, z1) -> str:
    """An ASCII STL of an axis-aligned box (12 triangles, outward normals)."""
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    out = ["solid plate"]
    for a, b, c, d in faces:
        for tri in ((a, b, c), (a, c, d)):
            p = v[list(tri)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            n /= np.linalg.norm(n)
            out += [f"facet normal {n[0]:g} {n[1]:g} {n[2]:g}", "outer loop",
                    *[f"vertex {q[0]:.9g} {q[1]:.9g} {q[2]:.9g}" for q in p], "endloop", "endfacet"]
    return "\n".join(out + ["endsolid plate", ""])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--plate", default="B", help="A-D or x in mm")
    ap.add_argument("--out", type=Path, default=Path("run"))
    ap.add_argument("--duration", type=float, default=None, help="loading time, s (default: the scenario's)")
    ap.add_argument("--settle", type=float, default=0.02, help="settling before loading, s")
    ap.add_argument("--cohesion", type=float, default=1e7, help="SJKR cohesion energy density, J/m^3 "
                    "(1e7 holds the quick pile at rest before loading; 3e5 lets it run out, 1e8 explodes)")
    args = ap.parse_args()

    from sim.packing import load_or_build_pile
    from sim.run import plate_start_y
    from sim.scenario import load_scenario, plate_override

    s = load_scenario(args.scenario).with_overrides(**plate_override(args.plate), duration=args.duration)
    pile = load_or_build_pile(s)
    pos, r, fixed = pile.state["positions"], pile.state["radii"], pile.state["fixed"].astype(bool)
    d = float(np.median(2 * r))
    m = s.material
    young = 2 * m.shear_modulus * (1 + m.poisson_ratio)
    rho = m.density
    # 20 % of the Rayleigh time of the smallest grain, as slopewatch's automatic dt
    rayleigh = math.pi * r.min() * math.sqrt(rho / m.shear_modulus) / (0.1631 * m.poisson_ratio + 0.8766)
    dt = s.run.dt or 0.2 * rayleigh
    every = max(1, round(s.run.frame_interval / dt))
    dt = s.run.frame_interval / every  # whole steps between dumps
    b = s.box
    y0 = plate_start_y(s, pos[:, 0], pos[:, 1], r)
    pl = s.plate
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "plate.stl").write_text(stl_box(pl.x - pl.width / 2, pl.x + pl.width / 2, -d, d, y0, y0 + d))
    atoms = [f"create_atoms 1 single {x:.9g} 0 {y:.9g} units box" for x, y in pos]
    lines = [
        f"# slopewatch scenario {s.name}, plate {pl.position or ''} at x = {pl.x * 1e3:g} mm "
        f"({len(r)} grains); written by examples/liggghts/make_input.py",
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si",
        f"region domain block {b.x_min:g} {b.x_max:g} {-d:g} {d:g} {b.y_floor - d:g} {b.y_floor + b.height:g} units box",
        "create_box 1 domain", f"neighbor {0.2 * d:g} bin", "neigh_modify delay 0",
        "hard_particles yes",  # Tab. 1 gives E = 2 G (1 + nu) = 1.27 GPa, above LIGGGHTS's SI check
        f"fix m1 all property/global youngsModulus peratomtype {young:g}",
        f"fix m2 all property/global poissonsRatio peratomtype {m.poisson_ratio:g}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 1 {m.restitution:g}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 1 {m.friction:g}",
        f"fix m5 all property/global coefficientRollingFriction peratomtypepair 1 {m.rolling_friction:g}",
        f"fix m6 all property/global cohesionEnergyDensity peratomtypepair 1 {args.cohesion:g}",
        "pair_style gran model hertz tangential history cohesion sjkr rolling_friction cdt",
        "pair_coeff * *", f"timestep {dt:.9g}",
        f"fix gravi all gravity {s.run.gravity:g} vector 0.0 0.0 -1.0",
        f"fix floor all wall/gran model hertz tangential history primitive type 1 zplane {b.y_floor:g}",
        f"fix left all wall/gran model hertz tangential history primitive type 1 xplane {b.x_min:g}",
        f"fix right all wall/gran model hertz tangential history primitive type 1 xplane {b.x_max:g}",
        # one layer of spheres between two y walls one diameter apart: a quasi-2D slope
        f"fix front all wall/gran model hertz tangential history primitive type 1 yplane {-d / 2:g}",
        f"fix back all wall/gran model hertz tangential history primitive type 1 yplane {d / 2:g}",
        "fix plate all mesh/surface file plate.stl type 1",
        "fix platewall all wall/gran model hertz tangential history mesh n_meshes 1 meshes plate",
        *atoms,
        *[f"set atom {k + 1} diameter {2 * rk:.9g} density {rho:g}" for k, rk in enumerate(r)],
        f"group fixed id {' '.join(str(k + 1) for k in np.flatnonzero(fixed))}" if fixed.any() else "group fixed empty",
        "group free subtract all fixed",
        "fix integr free nve/sphere",
        "fix frozen fixed freeze",
        f"run {round(args.settle / dt)}",
        "reset_timestep 0",
        "compute pc all pair/gran/local pos id force",
        f"dump da all custom {every} atoms.*.dump id x y z vx vy vz omegax omegay omegaz radius",
        f"dump dp all local {every} pairs.*.dump {' '.join(f'c_pc[{k}]' for k in range(1, 13))}",
        f"fix load all move/mesh mesh plate linear 0. 0. {-pl.speed:g}",
        f"run {round(min(pl.load_duration, s.run.duration) / dt)}",
        "unfix load",
        f"run {max(0, round((s.run.duration - pl.load_duration) / dt))}",
        "",
    ]
    (args.out / "in.slope").write_text("\n".join(lines))
    print(f"wrote {args.out / 'in.slope'} ({len(r)} grains, dt {dt:.3g} s, a dump every {every} steps; "
          f"slopewatch log from-liggghts {args.out} --timestep {dt:.9g} --scenario {args.scenario} ...)")


if __name__ == "__main__":
    main()
