"""This checkout's DEM engine against another checkout's, interleaved in one process (issue 12).

``python benchmarks/bench_engine_against.py OTHER [--threads N] [--no-bonds] [--rounds R]
[--chunk S] [--json]``, with ``OTHER`` a checkout of slopewatch (e.g. ``git worktree add
/tmp/main main``). Its ``sim/`` package is copied to a temporary folder under the name
``sim_other`` (the engine's modules import one another relatively), so both engines live in
this process on the same numba threading layer. Both start from the paper-size pile of
``bench_sim.py`` (1637 grains; bonded unless ``--no-bonds``), settle 1000 steps and get the
plate moving onto the top, as ``bench_sim.build`` does; then they advance ``chunk`` steps in
turn, the order alternating, ``rounds`` times. Printed: each engine's median particle-steps/s,
the median and range of the per-round speed ratio (this / other), whether the two states are
bit for bit the same after the same steps, the threading layer and the load.

The clock is the process's CPU time with one thread (on a shared machine the wall time of one
thread includes waiting for a core) and the wall time with more (what a user waits for).
A ratio from one run like this holds while the machine's speed drifts; absolute figures do not.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_sim import PAPER_GRAINS, paper_size_scenario, pile, scaled_scenario
from sim.scenario import load_scenario


def other_engine(checkout: Path, into: Path):
    """``(Engine, PlateMotion)`` of the checkout's ``sim`` package, imported as ``sim_other``."""
    src = checkout / "sim"
    if not (src / "engine.py").is_file():
        raise SystemExit(f"{checkout}: no sim/engine.py there (give a slopewatch checkout)")
    shutil.copytree(src, into / "sim_other", ignore=shutil.ignore_patterns("__pycache__"))
    sys.path.insert(0, str(into))
    mod = importlib.import_module("sim_other.engine")
    return mod.Engine, mod.PlateMotion


def started(engine_cls, plate_cls, scenario, pos, radii, fixed, bonds: bool, threads: int):
    """An engine on the pile, bonded, settled 1000 steps, the plate moving onto the top."""
    eng = engine_cls(scenario, pos, radii, fixed=fixed, threads=threads)
    if bonds:
        eng.form_bonds(scenario.pile.bond_gap)
    eng.advance(1000)
    p = scenario.plate
    eng.set_plate(plate_cls(x_center=p.x, y_bottom0=float(np.max(pos[:, 1] + radii)), width=p.width,
                            speed=p.speed, load_duration=p.load_duration))
    eng.advance(10)
    return eng


def same_state(a, b) -> bool:
    sa, sb = a.state(), b.state()
    return all(np.array_equal(sa[k], sb[k]) for k in sa if k in sb)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="another slopewatch checkout")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-bonds", action="store_true")
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--chunk", type=int, default=500, help="steps per engine and round")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from sim.engine import Engine, PlateMotion
    from sim.kernels.layer import active_layer

    layer = active_layer()
    scenario = paper_size_scenario(scaled_scenario(load_scenario("paper"), 1.0))
    pos, radii, fixed = pile(scenario, PAPER_GRAINS)
    bonds = not args.no_bonds
    with tempfile.TemporaryDirectory() as tmp:
        other_cls, other_plate = other_engine(args.other.resolve(), Path(tmp))
        this = started(Engine, PlateMotion, scenario, pos, radii, fixed, bonds, args.threads)
        other = started(other_cls, other_plate, scenario, pos, radii, fixed, bonds, args.threads)
        clock = time.process_time if args.threads == 1 else time.perf_counter
        seconds = {"this": [], "other": []}
        load_start = os.getloadavg()[0]
        for r in range(args.rounds):
            order = (("this", this), ("other", other)) if r % 2 == 0 else (("other", other), ("this", this))
            for name, eng in order:
                t0 = clock()
                eng.advance(args.chunk)
                seconds[name].append(clock() - t0)
        identical = same_state(this, other)
    n = len(pos)
    ratios = np.array(seconds["other"]) / np.array(seconds["this"])
    speed = {k: n * args.chunk / float(np.median(v)) for k, v in seconds.items()}
    result = {"other": str(args.other), "threading_layer": layer, "threads": args.threads,
              "clock": "cpu" if args.threads == 1 else "wall", "bonds": bonds, "particles": n,
              "rounds": args.rounds, "chunk_steps": args.chunk,
              "particle_steps_per_s": {k: round(v) for k, v in speed.items()},
              "ratio_this_over_other": {"median": round(float(np.median(ratios)), 3),
                                        "min": round(float(ratios.min()), 3),
                                        "max": round(float(ratios.max()), 3)},
              "states_bit_identical": identical,
              "load_average_1min": [round(load_start, 2), round(os.getloadavg()[0], 2)]}
    if args.json:
        print(json.dumps(result))
    else:
        r = result["ratio_this_over_other"]
        print(f"{layer}, {args.threads} thread(s), bonds {'on' if bonds else 'off'}, {n} grains, "
              f"{args.rounds} x {args.chunk} steps each ({result['clock']} clock), load "
              f"{result['load_average_1min'][0]}-{result['load_average_1min'][1]}:")
        print(f"  this {speed['this'] / 1e6:.2f}e6, other {speed['other'] / 1e6:.2f}e6 particle-steps/s "
              f"(medians); this/other {r['median']:.3f} [{r['min']:.3f}, {r['max']:.3f}]; "
              f"states bit for bit the same: {identical}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
