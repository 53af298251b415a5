"""Calibration runs of the slope scenario: plate at A-D, macro response per run.

Runs :func:`sim.run.run_scenario` for each plate position (the pile is packed once and reused)
and prints, per position: the E probe's downward peak (time, m/s), the plate force peak (time,
N, plate travel), bonds broken, the sliding mass to the slope side of the plate (grains moved
more than ``--slip-mm``) and the slip-surface angle (:func:`replay.response.crack_surface`).
With ``--png`` it also draws the displacement field of each run for a look by eye.

    NUMBA_NUM_THREADS=1 python benchmarks/calibrate_slope.py --scenario paper A B C D \
        --set bond.strength_scale=0.01 --json

Long: a paper run is ~1e9 particle-steps. Results and what was tried: docs/calibration.md.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def apply_settings(scenario, settings: list[str]):
    """``section.field=value`` overrides in SI (e.g. ``plate.speed=0.004``)."""
    for item in settings:
        key, _, value = item.partition("=")
        section, _, name = key.partition(".")
        if not name:
            scenario = replace(scenario, **{section: type(getattr(scenario, section))(float(value))})
            continue
        sub = getattr(scenario, section)
        scenario = replace(scenario, **{section: replace(sub, **{name: float(value)})})
    scenario.validate("--set")
    return scenario


#: E probe speed that counts as "moving" for the slip onset / end times, m/s
ONSET_SPEED = 0.01


def _probe(first, scenario):
    from sim.run import probe_members

    return probe_members(scenario, first.particles.x, first.particles.y)


def slip_base_angle(first, d: np.ndarray, edge: float, scenario, min_disp: float) -> float | None:
    """Angle of the base of the sliding mass: per one-grain column to the slope side of the
    plate, the lowest grain (in the first frame) that moved more than ``min_disp``; a straight
    line through those points from the plate edge to where they meet the face. None when fewer
    than 3 columns moved."""
    x, y = first.particles.x, first.particles.y
    dcol = scenario.pile.particle_diameter
    pts = []
    for x0 in np.arange(edge, scenario.toe_x, dcol):
        col = (x >= x0) & (x < x0 + dcol)
        moved = col & (d > min_disp)
        if not moved.any():
            break  # the sliding mass ends at the first column with nothing moving
        low = y[moved].min()
        # the base is not the face: stop once the lowest moved grain is on the surface
        if low > scenario.surface_y(float(x0 + dcol / 2)) - 1.5 * dcol:
            break
        pts.append((x0 + dcol / 2, low))
    if len(pts) < 3:
        return None
    p = np.array(pts)
    slope = np.polyfit(p[:, 0], p[:, 1], 1)[0]
    return float(math.degrees(math.atan(abs(slope))))


def analyse(log_path: Path, scenario, slip_mm: float) -> dict:
    from replay.response import crack_surface, slip_surface
    from sim.frame import BondBreak, Frame, PlateSample, ProbeSample, RunEnd
    from sim.log import open_log

    with open_log(log_path) as log:
        records = list(log.records())
    frames = [r for r in records if isinstance(r, Frame)]
    probes = [r for r in records if isinstance(r, ProbeSample)]
    plates = [r for r in records if isinstance(r, PlateSample)]
    breaks = [r for r in records if isinstance(r, BondBreak)]
    end = records[-1]
    t = np.array([p.t for p in probes])
    vy = np.array([p.vy for p in probes])
    vx = np.array([p.vx for p in probes])
    k = int(np.argmin(vy))
    fy = np.array([p.fy for p in plates])
    kf = int(np.argmax(fy))
    edge = scenario.plate.x + scenario.plate.width / 2
    first, last = frames[0], frames[-1]
    d = np.hypot(last.particles.x - first.particles.x, last.particles.y - first.particles.y)
    right = first.particles.x > edge
    crack = crack_surface(breaks, first, last, scenario)
    # the displacement chord alone (no crest-drop condition), as read off a displacement picture
    chord = slip_surface(first, last, scenario, min_displacement=slip_mm * 1e-3, min_crest_drop=-math.inf)
    moving = np.flatnonzero(np.hypot(vx, vy) > ONSET_SPEED)
    base_angle = slip_base_angle(first, d, edge, scenario, slip_mm * 1e-3)
    return {
        "position": scenario.plate.position or f"{scenario.plate.x * 1e3:g}mm",
        "status": end.status if isinstance(end, RunEnd) else "no end",
        "e_peak_down_vy_mm_s": float(vy[k]) * 1e3, "e_peak_down_t_s": float(t[k]),
        "e_peak_up_vy_mm_s": float(vy.max()) * 1e3, "e_peak_up_t_s": float(t[int(np.argmax(vy))]),
        "e_peak_speed_mm_s": float(np.hypot(vx, vy).max()) * 1e3,
        "plate_peak_fy_n": float(fy[kf]), "plate_peak_t_s": float(plates[kf].t),
        "plate_travel_at_peak_mm": float(plates[0].y - plates[kf].y) * 1e3,
        "bonds_broken": len(breaks),
        "bonds_broken_tension": sum(b.mode == "tension" for b in breaks),
        "sliding_grains_slope_side": int(((d > slip_mm * 1e-3) & right).sum()),
        "runout_grains_5mm": int(((d > 5e-3) & right).sum()),
        "max_displacement_slope_side_mm": float(d[right].max()) * 1e3 if right.any() else 0.0,
        "slip_angle_deg": None if crack is None else float(crack.angle_deg),
        "slide_mm": None if crack is None else float(crack.slide) * 1e3,
        "slip_base_angle_deg": base_angle,
        "slip_chord_angle_deg": None if chord is None else float(chord.angle_deg),
        "e_onset_t_s": float(t[moving[0]]) if moving.size else None,
        "e_settled_t_s": float(t[moving[-1]]) if moving.size else None,
        "e_final_drop_mm": float(last.particles.y[_probe(first, scenario)].mean()
                                 - first.particles.y[_probe(first, scenario)].mean()) * 1e3,
        "frames": len(frames),
    }


def draw(log_path: Path, scenario, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.log import open_log

    with open_log(log_path) as log:
        frames = list(log.frames())
    first, last = frames[0], frames[-1]
    d = np.hypot(last.particles.x - first.particles.x, last.particles.y - first.particles.y)
    fig, ax = plt.subplots(figsize=(8, 5))
    sc = ax.scatter(first.particles.x * 1e3, first.particles.y * 1e3, c=np.log10(np.maximum(d, 1e-6) * 1e3),
                    s=12, cmap="viridis", vmin=-2, vmax=1)
    fig.colorbar(sc, label="log10 displacement / mm")
    ax.set_aspect("equal")
    x0, w = scenario.plate.x * 1e3, scenario.plate.width * 1e3
    ax.axvspan(x0 - w / 2, x0 + w / 2, color="r", alpha=0.2)
    ax.set_title(f"{png.stem}: displacement over {last.t:.2f} s")
    fig.savefig(png, dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("positions", nargs="*", default=["A", "B", "C", "D"])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--frame-interval", type=float, default=None)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--slip-mm", type=float, default=1.0, help="displacement that counts as sliding, mm")
    ap.add_argument("--out-dir", type=Path, default=Path("/tmp/slopewatch-calibration"))
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--pile", type=Path, default=None, help="a packed pile .npz to use (else the cache)")
    ap.add_argument("--png", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--analyse-only", action="store_true", help="re-analyse existing logs")
    args = ap.parse_args()

    from sim.packing import PackedPile, load_or_build_pile
    from sim.run import run_scenario
    from sim.scenario import load_scenario, plate_override

    base = apply_settings(load_scenario(args.scenario).with_overrides(
        seed=args.seed, duration=args.duration, frame_interval=args.frame_interval), args.set)
    wall = time.perf_counter()
    pile = PackedPile.load(args.pile) if args.pile else load_or_build_pile(base, args.cache_dir)
    print(json.dumps({"pile": {k: pile.facts.get(k) for k in ("particles", "fixed", "bonds_intact", "max_speed_m_s",
                                                              "cached", "wall_s")},
                      "pack_wall_s": time.perf_counter() - wall}), flush=True)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    tag = "_".join(s.replace("=", "").replace(".", "") for s in args.set) or "base"
    for pos in args.positions:
        s = base.with_overrides(**plate_override(pos))
        log_path = args.out_dir / f"{args.scenario}-{tag}-{pos}.mcap"
        w = time.perf_counter()
        if args.analyse_only:
            print(json.dumps(analyse(log_path, s, args.slip_mm)), flush=True)
            continue
        try:
            result = run_scenario(s, log_path, pile=pile)
            run_info = {"wall_s": result.wall_s, "output_overhead": result.output_overhead, "dt": result.dt}
        except Exception as exc:  # a blow-up is a calibration result too
            run_info = {"error": str(exc), "wall_s": time.perf_counter() - w}
        row = {**analyse(log_path, s, args.slip_mm), **run_info}
        print(json.dumps(row) if args.json else row, flush=True)
        if args.png:
            draw(log_path, s, log_path.with_suffix(".png"))


if __name__ == "__main__":
    main()
