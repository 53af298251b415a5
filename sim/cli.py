"""``slopewatch sim``: build slope piles and run the DEM (thin wrappers over sim.packing / sim.run).

Heavy modules (numba, the engine, the log writer) are imported inside the commands so that
``slopewatch sim --help`` stays instant. Progress goes to stderr so ``--out -`` can stream the
log on stdout.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import click

from .cli_options import cli_errors

_scenario_option = click.option(
    "--scenario", "scenario_name", default="paper", show_default=True, metavar="paper|quick|FILE",
    help="Built-in scenario name or a scenario TOML file.")
_seed_option = click.option("--seed", type=int, default=None, help="Packing seed (default: the scenario's).")
_cache_option = click.option(
    "--cache-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
    help="Pile cache folder (default $SLOPEWATCH_CACHE/piles or ~/.cache/slopewatch/piles).")


def _load(scenario_name: str, plate: str | None = None, **overrides):
    from .scenario import load_scenario, plate_override

    with cli_errors():
        return load_scenario(scenario_name).with_overrides(**plate_override(plate), **overrides)


def _pack_progress():
    """A stderr line showing the packing stage, simulated time and mean speed."""
    def show(stage: str, t: float, limit: float, mean_speed: float) -> None:
        click.echo(f"\r{stage}: {t:6.3f} / {limit:.3f} s  mean speed {mean_speed * 1e3:8.3f} mm/s",
                   nl=False, err=True)
    return show


@click.group()
def sim() -> None:
    """Build slope piles and run the DEM (publishes a frame log)."""


@sim.command()
@_scenario_option
@_seed_option
@_cache_option
@click.option("--quiet", is_flag=True, help="No progress line.")
def pack(scenario_name: str, seed: int | None, cache_dir: Path | None, quiet: bool) -> None:
    """Build (or find in the cache) the settled, bonded pile and print its facts."""
    from .packing import PackingError, load_or_build_pile

    scenario = _load(scenario_name, seed=seed)
    with cli_errors(PackingError):
        pile = load_or_build_pile(scenario, cache_dir, progress=None if quiet else _pack_progress())
    if not quiet and not pile.facts["cached"]:
        click.echo("", err=True)
    f = pile.facts
    click.echo(f"scenario {scenario.name}, seed {scenario.seed}: "
               f"{'cached' if f['cached'] else 'built'} pile {pile.key}")
    click.echo(f"  particles {f['particles']} (fixed {f['fixed']}), bonds {f['bonds_intact']} "
               f"(formed {f['bonds_formed']}, broken while settling {f['bonds_broken_while_settling']})")
    click.echo(f"  residual speed mean {f['mean_speed_m_s'] * 1e3:.4f} mm/s, max {f['max_speed_m_s'] * 1e3:.4f} mm/s"
               f" ({'at rest' if f['at_rest'] else 'NOT at rest'}; rest criterion "
               f"{scenario.packing.rest_speed * 1e3:g} mm/s)")
    click.echo(f"  top of grains y = {f['top_y_m'] * 1e3:.2f} mm (designed {scenario.pile_top_y * 1e3:.2f} mm);"
               f" dt {f['dt_s']:.3g} s; packing wall time {f['wall_s']:.1f} s (bed {f['bed_wall_s']:.1f} s)")
    click.echo(f"  file {f['path']}")


@sim.command()
@_scenario_option
@_seed_option
@click.option("--plate", default=None, metavar="A|B|C|D|X_MM",
              help="Plate position: a named position or the plate centre x in mm.")
@click.option("--duration", type=float, default=None, help="Simulated loading time, s.")
@click.option("--frame-interval", type=float, default=None, help="Simulated time between frames, s.")
@click.option("--strength-reduction", type=float, default=None, help="Strength-reduction factor k (eqs. 13-14).")
@click.option("--dt", type=float, default=None, help="Time step, s (0 = automatic).")
@_cache_option
@click.option("--out", required=True, metavar="LOG|-", help="MCAP log file, or - for stdout.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--monitor", "with_monitor", is_flag=True,
              help="Also start `slopewatch monitor LOG --follow` in a second process, attached live.")
def run(scenario_name: str, seed: int | None, plate: str | None, duration: float | None,
        frame_interval: float | None, strength_reduction: float | None, dt: float | None,
        cache_dir: Path | None, out: str, quiet: bool, with_monitor: bool) -> None:
    """Run the plate loading of a scenario and write the frame log (live) to --out."""
    from .engine import BlowUpError
    from .packing import PackingError
    from .run import run_scenario

    scenario = _load(scenario_name, plate, seed=seed, duration=duration,
                     frame_interval=frame_interval, strength_reduction=strength_reduction, dt=dt)
    monitor = None
    if with_monitor:
        if out == "-":
            raise click.UsageError("--monitor needs --out LOG (pipe to `slopewatch monitor -` instead)")
        Path(out).unlink(missing_ok=True)  # the monitor must not attach to an older run's log
        # A separate process, started by command line: the simulator never imports the monitor.
        monitor = subprocess.Popen([sys.executable, "-m", "slopewatch", "monitor", out, "--follow"])
    bar = None if quiet else _RunBar(scenario)
    try:
        with cli_errors(PackingError):
            try:
                result = run_scenario(scenario, out, progress=bar, cache_dir=cache_dir)
            except BlowUpError as exc:
                raise click.ClickException(f"{exc}; the log up to then is in {out}") from None
    finally:
        if bar is not None:
            bar.close()
        if monitor is not None:
            monitor.wait()
    click.echo(
        f"{result.frames} frames to {out}: t = {result.t_end:.3f} s, {result.steps} steps of {result.dt:.3g} s, "
        f"{result.particles} particles, bonds broken {result.bonds_broken_tension} tension + "
        f"{result.bonds_broken_shear} shear; E probe vy min {result.probe_min_vy * 1e3:.2f} mm/s at "
        f"{result.probe_min_vy_t:.3f} s; wall {result.wall_s:.1f} s "
        f"(frame output {100 * result.output_overhead:.1f}% of stepping)", err=True)


class _RunBar:
    """click progress bar on stderr: simulated time, steps/s and sim-seconds per wall-second."""

    def __init__(self, scenario) -> None:
        n = int(round(scenario.run.duration / scenario.run.frame_interval))
        self._bar = click.progressbar(length=n, label="simulating", file=sys.stderr,
                                      item_show_func=lambda p: p, show_eta=True)
        self._bar.__enter__()
        self._done = 0

    def __call__(self, p) -> None:
        frames = p.frames - 1
        self._bar.update(frames - self._done,
                         f"t {p.t:.3f}/{p.duration:.3f} s  {p.steps_per_s:,.0f} steps/s  "
                         f"{p.sim_seconds_per_s:.3g} sim-s/s")
        self._done = frames

    def close(self) -> None:
        self._bar.__exit__(None, None, None)
