"""Speed of the DEM engine on a paper-size bonded slope pile (issue 3's speed goals).

Builds its own dense pile (a hex lattice of the scenario's grains carved to the scenario's
slope profile, bottom/side layer fixed, bonded where touching) so the figure does not depend
on the packing cache, lets it settle briefly, then times ``Engine.advance`` with the plate
moving down onto the flat top. Reported: particle-steps per second with bonds (the YADE
comparison) and without (``--no-bonds``, the LIGGGHTS comparison), on all threads and on one
thread (the reference, same run), and a scaling table at 4x and 16x the particles (box and
pile scaled by 2x and 4x) -- the cost per particle-step should stay flat (cell/Verlet list).

Timing on a shared machine is noisy (+-20% or worse): compare ratios within one run.

Usage: ``python benchmarks/bench_sim.py [--json] [--no-bonds] [--steps N] [--no-scaling]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace

import numba
import numpy as np

from sim.engine import Engine, PlateMotion
from sim.scenario import Scenario, load_scenario

#: the issue's anchors (2-core machine, 1637 grains, dt = 5e-7 s), particle-steps/s
ANCHORS = {"liggghts_serial": 5.5e6, "liggghts_2_ranks": 1.0e7, "yade": 1.5e6, "yade_bonded": 1.0e6}
DT = 5e-7  # s, as the anchors


def scaled_scenario(base: Scenario, factor: float) -> Scenario:
    """Box and pile scaled by ``factor`` in both directions (factor^2 the particles)."""
    box = replace(base.box, width=base.box.width * factor, height=base.box.height * factor)
    top = base.box.y_floor + base.pile.height  # keep the crest's place relative to the box
    crest = box.x_min + (base.pile.crest_x - base.box.x_min) * factor
    pile = replace(base.pile, height=base.pile.height * factor, crest_x=crest)
    del top
    return replace(base, box=box, pile=pile, run=replace(base.run, dt=DT))


def hex_pile(s: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, radii and fixed flags of a hex lattice filling the scenario's profile."""
    r = s.pile.particle_diameter / 2
    d = 2 * r
    rows = int((s.pile.height - d) / (math.sqrt(3) * r)) + 1
    pts = []
    for row in range(rows):
        y = s.box.y_floor + r + row * math.sqrt(3) * r
        x = s.box.x_min + r + (r if row % 2 else 0.0)
        while x + r <= s.box.x_max:
            if y + r <= s.surface_y(x) + 1e-12:
                pts.append((x, y))
            x += d
    pos = np.array(pts)
    margin = max(s.pile.fixed_boundary, r)
    fixed = (pos[:, 0] - s.box.x_min < margin + 1e-9) | (s.box.x_max - pos[:, 0] < margin + 1e-9) | (
        pos[:, 1] - s.box.y_floor < margin + 1e-9)
    return pos, np.full(len(pos), r), fixed


def build(s: Scenario, bonds: bool, threads: int) -> Engine:
    pos, radii, fixed = hex_pile(s)
    eng = Engine(s, pos, radii, fixed=fixed, threads=threads)
    if bonds:
        eng.form_bonds(s.pile.bond_gap)
    eng.advance(1000)  # let gravity load the contacts
    top = float(np.max(pos[:, 1] + radii))
    eng.set_plate(PlateMotion(x_center=s.plate.x, y_bottom0=top, width=s.plate.width, speed=s.plate.speed,
                              load_duration=s.plate.load_duration))
    return eng


def measure(s: Scenario, bonds: bool, threads: int, steps: int) -> dict:
    eng = build(s, bonds, threads)
    eng.advance(10)  # compiled and warm
    t0 = time.perf_counter()
    c0 = time.process_time()
    eng.advance(steps)
    seconds = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n = eng.n_particles
    return {"particles": n, "contacts": len(eng.contacts()), "bonds": eng.bond_tally()[0], "steps": steps,
            "threads": threads, "seconds": round(seconds, 4), "dt_s": eng.dt,
            "particle_steps_per_s": n * steps / seconds, "ns_per_particle_step": 1e9 * seconds / (n * steps),
            # CPU seconds of this process (all threads): on a loaded machine the wall time
            # includes waiting for a core; cpu time per particle-step is the work itself
            "cpu_seconds": round(cpu, 4), "cpu_ns_per_particle_step": 1e9 * cpu / (n * steps),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--no-bonds", action="store_true", help="the main figure without bonds")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--no-scaling", action="store_true")
    args = ap.parse_args(argv)
    base = scaled_scenario(load_scenario("paper"), 1.0)
    threads = numba.config.NUMBA_NUM_THREADS
    bonds = not args.no_bonds
    result = measure(base, bonds, threads, args.steps)
    result["reference_1_thread"] = measure(base, bonds, 1, args.steps)
    result["speedup_vs_1_thread"] = result["particle_steps_per_s"] / result["reference_1_thread"]["particle_steps_per_s"]
    other = measure(base, not bonds, threads, args.steps)
    result["bonds_off" if bonds else "bonds_on"] = other
    anchor = "yade_bonded" if bonds else "liggghts_2_ranks"
    result["vs_anchor"] = {anchor: result["particle_steps_per_s"] / ANCHORS[anchor]}
    if bonds:
        result["vs_anchor"]["liggghts_2_ranks (bonds off)"] = other["particle_steps_per_s"] / ANCHORS["liggghts_2_ranks"]
    if not args.no_scaling:
        result["scaling"] = []
        for f in (2.0, 4.0):
            steps = max(200, int(args.steps / f**2))
            result["scaling"].append({"factor_particles": f**2, **measure(scaled_scenario(base, f), bonds, threads, steps)})
    result["threading_layer"] = numba.threading_layer()
    result["note"] = "shared 2-core machine: figures vary +-20% or more; compare within one run"
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
