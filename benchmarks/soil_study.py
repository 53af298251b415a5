"""Score sweeps of the soil-model study (docs/calibration.md) on the paper's claims.

Every run of one or more ``slopewatch sweep`` folders is replayed with the committed replay
code (the same monitor, detector defaults, crack measure and probe E readings as
``slopewatch validate``), then the runs are grouped by setting -- every swept parameter but
``seed`` and ``plate.position`` -- and each setting is scored on the claims of the soil-model
issue:

* ``slip_abc``: A, B, C slip (a crack from under the plate to the face, and the face slid);
* ``d_quiet``: D neither slips nor alarms;
* ``runout_le20``: A-C slips whose face slid at most 20 mm (the slip comes to rest);
* ``e_rest_02``: A-C runs whose probe E (followed grains) is at rest within 0.2 s of the
  plate stopping;
* ``angles_ordered`` / ``alarms_ordered``: seeds with A > B > C slip angles / A < B < C alarm
  onsets; ``angle_med_X``: median slip angle at X (paper 63/40/31 deg);
* ``near_peak_bin`` / ``near_peak_followed``: A-C runs whose alarm onset is within 0.01 s of
  E's downward peak, E read as a fixed bin / as followed grains (``near_up_*``: the upward
  peak, reported beside it);
* ``ii_degree_falls`` / ``ii_clustering_rises`` / ``ii_aspl_up``: A-C runs where zone II's
  average degree fell and clustering rose from the first to the last frame, and where the
  alarm's jump in the average shortest path went up.

Shares are "passed of counted". Nothing is fitted here: the detector and the slip measure run
with their defaults.

Usage::

    python benchmarks/soil_study.py SWEEP_DIR [SWEEP_DIR ...] --out DIR [--workers 2]

writes ``DIR/runs.parquet`` (one row per run), ``DIR/settings.parquet`` (one per setting),
``DIR/settings.md`` and one figure per swept lever (each claim's share against the lever).
Replays are cached beside the logs (``<log>.score.json``) and redone when the log changes.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import statistics
import sys
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from replay.studies.validate import PAPER, REST_AFTER_STOP_S as REST_AFTER_STOP, RUNOUT_MM  # noqa: E402

TOL = 0.01  # s, the paper's "error is less than 0.01 s" (validate's default tolerance)
PAPER_ANGLE = {p: PAPER[p]["slip_angle_deg"] for p in ("A", "B", "C")}
GROUPING_EXCLUDED = ("seed", "plate.position", "params_id")


def score_log(log: str) -> dict:
    """Replay one log and return its score row (cached in ``<log>.score.json``)."""
    from replay.session import replay_log

    path = Path(log)
    cache = path.with_suffix(".score.json")
    stamp = [path.stat().st_size, path.stat().st_mtime_ns, _code_stamp()]
    if cache.exists():
        try:
            d = json.loads(cache.read_text())
            if d.get("_stamp") == stamp:
                return d
        except (OSError, ValueError):
            pass
    j = replay_log(path).to_dict()
    j["_stamp"] = stamp
    tmp = cache.with_suffix(".tmp")
    tmp.write_text(json.dumps(j))
    os.replace(tmp, cache)
    return j


def _code_stamp() -> str:
    from sim.packing import code_text

    root = Path(__file__).resolve().parents[1]
    import hashlib

    h = hashlib.sha256()
    # every module a replay runs (subpackages too: replay/studies, monitor/detectors)
    for p in sorted((root / "replay").rglob("*.py")) + sorted((root / "monitor").rglob("*.py")):
        h.update(code_text(p))
    return h.hexdigest()[:12]


def _share(flags) -> tuple[int, int]:
    flags = [f for f in flags if f is not None]
    return sum(bool(f) for f in flags), len(flags)


def _fmt(pair: tuple[int, int]) -> str:
    return f"{pair[0]}/{pair[1]}"


def score_setting(runs: list[dict]) -> dict:
    """The claims' shares over one setting's runs (module docstring)."""
    by_pos = defaultdict(list)
    for r in runs:
        by_pos[r["position"]].append(r)
    abc = [r for p in "ABC" for r in by_pos[p]]
    slipped = [r for r in abc if r.get("slip_angle_deg") is not None]
    out = {
        "runs": len(runs),
        "errors": sum(1 for r in runs if r.get("error")),
        "slip_abc": _share(r.get("slip_angle_deg") is not None for r in abc),
        "d_quiet": _share(r.get("slip_angle_deg") is None and r.get("alarm_time_s") is None for r in by_pos["D"]),
        "runout_le20": _share((r.get("slide_mm") or 0.0) <= RUNOUT_MM for r in slipped),
        "e_rest_02": _share(r.get("e_followed_rest_after_plate_stop_s") is not None
                            and r["e_followed_rest_after_plate_stop_s"] <= REST_AFTER_STOP for r in abc),
    }
    for mode in ("bin", "followed"):
        for peak in ("down", "up"):
            key = f"alarm_minus_e_{mode}_{peak}_s"
            name = f"near_{'peak' if peak == 'down' else 'up'}_{mode}"
            out[name] = _share(r.get(key) is not None and abs(r[key]) <= TOL for r in abc)
    seeds = sorted({r["seed"] for r in runs})
    ang_ok = alarm_ok = counted = 0
    for s in seeds:
        row = {p: next((r for r in by_pos[p] if r["seed"] == s), None) for p in "ABC"}
        if any(v is None for v in row.values()):
            continue
        counted += 1
        a = [row[p].get("slip_angle_deg") for p in "ABC"]
        t = [row[p].get("alarm_time_s") for p in "ABC"]
        ang_ok += all(v is not None for v in a) and a[0] > a[1] > a[2]
        alarm_ok += all(v is not None for v in t) and t[0] < t[1] < t[2]
    out["angles_ordered"] = (ang_ok, counted)
    out["alarms_ordered"] = (alarm_ok, counted)
    for p in "ABC":
        angles = [r["slip_angle_deg"] for r in by_pos[p] if r.get("slip_angle_deg") is not None]
        out[f"angle_med_{p}"] = statistics.median(angles) if angles else None
        times = [r["alarm_time_s"] for r in by_pos[p] if r.get("alarm_time_s") is not None]
        out[f"alarm_med_{p}"] = statistics.median(times) if times else None
    out["ii_degree_falls"] = _share(None if r.get("alarm_region_avg_degree_change") is None
                                  else r["alarm_region_avg_degree_change"] < 0 for r in abc)
    out["ii_clustering_rises"] = _share(None if r.get("alarm_region_clustering_change") is None
                                      else r["alarm_region_clustering_change"] > 0
                                        for r in abc)
    out["ii_aspl_up"] = _share(None if r.get("alarm_direction") is None else r["alarm_direction"] == "increase"
                               for r in abc)
    runouts = [r.get("slide_mm") for r in slipped if r.get("slide_mm") is not None]
    out["slide_med_mm"] = statistics.median(runouts) if runouts else None
    for p in "AD":  # the bearing capacity near and far from the crest
        forces = [r["plate_peak_force_n"] for r in by_pos[p] if r.get("plate_peak_force_n") is not None]
        out[f"plate_force_med_{p}"] = statistics.median(forces) if forces else None
    return out


SHARES = ("slip_abc", "d_quiet", "runout_le20", "e_rest_02", "angles_ordered", "alarms_ordered",
          "near_peak_bin", "near_peak_followed", "near_up_bin", "near_up_followed",
          "ii_degree_falls", "ii_clustering_rises", "ii_aspl_up")


def collect(sweeps: list[Path], workers: int) -> tuple[list[dict], list[str]]:
    import pyarrow.parquet as pq

    rows, params = [], []
    for sweep in sweeps:
        table = pq.read_table(sweep / "sweep.parquet").to_pylist()
        for r in table:
            for k in r:
                if k in ("params_id",) or k in params:
                    continue
                if k.startswith(("material.", "bond.", "pile.", "plate.", "run.", "packing.", "probe_e.")) \
                        or k in ("seed", "strength_reduction"):
                    params.append(k)
            rows.append((sweep, r))
    logs = [str(sweep / "runs" / f"{r['run_key']}.mcap") if r.get("run_key") else None for sweep, r in rows]
    todo = [lg for lg in logs if lg and Path(lg).exists()]
    scored = {}
    with ProcessPoolExecutor(workers) as pool:
        for lg, j in zip(todo, pool.map(score_log, todo)):
            scored[lg] = j
            print(f"  scored {Path(lg).name}", file=sys.stderr, flush=True)
    out = []
    for (sweep, r), lg in zip(rows, logs):
        # a lever another sweep varied and this one did not: its value in the run's scenario
        base = {k: r[k] if r.get(k) is not None else _lever_in_log(lg, k) for k in params}
        base["position"] = r.get("plate.position") or r.get("plate_position")
        base["sweep"] = sweep.name
        j = scored.get(lg, {})
        out.append({**base, **{k: v for k, v in j.items() if not k.startswith("_") and k not in base},
                    "error": r.get("error") or j.get("error")})
    return out, params


def _lever_in_log(log: str | None, key: str):
    from sim.scenario import toml_value

    scenario = _log_scenario(log) if log and Path(log).exists() else None
    return None if scenario is None else toml_value(scenario, key)


@functools.lru_cache(maxsize=None)
def _log_scenario(log: str):
    """A log's scenario, read once however many levers are asked of it."""
    from sim.log import open_log
    from sim.scenario import Scenario

    with open_log(log) as lg:
        return Scenario.from_dict(lg.scenario, log)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--workers", type=int, default=1)
    a = ap.parse_args()
    import pyarrow as pa
    import pyarrow.parquet as pq

    runs, params = collect(a.sweeps, a.workers)
    a.out.mkdir(parents=True, exist_ok=True)
    cols = sorted({k for r in runs for k in r})
    pq.write_table(pa.table({c: [_plain(r.get(c)) for r in runs] for c in cols}), a.out / "runs.parquet")
    levers = [p for p in params if p not in GROUPING_EXCLUDED]
    groups = defaultdict(list)
    for r in runs:
        groups[tuple(r.get(p) for p in levers)].append(r)
    settings = []
    for key, rs in sorted(groups.items(), key=lambda kv: tuple(str(v) for v in kv[0])):
        settings.append({**dict(zip(levers, key)), **score_setting(rs)})
    flat = [{k: (_fmt(v) if isinstance(v, tuple) else v) for k, v in s.items()} for s in settings]
    pq.write_table(pa.table({c: [_plain(s.get(c)) for s in flat] for c in flat[0]}), a.out / "settings.parquet")
    md = settings_markdown(settings, levers)
    (a.out / "settings.md").write_text(md)
    print(md)
    lever_figures(settings, levers, a.out)


def _plain(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def settings_markdown(settings: list[dict], levers: list[str]) -> str:
    head = levers + ["runs", "slips A-C", "D quiet", "slide <= 20 mm", "E rest <= 0.2 s", "angles A/B/C (deg)",
                     "angles ordered", "alarm onsets A/B/C (s, median)", "alarms ordered", "alarm ~ E down (bin)", "alarm ~ E down (followed)",
                     "alarm ~ E up (bin)", "II degree falls", "II clustering rises", "II ASPL up",
                     "plate peak force A/D (N, median)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in settings:
        ang = "/".join("-" if s[f"angle_med_{p}"] is None else f"{s[f'angle_med_{p}']:.0f}" for p in "ABC")
        cells = [str(s[p]) for p in levers] + [str(s["runs"] - s["errors"]) + (f" (+{s['errors']} err)" if s["errors"] else ""),
                 _fmt(s["slip_abc"]), _fmt(s["d_quiet"]), _fmt(s["runout_le20"]), _fmt(s["e_rest_02"]), ang,
                 _fmt(s["angles_ordered"]),
                 "/".join("-" if s[f"alarm_med_{p}"] is None else f"{s[f'alarm_med_{p}']:.2f}" for p in "ABC"),
                 _fmt(s["alarms_ordered"]), _fmt(s["near_peak_bin"]),
                 _fmt(s["near_peak_followed"]), _fmt(s["near_up_bin"]), _fmt(s["ii_degree_falls"]),
                 _fmt(s["ii_clustering_rises"]), _fmt(s["ii_aspl_up"]),
                 "/".join("-" if s[f"plate_force_med_{p}"] is None else f"{s[f'plate_force_med_{p}']:.2g}" for p in "AD")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def lever_figures(settings: list[dict], levers: list[str], folder: Path) -> None:
    """One figure per lever: every claim's share (mean over the other levers' settings)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [s for s in SHARES if not s.startswith("near_up")]
    for lever in levers:
        values = sorted({s[lever] for s in settings}, key=lambda v: (isinstance(v, str), v))
        if len(values) < 2:
            continue
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        colours = matplotlib.colormaps["tab20"].colors
        for n, claim in enumerate(shown):
            ys = []
            for v in values:
                num = sum(s[claim][0] for s in settings if s[lever] == v)
                den = sum(s[claim][1] for s in settings if s[lever] == v)
                ys.append(num / den if den else float("nan"))
            ax.plot(range(len(values)), ys, "os^vD"[n % 5] + "-", color=colours[n % len(colours)], label=claim)
        ax.set_xticks(range(len(values)), [str(v) for v in values])
        ax.set_xlabel(lever)
        ax.set_ylabel("share of runs / seeds passing")
        ax.set_title(f"claims against {lever} (calibration packings)", fontsize="small")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize="x-small", ncols=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        for ext in ("png", "svg"):
            fig.savefig(folder / f"claims_vs_{lever.replace('.', '_')}.{ext}")
        plt.close(fig)


if __name__ == "__main__":
    main()
