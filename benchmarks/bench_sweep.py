"""Wall time of one sweep of quick-scenario runs: serially, on 2 local workers, on a 2-worker
Dask LocalCluster (real scheduler and worker processes on loopback). Prints the times and the
speed-ups; ``--json`` prints one JSON object.

    python benchmarks/bench_sweep.py [--runs 8] [--duration 0.25] [--json]

Every configuration runs the same combinations (plate x positions across the flat top) into
its own folder, so no run is reused between them; the packed pile is built once first and
shared (packing is not what is measured).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def _spec(folder: Path, runs: int, duration: float) -> Path:
    from sim.scenario import load_scenario

    folder.mkdir(parents=True, exist_ok=True)
    s = load_scenario("quick")
    left, right = s.box.x_min + 0.008, s.pile.crest_x - s.plate.width / 2 - 0.001
    xs = [round((left + (right - left) * k / max(1, runs - 1)) * 1e3, 3) for k in range(runs)]
    p = folder / "spec.toml"
    p.write_text(f'scenario = "quick"\n[parameters]\n"plate.x_mm" = {xs}\n"run.duration_s" = [{duration}]\n')
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=0.25, help="simulated s per run (0.25 = a whole quick run)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from sim.packing import load_or_build_pile
    from sim.scenario import load_scenario

    from replay.studies.sweep import load_sweep, run_sweep

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "piles"
        load_or_build_pile(load_scenario("quick"), cache)
        spec = load_sweep(_spec(tmp, args.runs, args.duration))
        # warm-up: load the compiled kernels into this process once, so the serial figure
        # measures runs, not numba's cache load (pool workers pay theirs inside their times)
        run_sweep(load_sweep(_spec(tmp / "warm", 1, args.duration)), tmp / "warm", workers=1, cache_dir=cache)
        times: dict[str, float] = {}
        rows = {}

        t0 = time.perf_counter()
        rows["serial"] = run_sweep(spec, tmp / "serial", workers=1, cache_dir=cache)
        times["serial"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        rows["local_2"] = run_sweep(spec, tmp / "local", workers=2, cache_dir=cache)
        times["local_2"] = time.perf_counter() - t0

        from distributed import LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                          env={"NUMBA_NUM_THREADS": "1"}) as cluster:
            t0 = time.perf_counter()
            rows["dask_2"] = run_sweep(spec, tmp / "dask", scheduler=cluster.scheduler_address, cache_dir=cache)
            times["dask_2"] = time.perf_counter() - t0

    same = all(json.dumps(rows[k], sort_keys=True) == json.dumps(rows["serial"], sort_keys=True) for k in rows)
    out = {
        "runs": args.runs, "simulated_s_per_run": args.duration, "cores": os.cpu_count(),
        "load_average": os.getloadavg()[0],
        "wall_s": {k: round(v, 2) for k, v in times.items()},
        "speedup_local_2": round(times["serial"] / times["local_2"], 2),
        "speedup_dask_2": round(times["serial"] / times["dask_2"], 2),
        "identical_rows": same,
        "failed_runs": sum(1 for r in rows["serial"] if r["error"]),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.runs} quick runs of {args.duration} s: serial {times['serial']:.1f} s, "
              f"2 local workers {times['local_2']:.1f} s ({out['speedup_local_2']}x), "
              f"2-worker Dask LocalCluster {times['dask_2']:.1f} s ({out['speedup_dask_2']}x); "
              f"identical rows: {same}")


if __name__ == "__main__":
    main()
