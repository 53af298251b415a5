"""The ``slopewatch`` command: one click group whose subcommands live beside their libraries.

Subcommands are imported only when they run (numba and matplotlib are slow to import), so
``slopewatch --help`` is instant. Each subcommand is a thin wrapper over a library function.
"""

from __future__ import annotations

import importlib
import importlib.util

import click

# name -> "module:attribute" of a click command; each module imports heavy code lazily too.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("replay.commands:demo", "Run the built-in demo: simulate a slope, monitor it live, alarm."),
    "sim": ("sim.cli:sim", "Build slope piles and run the DEM (publishes a frame log)."),
    "log": ("sim.cli_log:log", "Inspect, export and recover frame logs."),
    "monitor": ("monitor.cli:monitor", "Follow a frame log and raise the instability alarm."),
    "replay": ("replay.commands:replay", "Replay a finished or crashed log through the monitor."),
    "validate": ("replay.commands:validate", "Check the alarm against the E velocity peak for A-D."),
    "srm": ("replay.commands:srm", "Strength-reduction safety factor."),
    "sweep": ("replay.commands:sweep", "Run a parameter sweep from a TOML spec."),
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
        except BrokenPipeError:  # `slopewatch ... | head`: one line, not a silent exit 1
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
@click.version_option(package_name="slopewatch")
def main() -> None:
    """slopewatch: early warning of granular slope failure from the force-chain network.

    A bonded DEM slope is loaded by a plate; the monitor watches the average shortest path of
    the contact-force network at the slope top (zone II) and raises an alarm on its jump.
    """



if __name__ == "__main__":  # ``python -m replay.cli``: how the demo starts the simulator process
    main()
