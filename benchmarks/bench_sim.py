"""Speed of the DEM engine on a paper-size bonded slope pile (issues 3 and 12).

Builds its own dense pile (a hex lattice of the scenario's grains carved to a slope profile,
bottom/side layer fixed, bonded where touching) so the figure does not depend on the packing
cache, lets it settle briefly, then times ``Engine.advance`` with the plate moving down onto
the flat top. Two piles (``--pile``): ``lattice``, the paper scenario's own profile (1357
grains), and ``paper``, the paper's 1637 grains (the same box and face with the crest moved
right until the lattice holds 1637 grains; the anchors below were measured on 1637 spheres).

``--layers omp,workqueue,tbb`` runs the whole measurement once per numba threading layer, each
in its own process (a process can start only one layer), one after the other, and prints a
table of the ratios; a layer that cannot start is reported with numba's reason. Each run also
times an empty parallel region (the fixed cost a step pays twice). Reported: particle-steps per second with bonds (the YADE
comparison) and without (``--no-bonds``, the LIGGGHTS comparison), on all threads and on one
thread (the reference, same run), and a scaling table at 4x and 16x the particles (box and
pile scaled by 2x and 4x) -- the cost per particle-step should stay flat (cell/Verlet list).

Timing on a shared machine is noisy (+-20% or worse): compare ratios within one run.

Usage: ``python benchmarks/bench_sim.py [--json] [--no-bonds] [--steps N] [--no-scaling]
[--pile lattice|paper|both] [--layers omp,workqueue,tbb]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import replace

import numba
import numpy as np

from sim.engine import Engine, PlateMotion
from sim.scenario import Scenario, load_scenario

#: the issue's anchors (2-core machine, 1637 grains, dt = 5e-7 s), particle-steps/s
ANCHORS = {"liggghts_serial": 5.5e6, "liggghts_2_ranks": 1.0e7, "yade": 1.5e6, "yade_bonded": 1.0e6,
           # issue 12: LIGGGHTS 3.8 on 2 MPI ranks at its best; YADE bonded
           "liggghts_best_2_ranks": 1.41e7, "yade_bonded_12": 0.98e6}
PAPER_GRAINS = 1637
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


def paper_size_scenario(base: Scenario, grains: int = PAPER_GRAINS) -> Scenario:
    """``base`` with the crest moved right until its hex lattice holds at least ``grains``
    grains (1 mm steps, then back 1 mm and 0.1 mm steps); :func:`pile` then drops the surplus
    (one or two surface grains)."""
    s = base
    for step in (1e-3, 1e-4):
        while len(hex_pile(s)[0]) < grains:
            s = replace(s, pile=replace(s.pile, crest_x=s.pile.crest_x + step))
        if step > 1e-4 and s is not base:
            s = replace(s, pile=replace(s.pile, crest_x=s.pile.crest_x - step))
    return s


def pile(s: Scenario, grains: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hex_pile`, cut to ``grains`` by dropping the grains nearest the surface."""
    pos, radii, fixed = hex_pile(s)
    if grains is not None and len(pos) > grains:
        depth = np.array([s.surface_y(x) for x in pos[:, 0]]) - pos[:, 1]
        keep = np.sort(np.argsort(-depth, kind="stable")[:grains])
        pos, radii, fixed = pos[keep], radii[keep], fixed[keep]
    return pos, radii, fixed


def build(s: Scenario, bonds: bool, threads: int, grains: int | None = None) -> Engine:
    pos, radii, fixed = pile(s, grains)
    eng = Engine(s, pos, radii, fixed=fixed, threads=threads)
    if bonds:
        eng.form_bonds(s.pile.bond_gap)
    eng.advance(1000)  # let gravity load the contacts
    top = float(np.max(pos[:, 1] + radii))
    eng.set_plate(PlateMotion(x_center=s.plate.x, y_bottom0=top, width=s.plate.width, speed=s.plate.speed,
                              load_duration=s.plate.load_duration))
    return eng


def measure(s: Scenario, bonds: bool, threads: int, steps: int, grains: int | None = None) -> dict:
    eng = build(s, bonds, threads, grains)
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


def measure_auto(s: Scenario, bonds: bool, steps: int, grains: int | None = None, chunk: int = 500) -> dict:
    """The engine's default (threads chosen by timing), advanced ``chunk`` steps at a time as a
    run advances frame by frame; reports the speed and what the chooser settled on."""
    eng = build(s, bonds, None, grains)
    eng.advance(10)
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        eng.advance(min(chunk, steps - done))
        done += min(chunk, steps - done)
    seconds = time.perf_counter() - t0
    n = eng.n_particles
    chooser = eng._chooser
    return {"particles": n, "steps": steps, "chunk": chunk, "seconds": round(seconds, 4),
            "particle_steps_per_s": n * steps / seconds, "threads_chosen": eng.threads,
            "chooser_ns_per_particle_step": ({str(k): (None if v is None else round(1e9 * v / n, 1))
                                              for k, v in chooser.cost.items()} if chooser else None),
            "load_average_1min": round(os.getloadavg()[0], 2)}


@numba.njit(parallel=True, cache=True)
def _empty_region(a):
    for i in numba.prange(a.shape[0]):
        a[i] += 1.0


def region_cost_us(threads: int, repeat: int = 2000) -> float:
    """Median wall time of a parallel region over 2 floats on ``threads`` threads, us."""
    a = np.zeros(2)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        _empty_region(a)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            _empty_region(a)
            times.append(time.perf_counter() - t0)
    finally:
        numba.set_num_threads(before)
    return round(1e6 * float(np.median(times)), 2)


def measure_pile(base: Scenario, grains: int | None, bonds: bool, steps: int, scaling: bool) -> dict:
    """All threads, one thread and the other bond setting on one pile, plus the scaling table."""
    threads = numba.config.NUMBA_NUM_THREADS
    result = measure(base, bonds, threads, steps, grains)
    result["reference_1_thread"] = measure(base, bonds, 1, steps, grains)
    result["speedup_vs_1_thread"] = result["particle_steps_per_s"] / result["reference_1_thread"]["particle_steps_per_s"]
    other = measure(base, not bonds, threads, steps, grains)
    result["bonds_off" if bonds else "bonds_on"] = other
    other_1 = measure(base, not bonds, 1, steps, grains)
    result[("bonds_off" if bonds else "bonds_on") + "_1_thread"] = other_1
    result["auto"] = measure_auto(base, bonds, steps, grains)
    anchor = "yade_bonded" if bonds else "liggghts_2_ranks"
    result["vs_anchor"] = {anchor: result["particle_steps_per_s"] / ANCHORS[anchor]}
    on, off = (result, other) if bonds else (other, result)
    result["vs_anchor"]["liggghts_best_2_ranks (bonds off)"] = off["particle_steps_per_s"] / ANCHORS["liggghts_best_2_ranks"]
    result["vs_anchor"]["yade_bonded_12 (bonds on)"] = on["particle_steps_per_s"] / ANCHORS["yade_bonded_12"]
    if scaling:
        result["scaling"] = []
        for f in (2.0, 4.0):
            steps_f = max(200, int(steps / f**2))
            result["scaling"].append({"factor_particles": f**2, **measure(scaled_scenario(base, f), bonds, threads, steps_f)})
    return result


def one_layer(args) -> dict:
    """The measurement in this process (on whichever layer numba starts here)."""
    from sim.kernels.layer import active_layer
    base = scaled_scenario(load_scenario("paper"), 1.0)
    bonds = not args.no_bonds
    result = {"threading_layer": active_layer(), "num_threads": numba.config.NUMBA_NUM_THREADS,
              "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
              "gomp_spincount": os.environ.get("GOMP_SPINCOUNT"),
              "load_average_1min_start": round(os.getloadavg()[0], 2),
              "empty_region_us": {"1_thread": region_cost_us(1),
                                  f"{numba.config.NUMBA_NUM_THREADS}_threads": region_cost_us(numba.config.NUMBA_NUM_THREADS)}}
    piles = ("lattice", "paper") if args.pile == "both" else (args.pile,)
    for name in piles:
        if name == "lattice":
            result["lattice"] = measure_pile(base, None, bonds, args.steps, not args.no_scaling)
        else:
            paper = paper_size_scenario(base)
            result["paper"] = measure_pile(paper, PAPER_GRAINS, bonds, args.steps, False)
            result["paper"]["crest_x_mm"] = round(paper.pile.crest_x * 1e3, 2)
    # the layer really used by the engine's runs (a user's NUMBA_THREADING_LAYER may differ)
    result["threading_layer"] = numba.threading_layer()
    result["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    result["note"] = "shared 2-core machine: figures vary +-20% or more; compare within one run"
    return result


def layers_table(runs: dict) -> list[str]:
    """One line per layer and pile: particle-steps/s (1e6) with all threads and one thread."""
    lines = [f"{'layer':10} {'pile':8} {'grains':>6} {'bonds on, N thr':>15} {'bonds on, 1 thr':>15} "
             f"{'main, auto (thr)':>16} {'bonds off, N thr':>16} {'bonds off, 1 thr':>16} {'region us (1/N)':>16} {'load':>10}"]
    for layer, r in runs.items():
        if "error" in r:
            lines.append(f"{layer:10} unavailable: {r['error']}")
            continue
        reg = "/".join(str(v) for v in r["empty_region_us"].values())
        for name in ("lattice", "paper"):
            if name not in r:
                continue
            p = r[name]
            bonds_on = "bonds_on" not in p  # the main figure is bonds on unless --no-bonds
            on, on1 = (p, p["reference_1_thread"]) if bonds_on else (p["bonds_on"], p["bonds_on_1_thread"])
            off, off1 = (p["bonds_off"], p["bonds_off_1_thread"]) if bonds_on else (p, p["reference_1_thread"])
            f = lambda d: f"{d['particle_steps_per_s'] / 1e6:.2f}"
            auto = f"{f(p['auto'])} ({p['auto']['threads_chosen']})"
            lines.append(f"{layer:10} {name:8} {p['particles']:>6} {f(on):>15} {f(on1):>15} {auto:>16} "
                         f"{f(off):>16} {f(off1):>16} {reg:>16} "
                         f"{r['load_average_1min_start']:>4}-{r['load_average_1min_end']:<5}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--no-bonds", action="store_true", help="the main figure without bonds")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--pile", choices=("lattice", "paper", "both"), default="both")
    ap.add_argument("--layers", default="", help="comma-separated numba layers, each run in its own process")
    args = ap.parse_args(argv)
    if not args.layers:
        result = one_layer(args)
    else:
        result = {"layers": {}}
        passed = [a for a in (argv if argv is not None else sys.argv[1:])]
        child = []
        skip = False
        for a in passed:  # the same options minus --layers, plus --json
            if skip:
                skip = False
                continue
            if a == "--layers":
                skip = True
                continue
            if a.startswith("--layers=") or a == "--json":
                continue
            child.append(a)
        for layer in args.layers.split(","):
            # "omp-spin": OpenMP with GNU OpenMP's default wait (spin 300000 times, then
            # sleep), which sim.kernels.layer replaces by a passive wait, for comparison
            env = {**os.environ, "NUMBA_THREADING_LAYER": layer.split("-")[0]}
            if layer == "omp-spin":
                env.pop("OMP_WAIT_POLICY", None)
                env["GOMP_SPINCOUNT"] = "300000"
            proc = subprocess.run([sys.executable, __file__, *child, "--json"], env=env,
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
                result["layers"][layer] = {"error": last}
            else:
                result["layers"][layer] = json.loads(proc.stdout.strip().splitlines()[-1])
        result["table"] = layers_table(result["layers"])
    if args.json:
        print(json.dumps(result))
    elif "table" in result:
        print("\n".join(result["table"]))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
