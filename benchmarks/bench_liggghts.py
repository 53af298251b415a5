"""LIGGGHTS 3.8 and this engine on the same 1637-sphere pile, in turn, in one run (issue 12).

The anchor of issue 12 is LIGGGHTS on 2 MPI ranks on the paper-size pile; measured on another
day it is a figure from another machine state. This writes a LIGGGHTS input for the pile of
``bench_sim.py --pile paper`` (the same 1637 grain centres and radii as spheres in the x-z
plane between two y walls one diameter apart; the fixed layer frozen; Hertz with tangential
history and rolling friction, no cohesion, no dumps: the unbonded comparison), settles it
``--settle`` steps, then times ``--steps`` steps; LIGGGHTS's own "Loop time" gives its speed.
Between the LIGGGHTS runs the engine's unbonded figure is measured as ``bench_sim`` measures it
(on all threads and on one, the plate moving onto the top). Rounds alternate the two, so a
drifting machine load shows as spread, not as bias. The time step is ``bench_sim.DT`` for both.

Not identical models: LIGGGHTS integrates spheres in 3D with its own walls and neighbour lists
(skin 0.2 diameters here), the engine disks' centres in 2D; both are a Hertz-Mindlin pile of
the same grains at the same time step, which is what the issue's figure compares.

Usage: ``python benchmarks/bench_liggghts.py [--ranks 1,2] [--steps 4000] [--rounds 2] [--json]``
(needs ``liggghts`` and ``mpirun`` on PATH; Debian: ``apt-get install liggghts``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

from bench_sim import DT, PAPER_GRAINS, measure, paper_size_scenario, pile, scaled_scenario
from sim.scenario import Scenario, load_scenario

LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def liggghts_input(s: Scenario, settle: int, steps: int) -> str:
    """The input script for the bench pile of ``s`` (see the module docstring)."""
    pos, radii, fixed = pile(s, PAPER_GRAINS)
    m, b = s.material, s.box
    d = float(2 * radii.max())
    young = 2 * m.shear_modulus * (1 + m.poisson_ratio)
    walls = [("floor", "zplane", b.y_floor), ("left", "xplane", b.x_min), ("right", "xplane", b.x_max),
             ("front", "yplane", -d / 2), ("back", "yplane", d / 2)]
    return "\n".join([
        f"# bench_sim paper-size pile, {len(pos)} spheres; written by benchmarks/bench_liggghts.py",
        "atom_style granular", "atom_modify map array", "boundary f f f", "newton off",
        "communicate single vel yes", "units si", "processors * 1 1",
        f"region domain block {b.x_min:g} {b.x_max:g} {-d:g} {d:g} {b.y_floor - d:g} {b.y_floor + b.height:g} units box",
        "create_box 1 domain", f"neighbor {0.2 * d:g} bin", "neigh_modify delay 0",
        "hard_particles yes",  # E = 2 G (1 + nu) of Tab. 1 is above LIGGGHTS's SI check
        f"fix m1 all property/global youngsModulus peratomtype {young:g}",
        f"fix m2 all property/global poissonsRatio peratomtype {m.poisson_ratio:g}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 1 {m.restitution:g}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 1 {m.friction:g}",
        f"fix m5 all property/global coefficientRollingFriction peratomtypepair 1 {m.rolling_friction:g}",
        "pair_style gran model hertz tangential history rolling_friction cdt", "pair_coeff * *",
        f"timestep {DT:g}", f"fix gravi all gravity {s.run.gravity:g} vector 0.0 0.0 -1.0",
        *[f"fix {name} all wall/gran model hertz tangential history primitive type 1 {plane} {at:g}"
          for name, plane, at in walls],
        *[f"create_atoms 1 single {x:.9g} 0 {y:.9g} units box" for x, y in pos],
        *[f"set atom {k + 1} diameter {2 * r:.9g} density {m.density:g}" for k, r in enumerate(radii)],
        f"group fixed id {' '.join(str(k + 1) for k in np.flatnonzero(fixed))}",
        "group free subtract all fixed", "fix integr free nve/sphere", "fix frozen fixed freeze",
        "thermo 100000", f"run {settle}", f"run {steps}", ""])


def run_liggghts(folder: Path, ranks: int) -> dict:
    """One LIGGGHTS run on ``ranks`` MPI ranks; the timed (second) run's figures."""
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks), "liggghts", "-in", "in.bench"]
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=900)
    loops = LOOP.findall(proc.stdout)
    if proc.returncode != 0 or len(loops) < 2:
        tail = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-3:]
        raise RuntimeError(f"liggghts on {ranks} rank(s) failed (exit {proc.returncode}): {' | '.join(tail)}")
    seconds, procs, steps, atoms = loops[-1]
    seconds, steps, atoms = float(seconds), int(steps), int(atoms)
    return {"ranks": int(procs), "atoms": atoms, "steps": steps, "seconds": seconds,
            "particle_steps_per_s": atoms * steps / seconds, "load_average_1min": round(os.getloadavg()[0], 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ranks", default="1,2", help="comma-separated MPI rank counts")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--settle", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    for tool in ("liggghts", "mpirun"):
        if shutil.which(tool) is None:
            raise SystemExit(f"{tool} is not on PATH (Debian: apt-get install liggghts)")
    from sim.kernels.layer import active_layer

    s = paper_size_scenario(scaled_scenario(load_scenario("paper"), 1.0))
    threads = numba.config.NUMBA_NUM_THREADS
    result = {"threading_layer": active_layer(), "rounds": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "in.bench").write_text(liggghts_input(s, args.settle, args.steps))
        for _ in range(args.rounds):
            row = {"liggghts": [run_liggghts(folder, int(r)) for r in args.ranks.split(",")],
                   "engine_bonds_off": [measure(s, False, t, args.steps, PAPER_GRAINS)
                                        for t in sorted({threads, 1}, reverse=True)]}
            result["rounds"].append(row)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"1637-sphere pile, dt {DT:g} s, {args.steps} timed steps; engine on {result['threading_layer']}")
    for k, row in enumerate(result["rounds"]):
        parts = [f"LIGGGHTS {x['ranks']} rank(s) {x['particle_steps_per_s'] / 1e6:.2f}e6 (load {x['load_average_1min']})"
                 for x in row["liggghts"]]
        parts += [f"engine {x['threads']} thread(s) {x['particle_steps_per_s'] / 1e6:.2f}e6 (load {x['load_average_1min']})"
                  for x in row["engine_bonds_off"]]
        print(f"round {k + 1}: " + "; ".join(parts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
