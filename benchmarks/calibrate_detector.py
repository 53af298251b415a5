"""Detector calibration on runs that are not validation runs: the ``quick`` scenario (half-size
pile) at plate positions between and beyond its named ones, several packings, and piles at
rest.

Every run is simulated once (or taken from the run cache), replayed once through the monitor,
and region II's average-shortest-path series is then fed to :class:`monitor.detectors.
JumpDetector` with each candidate setting (the detector is causal and sees only that series,
so this is exactly what the online monitor would have done). A run's truth comes from the
physics, not from the detector: it *failed* when a crack of broken bonds ran from under the
plate to the face and the face slid along it (:func:`replay.response.crack_surface`); it is
*quiet* when it is a pile at rest, or a loaded run without any bond-break burst. Scored per
setting:

* hits: failed runs that alarmed, and the alarm onset minus the bond-break burst (the network
  event the alarm should mark);
* misses: failed runs without an alarm;
* false alarms: quiet runs that alarmed;
* alarms on runs that neither failed nor stayed quiet (bonds broke under the plate, no slip):
  counted apart -- the network of region II did change there, but the paper would call an
  alarm without a slip false.

    python benchmarks/calibrate_detector.py --seeds 1,2,3,4,5 --x-mm=-17.5,-27.5,-37.5,-45 --workers 2

Results and the chosen defaults: docs/monitor.md ("Detector defaults").
"""

from __future__ import annotations

import argparse
import itertools
import json
import math

import numpy as np

#: Candidate settings: every combination is scored; the defaults are one of them.
GRID = {"threshold": (4.0, 6.0, 8.0), "hold": (2, 3, 5), "warmup": (5, 10), "min_relative_scale": (0.005, 0.01, 0.02)}


def runs(seeds, xs_mm, workers):
    from replay.studies.batch import executor
    from replay.studies.batch import ensure_runs
    from replay.studies.validate import REST, position_scenarios
    from sim.packing import load_or_build_pile
    from sim.scenario import load_scenario

    base = load_scenario("quick")
    for seed in seeds:  # pack each pile once, before any parallel run needs it
        load_or_build_pile(base.with_overrides(seed=seed))
    scenarios = position_scenarios(base, [f"{x}" for x in xs_mm] + [REST], seeds)
    with executor(workers, None) as pool:
        return ensure_runs(scenarios, pool=pool)


def series(outcome):
    """(t, region II avg_shortest_path, truth, burst time) of one run."""
    from replay.session import replay_log

    r = replay_log(outcome.log)
    m = r.metrics.to_pydict()
    sel = [k for k, name in enumerate(m["region"]) if name == "II"]
    t = np.array([m["t"][k] for k in sel])
    v = np.array([m["avg_shortest_path"][k] for k in sel], dtype=float)
    j = r.to_dict()
    burst = j["break_burst_time_s"]
    if r.scenario.plate.speed == 0.0 or burst is None:
        truth = "quiet"
    elif r.slip is not None:
        truth = "failed"
    else:
        truth = "crushed"
    label = "rest" if r.scenario.plate.speed == 0.0 else f"{r.scenario.plate.x * 1e3:.1f}"
    return {"x": label, "seed": r.scenario.seed, "t": t, "v": v, "truth": truth, "burst": burst,
            "slip_deg": j["slip_angle_deg"], "e_peak": j["e_peak_time_s"]}


def onset(t, v, **kw):
    from monitor.detectors import JumpDetector

    det = JumpDetector(**kw)
    for ti, vi in zip(t, v):
        det.update(float(ti), float(vi))
        if det.alarm is not None:
            return det.alarm.onset_time
    return None


def score(cases, **kw):
    hit, miss, false, crushed, lag = 0, 0, 0, 0, []
    for c in cases:
        a = onset(c["t"], c["v"], **kw)
        if c["truth"] == "failed":
            if a is None:
                miss += 1
            else:
                hit += 1
                lag.append(a - c["burst"])
        elif c["truth"] == "quiet" and a is not None:
            false += 1
        elif c["truth"] == "crushed" and a is not None:
            crushed += 1
    lag = np.abs(lag)
    return {**kw, "hits": hit, "misses": miss, "false_alarms": false, "alarms_on_crushed": crushed,
            "median_abs_onset_minus_burst_s": float(np.median(lag)) if lag.size else None,
            "within_10ms_of_burst": int(np.sum(lag <= 0.010))}


def _f(v):
    return "-" if v is None else f"{v:.4f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--x-mm", default="-17.5,-27.5,-37.5,-45")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    xs = [float(x) for x in args.x_mm.split(",")]
    outcomes = runs(seeds, xs, args.workers)
    errors = [f"x {o.scenario.plate.x * 1e3:.1f} mm seed {o.scenario.seed}: {o.error}" for o in outcomes if o.error]
    cases = [series(o) for o in outcomes if not o.error]
    from monitor.detectors import JumpDetector

    default = JumpDetector()
    defaults = {k: getattr(default, k) for k in GRID}
    names = list(GRID)
    table = [score(cases, **dict(zip(names, combo))) for combo in itertools.product(*GRID.values())]
    runs_out = [{"x_mm": c["x"], "seed": c["seed"], "truth": c["truth"], "burst_s": c["burst"],
                 "slip_angle_deg": c["slip_deg"], "e_peak_s": c["e_peak"],
                 "default_alarm_onset_s": onset(c["t"], c["v"])} for c in cases]
    out = {"runs": runs_out, "defaults": score(cases, **defaults), "grid": table,
           "failed": sum(c["truth"] == "failed" for c in cases), "quiet": sum(c["truth"] == "quiet" for c in cases),
           "crushed": sum(c["truth"] == "crushed" for c in cases), "errors": errors}
    if args.json:
        print(json.dumps(out))
        return
    print(f"{len(cases)} runs: {out['failed']} failed, {out['quiet']} quiet, {out['crushed']} crushed only")
    for e in errors:
        print(f"  not scored: {e}")
    for r in runs_out:
        f = lambda v: "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))
        print(f"  x {r['x_mm']:>6s} seed {r['seed']}: {r['truth']:8s} burst {f(r['burst_s'])} "
              f"slip {f(r['slip_angle_deg'])} E peak {f(r['e_peak_s'])} alarm {f(r['default_alarm_onset_s'])}")
    print("setting -> hits / misses / false alarms / alarms on crushed, median |onset - burst| s, within 10 ms")
    for row in sorted(table, key=lambda r: (r["false_alarms"], r["misses"], r["median_abs_onset_minus_burst_s"] or math.inf)):
        mark = " <- defaults" if all(row[k] == defaults[k] for k in names) else ""
        print(f"  {', '.join(f'{k}={row[k]}' for k in names)}: {row['hits']} / {row['misses']} / "
              f"{row['false_alarms']} / {row['alarms_on_crushed']}, {_f(row['median_abs_onset_minus_burst_s'])}, "
              f"{row['within_10ms_of_burst']}{mark}")


if __name__ == "__main__":
    main()
