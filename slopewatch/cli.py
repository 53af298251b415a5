"""The ``slopewatch`` command: one click group whose subcommands live beside their libraries.

Subcommands are imported only when they run (numba and matplotlib are slow to import), so
``slopewatch --help`` is instant. Each subcommand is a thin wrapper over a library function;
the options they share and the one error translator are :mod:`sim.cli_options`. The
console script is ``slopewatch.cli:main``; ``python -m slopewatch`` runs the same group.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import click

from sim.cli_options import cli_errors, out_option

from . import __version__

# name -> "module:attribute" of a click command; each module imports heavy code lazily too.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("slopewatch.cli:demo", "Run the built-in demo: simulate a slope, monitor it live, alarm."),
    "sim": ("sim.cli:sim", "Build slope piles and run the DEM (publishes a frame log)."),
    "log": ("replay.views.cli:log", "Inspect, export, view, recover and convert frame logs."),
    "monitor": ("monitor.cli:monitor", "Follow a frame log and raise the instability alarm."),
    "replay": ("replay.cli:replay", "Replay a finished or crashed log through the monitor."),
    "validate": ("replay.studies.cli:validate", "Check the alarm against the E velocity peak for A-D."),
    "srm": ("replay.studies.cli:srm", "Strength-reduction safety factor."),
    "sweep": ("replay.studies.cli:sweep", "Run a parameter sweep from a TOML spec."),
}


class LazyGroup(click.Group):
    """A group that imports a subcommand's module only when that subcommand is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(n for n in SUBCOMMANDS if self._available(n))

    @staticmethod
    def _available(name: str) -> bool:
        # The command modules import only click at the top, so this stays fast.
        module, _, attr = SUBCOMMANDS[name][0].partition(":")
        try:
            return hasattr(importlib.import_module(module), attr)
        except ImportError:
            return False

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module, _, attr = SUBCOMMANDS[name][0].partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError):
            return None

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except BrokenPipeError:  # `slopewatch ... | head` outside a cli_errors block
            from sim.outputs import BROKEN_PIPE_MESSAGE, silence_stdout

            silence_stdout()
            raise click.ClickException(BROKEN_PIPE_MESSAGE) from None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Short help from the table, so --help imports nothing.
        rows = [(n, SUBCOMMANDS[n][1]) for n in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(version=__version__, prog_name="slopewatch")
def main() -> None:
    """slopewatch: early warning of granular slope failure from the force-chain network.

    A bonded DEM slope is loaded by a plate; the monitor watches the average shortest path of
    the contact-force network at the slope top (zone II) and raises an alarm on its jump.
    """



@click.command()
@out_option("Folder for the log, the metrics table and the figure.", default=Path("slopewatch-demo"))
@click.option("--scenario", default="quick", show_default=True, metavar="NAME|FILE",
              help="Scenario to run (the reduced `quick` pile keeps the demo under half a minute, "
                   "packing its pile included; the pile is cached for the next run).")
@click.option("--plate", "position", default="B", show_default=True, metavar="A|B|C|D|X_MM",
              help="Plate position (B is the paper's showcase).")
@click.option("--seed", type=int, default=None, help="Packing seed (default: the scenario's).")
@click.option("--every", type=click.IntRange(min=1), default=None,
              help="Print zone II metrics every N frames (default: about 25 lines a run).")
def demo(out: Path, scenario: str, position: str, seed: int | None, every: int | None) -> None:
    """Run the built-in demo: simulate a slope, monitor it live in a second process, alarm.

    The simulator runs as a child process writing a frame log; this process follows the log
    as it grows, prints the zone II force-chain metrics and the alarm when it fires, then the
    E velocity peak time beside the alarm time, and writes a figure.
    """
    from sim.outputs import refuse_overwriting_inputs

    from .demo import run_demo

    with cli_errors():
        refuse_overwriting_inputs([], [scenario], folders=[out])
        run_demo(out, scenario=scenario, position=position, seed=seed, every=every, echo=click.echo)
