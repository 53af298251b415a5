"""``slopewatch validate``, ``srm`` and ``sweep``: thin click wrappers over the studies.

Libraries are imported inside the command bodies so ``slopewatch --help`` stays instant;
the shared options and the error translator are :mod:`sim.cli_options`.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from sim.cli_options import (cli_errors, json_option, out_option, runs_dir_option, scheduler_option,
                             workers_option)

from ..cli import format_seconds as _s

_scenario_option = click.option("--scenario", default="paper", show_default=True, metavar="NAME|FILE",
                                help="Built-in scenario (a file in sim/scenarios/) or a scenario TOML file.")


def _positions(text: str) -> list[str]:
    out = [p.strip() for p in text.split(",") if p.strip()]
    if not out:
        raise click.BadParameter("give at least one position", param_hint="--positions")
    return out


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise click.BadParameter(f"seeds must be integers separated by commas, got {text!r}",
                                 param_hint="--seeds") from None


def _run_line(outcome, what: str) -> None:
    state = "reused" if outcome.reused else ("FAILED: " + outcome.error if outcome.error else "simulated")
    click.echo(f"  run {what}: {state} ({outcome.log.name})", err=True)


@click.command()
@_scenario_option
@click.option("--positions", default="A,B,C,D", show_default=True,
              help="Plate positions: names A-D and/or plate centre x in mm, comma-separated (an x "
                   "between A and C is held to A-C's claims, one beyond D to D's).")
@click.option("--seeds", default="1", show_default=True, help="Packing seeds, comma-separated.")
@click.option("--tolerance", type=float, default=0.01, show_default=True,
              help="How close the alarm onset must be to the E peak, s (paper: 0.01 s).")
@workers_option
@scheduler_option
@click.option("--no-rest-run", is_flag=True, help="Skip the quiet run (pile at rest) for false alarms.")
@runs_dir_option
@out_option("Write the table (Markdown, Parquet) and every figure into this folder.", "--report")
@json_option
def validate(scenario: str, positions: str, seeds: str, tolerance: float, workers: int | None,
             scheduler: str | None, no_rest_run: bool, runs_dir: Path | None, out: Path | None,
             as_json: bool) -> None:
    """Check the alarm against the E velocity peak for plate positions A-D (paper sections 3-4).

    Runs each position and seed (reusing logs made before for the same scenario, seed and
    code), replays them through the monitor and checks the paper's claims. Exits 1 when a
    check fails; the table says which and by how much.
    """
    from .validate import table_markdown, validate as run_validation, write_report

    def on_run(o):
        _run_line(o, f"{o.scenario.plate.position or o.scenario.plate.x * 1e3} seed {o.scenario.seed}")

    def on_pack(s):
        click.echo(f"pile for seed {s.seed} (packed once, then cached) ...", err=True)

    from sim.outputs import refuse_overwriting_inputs

    with cli_errors():
        refuse_overwriting_inputs([], [scenario], folders=[out, runs_dir])
        v = run_validation(scenario, positions=_positions(positions), seeds=_seeds(seeds), tolerance=tolerance,
                           workers=workers, scheduler=scheduler, runs_dir=runs_dir, quiet_run=not no_rest_run,
                           on_run=on_run, on_pack=on_pack)
        if out is not None:
            files = write_report(v, out)
            click.echo(f"wrote {len(files)} report files to {out}", err=True)
    click.echo(json.dumps(v.to_dict()) if as_json else table_markdown(v))
    if not v.passed:
        raise SystemExit(1)


@click.command()
@_scenario_option
@click.option("--positions", default="A,B,C", show_default=True, help="Plate positions, comma-separated.")
@click.option("--k-min", type=float, default=1.0, show_default=True, help="Lower end of the k search.")
@click.option("--k-max", type=float, default=1.5, show_default=True, help="Upper end of the k search.")
@click.option("--tolerance", type=float, default=0.005, show_default=True, help="Bisection stops at this k bracket.")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Simulated seconds per run (default: the scenario's); longer lets debris settle.")
@click.option("--velocity-threshold", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="E counts as at rest below this speed, mm/s; a run failed when E's followed grains "
                   "are not at rest over the last 20 ms of the run.")
@click.option("--reduce-rolling/--keep-rolling", default=None,
              help="Whether k also divides the rolling-friction coefficient (default: the scenario's "
                   "strength_reduction_rolling).")
@click.option("--reduce-normal/--keep-normal", default=None,
              help="Whether k also divides the bonds' normal strength (default: the scenario's "
                   "strength_reduction_normal; eqs. 13-14 keep it).")
@workers_option
@scheduler_option
@runs_dir_option
@out_option("Write the run table (Parquet) and the E speed figure into this folder.", "--report")
@json_option
def srm(scenario, positions, k_min, k_max, tolerance, duration, velocity_threshold, reduce_rolling, reduce_normal,
        workers, scheduler, runs_dir, out, as_json):
    """Strength-reduction safety factor F_s for each plate position (paper section 4.2).

    Bisects k (tangential bond strength and tan(friction) divided by k, rolling friction
    with --reduce-rolling, the bonds' normal strength with --reduce-normal) between --k-min
    and --k-max; a run failed when the E velocity has not returned to near zero at its end.
    """
    from .srm import srm as run_srm, write_report

    def on_run(o):
        _run_line(o, f"{o.scenario.plate.position} k={o.scenario.strength_reduction:.5g}")

    from sim.outputs import refuse_overwriting_inputs

    with cli_errors():
        refuse_overwriting_inputs([], [scenario], folders=[out, runs_dir])
        result = run_srm(scenario, positions=_positions(positions), k_min=k_min, k_max=k_max, tolerance=tolerance,
                         velocity_threshold=velocity_threshold * 1e-3, duration=duration,
                         reduce_rolling=reduce_rolling, reduce_normal=reduce_normal, workers=workers,
                         scheduler=scheduler, runs_dir=runs_dir, on_run=on_run)
        if out is not None:
            write_report(result, out)
    j = result.to_dict()
    if as_json:
        click.echo(json.dumps(j))
        return
    click.echo(f"F_s {j['fs_bound']}  (failed: E's followed grains not below {velocity_threshold:g} mm/s "
               f"throughout the last {j['rest_window_s'] * 1e3:g} ms of the run; k divides "
               f"{', '.join(j['reduces'])})")
    for p, d in j["positions"].items():
        click.echo(f"  {p}: F_s {d['fs']}, first failed k {d['first_failed_k']}, E settles at "
                   f"{_s(d['e_settle_time_s'])}, alarm onset {_s(d['alarm_time_s'])} ({d['runs']} runs)")
    click.echo("  k        position  failed  E speed (mm/s)  breaks/s   kinetic energy (J)")
    for r in sorted(j["runs"], key=lambda r: (r["position"], r["k"])):
        click.echo(f"  {r['k']:<8.5g} {r['position']:<9} {str(r['failed']):<7} {r['final_e_speed_m_s'] * 1e3:<15.4g} "
                   f"{r['break_rate_per_s']:<10.4g} {r['kinetic_energy_j']:.4g}")


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@workers_option
@scheduler_option
@out_option("Output folder: sweep.parquet, runs/, figures.", default=Path("sweep-out"))
def sweep(spec, workers, scheduler, out):
    """Run a parameter sweep from a TOML SPEC (cartesian product); resumable.

    Each run is simulated, monitored and summarised into OUT/sweep.parquet; an interrupted
    sweep continues where it stopped, and a failed run is recorded with its error.
    """
    from .sweep import SweepError, load_sweep, sweep as run_sweep

    def on_row(row, n, total):
        params = ", ".join(f"{k}={row[k]}" for k in spec_obj.parameters)
        what = f"FAILED: {row['error']}" if row.get("error") else (
            f"alarm {_s(row['alarm_time_s'])}, E peak {_s(row['e_peak_time_s'])}")
        click.echo(f"[{n}/{total}] {params}: {what}", err=True)

    from sim.outputs import refuse_overwriting_inputs

    with cli_errors(SweepError):
        refuse_overwriting_inputs([], [spec], folders=[out])
        spec_obj = load_sweep(spec)
        rows = run_sweep(spec_obj, out, workers=workers, scheduler=scheduler, on_row=on_row)
    failed = sum(1 for r in rows if r.get("error"))
    click.echo(f"{len(rows)} runs in {out / 'sweep.parquet'} ({failed} failed)")
