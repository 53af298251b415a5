"""The replay-side commands of ``slopewatch``: demo, replay, validate (thin click wrappers).

Libraries are imported inside the command bodies so ``slopewatch --help`` stays instant.
"""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path

import click


@contextlib.contextmanager
def _cli_errors(*errors: type[BaseException]):
    """Library warnings (e.g. a truncated log) as one stderr line each; ``errors`` (and
    ValueError) as one-line click errors."""
    def show(message, category, filename, lineno, file=None, line=None):
        click.echo(f"warning: {message}", err=True)
    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            yield
        except (ValueError, *errors) as exc:
            raise click.ClickException(str(exc)) from None


@click.command()
@click.option("--out", "folder", type=click.Path(file_okay=False, path_type=Path), default=Path("slopewatch-demo"),
              show_default=True, help="Folder for the log, the metrics table and the figure.")
@click.option("--scenario", default="quick", show_default=True, metavar="quick|paper|FILE",
              help="Scenario to run (the reduced `quick` pile keeps the demo to about a minute).")
@click.option("--plate", "position", default="B", show_default=True, metavar="A|B|C|D|X_MM",
              help="Plate position (B is the paper's showcase).")
@click.option("--seed", type=int, default=None, help="Packing seed (default: the scenario's).")
@click.option("--every", type=click.IntRange(min=1), default=None,
              help="Print zone II metrics every N frames (default: about 25 lines a run).")
def demo(folder: Path, scenario: str, position: str | None, seed: int | None, every: int | None) -> None:
    """Run the built-in demo: simulate a slope, monitor it live in a second process, alarm.

    The simulator runs as a child process writing a frame log; this process follows the log
    as it grows, prints the zone II force-chain metrics and the alarm when it fires, then the
    E velocity peak time beside the alarm time, and writes a figure.
    """
    from sim.scenario import ScenarioError

    from .demo import run_demo

    with _cli_errors(ScenarioError, RuntimeError, OSError):
        run_demo(folder, scenario=scenario, position=position, seed=seed, every=every, echo=click.echo)


@click.command()
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--plots", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the run's figures (PNG and SVG) into this folder.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
@click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Pace the replay at this many times simulated time (default: as fast as possible).")
@click.option("--edge-rule", default=None, help="Edge rule (default: the monitor's).")
@click.option("--metrics-out", type=click.Path(dir_okay=False), default=None,
              help="Write all metrics to this Parquet file.")
def replay(log: Path, plots: Path | None, as_json: bool, speed: float | None, edge_rule: str | None,
           metrics_out: str | None) -> None:
    """Replay a finished or crashed LOG through the monitor (same code as live)."""
    from monitor.online import Monitor, MonitorError, ParquetSink, summary_lines
    from sim.log import LogFormatError, open_log
    from sim.scenario import Scenario

    from .session import replay_log

    with _cli_errors(LogFormatError, MonitorError):
        monitor = None
        if edge_rule is not None:
            with open_log(log) as lf:
                monitor = Monitor(Scenario.from_dict(lf.scenario), edge_rule=edge_rule)
        sinks = [ParquetSink(metrics_out)] if metrics_out else []
        result = replay_log(log, monitor=monitor, sinks=sinks, speed=speed,
                            snapshot_times=_snapshot_times(log) if plots else ())
        if plots:
            from .report import run_figures

            written = run_figures(result, plots)
            click.echo(f"wrote {len(written)} figure files to {plots}", err=True)
    if as_json:
        click.echo(json.dumps(result.to_json()))
    else:
        for line in summary_lines(result.summary):
            click.echo(line)
        angle = result.to_json()["slip_angle_deg"]
        click.echo(f"  slip surface {'none' if angle is None else f'{angle:.1f} deg'}, "
                   f"lead time {_fmt_s(result.lead_time_s)}")


def _fmt_s(v):
    return "none" if v is None else f"{v:.4f} s"


def _snapshot_times(log: Path) -> list[float]:
    """The paper's Fig. 2 times scaled to the run: 20%, 60%, 80% and 100% of its duration."""
    from sim.log import open_log

    with open_log(log) as lf:
        t0, t1 = lf.t_start or 0.0, lf.t_end or 0.0
    return [t0 + f * (t1 - t0) for f in (0.2, 0.6, 0.8, 1.0)]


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


@click.command()
@click.option("--scenario", default="paper", show_default=True, metavar="paper|quick|FILE")
@click.option("--positions", default="A,B,C,D", show_default=True,
              help="Plate positions: names A-D and/or plate centre x in mm, comma-separated (an x "
                   "between A and C is held to A-C's claims, one beyond D to D's).")
@click.option("--seeds", default="1", show_default=True, help="Packing seeds, comma-separated.")
@click.option("--tolerance", type=float, default=0.01, show_default=True,
              help="How close the alarm onset must be to the E peak, s (paper: 0.01 s).")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Simulations run in parallel (local processes).")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler to run the simulations on.")
@click.option("--no-rest-run", is_flag=True, help="Skip the quiet run (pile at rest) for false alarms.")
@click.option("--runs-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run-log cache (default $SLOPEWATCH_CACHE/runs or ~/.cache/slopewatch/runs).")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the table (Markdown, Parquet) and every figure into this folder.")
@click.option("--json", "as_json", is_flag=True, help="Print rows and checks as one JSON object.")
def validate(scenario: str, positions: str, seeds: str, tolerance: float, workers: int, scheduler: str | None,
             no_rest_run: bool,
             runs_dir: Path | None, report_dir: Path | None, as_json: bool) -> None:
    """Check the alarm against the E velocity peak for plate positions A-D (paper sections 3-4).

    Runs each position and seed (reusing logs made before for the same scenario, seed and
    code), replays them through the monitor and checks the paper's claims. Exits 1 when a
    check fails; the table says which and by how much.
    """
    from sim.scenario import ScenarioError

    from .validate import table_markdown, validate as run_validation, write_report

    def on_run(o):
        what = "reused" if o.reused else ("FAILED: " + o.error if o.error else "simulated")
        click.echo(f"  run {o.scenario.plate.position or o.scenario.plate.x * 1e3} seed {o.scenario.seed}: "
                   f"{what} ({o.log.name})", err=True)

    def on_pack(s):
        click.echo(f"pile for seed {s.seed} (packed once, then cached) ...", err=True)

    with _cli_errors(ScenarioError, RuntimeError):
        v = run_validation(scenario, positions=_positions(positions), seeds=_seeds(seeds), tolerance=tolerance,
                           workers=workers, scheduler=scheduler, runs_dir=runs_dir, quiet_run=not no_rest_run, on_run=on_run,
                           on_pack=on_pack)
        if report_dir is not None:
            files = write_report(v, report_dir)
            click.echo(f"wrote {len(files)} report files to {report_dir}", err=True)
    click.echo(json.dumps(v.to_json()) if as_json else table_markdown(v))
    if not v.passed:
        raise SystemExit(1)


_workers_option = click.option("--workers", type=click.IntRange(min=1), default=None,
                               help="Local worker processes (default: the number of cores).")
_scheduler_option = click.option("--scheduler", default=None, metavar="ADDRESS",
                                 help="Dask scheduler (tcp://HOST:8786) to run on instead of local workers.")


@click.command()
@click.option("--scenario", default="paper", show_default=True, metavar="paper|quick|FILE")
@click.option("--positions", default="A,B,C", show_default=True, help="Plate positions, comma-separated.")
@click.option("--k-min", type=float, default=1.0, show_default=True, help="Lower end of the k search.")
@click.option("--k-max", type=float, default=1.5, show_default=True, help="Upper end of the k search.")
@click.option("--tolerance", type=float, default=0.005, show_default=True, help="Bisection stops at this k bracket.")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Simulated seconds per run (default: the scenario's); longer lets debris settle.")
@click.option("--velocity-threshold", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="E counts as at rest below this speed, mm/s; a run failed when E's followed grains "
                   "are not at rest over the last 20 ms of the run.")
@_workers_option
@_scheduler_option
@click.option("--runs-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run-log cache (default $SLOPEWATCH_CACHE/runs).")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the run table (Parquet) and the E speed figure here.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
def srm(scenario, positions, k_min, k_max, tolerance, duration, velocity_threshold, workers, scheduler, runs_dir,
        report_dir, as_json):
    """Strength-reduction safety factor F_s for each plate position (paper section 4.2).

    Bisects k (tangential bond strength and tan(friction) divided by k) between --k-min and
    --k-max; a run failed when the E velocity has not returned to near zero at its end.
    """
    from sim.scenario import ScenarioError

    from .srm import srm as run_srm, srm_figure

    def on_run(o):
        what = "reused" if o.reused else ("FAILED: " + o.error if o.error else "simulated")
        click.echo(f"  run {o.scenario.plate.position} k={o.scenario.strength_reduction:.5g}: {what}", err=True)

    with _cli_errors(ScenarioError, RuntimeError):
        result = run_srm(scenario, positions=_positions(positions), k_min=k_min, k_max=k_max, tolerance=tolerance,
                         velocity_threshold=velocity_threshold * 1e-3, duration=duration, workers=workers,
                         scheduler=scheduler, runs_dir=runs_dir, on_run=on_run)
        if report_dir is not None:
            import pyarrow as pa
            import pyarrow.parquet as pq

            report_dir.mkdir(parents=True, exist_ok=True)
            cols = list(result.rows[0]) if result.rows else []
            pq.write_table(pa.table({c: [r[c] for r in result.rows] for c in cols}), report_dir / "srm_runs.parquet")
            srm_figure(result, report_dir)
    j = result.to_json()
    if as_json:
        click.echo(json.dumps(j))
        return
    click.echo(f"F_s {j['fs_bound']}  (failed: E's followed grains not below {velocity_threshold:g} mm/s "
               f"throughout the last {j['rest_window_s'] * 1e3:g} ms of the run)")
    for p, d in j["positions"].items():
        click.echo(f"  {p}: F_s {d['fs']}, first failed k {d['first_failed_k']}, E settles at "
                   f"{_fmt_s(d['e_settle_time_s'])}, alarm onset {_fmt_s(d['alarm_time_s'])} ({d['runs']} runs)")
    click.echo("  k        position  failed  E speed (mm/s)  breaks/s   kinetic energy (J)")
    for r in sorted(j["runs"], key=lambda r: (r["position"], r["k"])):
        click.echo(f"  {r['k']:<8.5g} {r['position']:<9} {str(r['failed']):<7} {r['final_e_speed_m_s'] * 1e3:<15.4g} "
                   f"{r['break_rate_per_s']:<10.4g} {r['kinetic_energy_j']:.4g}")


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@_workers_option
@_scheduler_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("sweep-out"),
              show_default=True, help="Output folder: sweep.parquet, runs/, figures.")
def sweep(spec, workers, scheduler, out):
    """Run a parameter sweep from a TOML SPEC (cartesian product); resumable.

    Each run is simulated, monitored and summarised into OUT/sweep.parquet; an interrupted
    sweep continues where it stopped, and a failed run is recorded with its error.
    """
    from .sweep import SweepError, load_sweep, run_sweep, sweep_figures

    def on_row(row, n, total):
        params = ", ".join(f"{k}={row[k]}" for k in spec_obj.parameters)
        what = f"FAILED: {row['error']}" if row.get("error") else (
            f"alarm {_fmt_s(row['alarm_time_s'])}, E peak {_fmt_s(row['e_peak_time_s'])}")
        click.echo(f"[{n}/{total}] {params}: {what}", err=True)

    with _cli_errors(SweepError, RuntimeError):
        spec_obj = load_sweep(spec)
        rows = run_sweep(spec_obj, out, workers=workers, scheduler=scheduler, on_row=on_row)
        sweep_figures(rows, list(spec_obj.parameters), out)
    failed = sum(1 for r in rows if r.get("error"))
    click.echo(f"{len(rows)} runs in {out / 'sweep.parquet'} ({failed} failed)")
