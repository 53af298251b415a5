"""``slopewatch log``: the sim-level log commands (info, recover, from-liggghts) over :mod:`sim.log`.

The commands that see a run through the monitor's regions (``export``, ``view``) live in
:mod:`replay.views.cli`, which adds them to this group for the front door: ``sim`` never
imports ``monitor`` or ``replay``.

Library errors become one-line messages and truncation warnings one stderr line each
(:func:`sim.cli_options.cli_errors`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from .cli_options import cli_errors, json_option

_LOG = click.Path(dir_okay=False, path_type=Path)


@click.group(name="log")
def log() -> None:
    """Inspect, export, view, recover and convert frame logs (MCAP files written by the simulator)."""


def _mm(value: Any) -> str:
    return f"{value * 1e3:g} mm" if isinstance(value, (int, float)) else str(value)


@log.command()
@click.argument("log_path", metavar="LOG", type=_LOG)
@json_option
def info(log_path: Path, as_json: bool) -> None:
    """Show a log's scenario, channels, frame count, time span and whether the run finished."""
    with cli_errors():
        from sim.log import open_log

        with open_log(log_path) as lf:
            summary = lf.info()
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    s = summary["scenario"]
    status = "finished" if summary["finished"] else "NOT finished (no end-of-run marker)"
    if summary["run_end"] and summary["run_end"]["status"] != "finished":
        status = f"ended with {summary['run_end']['status']}: {summary['run_end']['message']}"
    span = ("no frames" if summary["t_start_s"] is None
            else f"{summary['t_start_s']:.6g} .. {summary['t_end_s']:.6g} s")
    lines = [
        f"log       {summary['path']} ({summary['bytes']} bytes, format {summary['format_version']}, "
        f"code {summary['code_version']})",
        f"run       {status}",
        f"frames    {summary['frames']} ({span})",
    ]
    if summary["truncated_at"] is not None:
        lines.append(f"cut at    byte {summary['truncated_at']} (crashed or cut-off writer; "
                     "`slopewatch log recover` rewrites it)")
    if summary["damaged"]:
        lines.append(f"DAMAGED   {len(summary['damaged'])} chunk(s) fail their check (CRC); the first: "
                     f"{summary['damaged'][0]}")
    if summary["unknown_records"]:
        lines.append(f"DAMAGED   {summary['unknown_records']} unknown record(s) skipped (see the warnings)")
    if summary["trailing"]:
        lines.append(f"trailing  {summary['trailing']}")
    plate = s.get("plate", {})
    run = s.get("run", {})
    lines.append(f"scenario  {s.get('name', '?')}, seed {s.get('seed', '?')}, strength reduction "
                 f"{s.get('strength_reduction', '?')}, plate {plate.get('position') or ''} at x = "
                 f"{_mm(plate.get('x'))}, speed {_mm(plate.get('speed'))}/s, frame interval "
                 f"{run.get('frame_interval', '?')} s, dt {run.get('dt', '?')} s")
    lines.append("channels")
    for topic, ch in summary["channels"].items():
        lines.append(f"  {topic:<14} {ch['messages']:>8} messages  ({ch['message_encoding']}, "
                     f"schema {ch['schema_name']} [{ch['schema_encoding']}])")
    click.echo("\n".join(lines))


@log.command()
@click.argument("log_path", metavar="LOG", type=_LOG)
@click.argument("out", metavar="OUT", type=_LOG)
def recover(log_path: Path, out: Path) -> None:
    """Rewrite a crashed or cut-off LOG as a finished, indexed log OUT."""
    with cli_errors():
        from sim.log import recover_log
        from sim.outputs import refuse_overwriting_inputs

        refuse_overwriting_inputs([out], [log_path])
        result = recover_log(log_path, out)
    note = " (added an end-of-run marker with status error)" if result["added_run_end"] else ""
    click.echo(f"wrote {out}: {result['frames']} frames{note}")


@log.command("from-liggghts")
@click.argument("dump_dir", metavar="DUMP_DIR", type=click.Path(file_okay=False, path_type=Path))
@click.option("--timestep", type=click.FloatRange(min=0, min_open=True), required=True,
              help="LIGGGHTS's timestep, s (t = step x timestep).")
@click.option("--out", "out", required=True, type=_LOG, help="The frame log to write (MCAP).")
@click.option("--follow", is_flag=True,
              help="Convert dumps as LIGGGHTS writes them; a dump is complete once a later one exists "
                   "or the run has ended (no new dump or log.liggghts line for --idle seconds).")
@click.option("--idle", type=click.FloatRange(min=0), default=30.0, show_default=True,
              help="With --follow: seconds without a new dump after which the run counts as ended.")
@click.option("--atoms", default="atoms.*.dump", show_default=True,
              help="Glob of the atom dumps (dump custom id x y z vx vy vz omegax omegay omegaz radius).")
@click.option("--pairs", default="pairs.*.dump", show_default=True,
              help="Glob of the pair dumps (dump local of compute pair/gran/local id pos force).")
@click.option("--plane", type=click.Choice(["xz", "xy"]), default="xz", show_default=True,
              help="The vertical plane of the slope: slopewatch (x, y) = LIGGGHTS (x, z) or (x, y).")
@click.option("--scenario", default=None, metavar="NAME|FILE",
              help="Geometry for the regions and probe E (default: inferred from the first frame's pile).")
def from_liggghts(dump_dir: Path, timestep: float, out: Path, follow: bool, idle: float, atoms: str,
                  pairs: str, plane: str, scenario: str | None) -> None:
    """Convert LIGGGHTS 3.8 dumps in DUMP_DIR into a frame log, offline or as they appear.

    Then `slopewatch monitor LOG [--follow]` watches it like a slopewatch run.
    """
    with cli_errors():
        from .bridges.liggghts import write_log
        from .outputs import refuse_overwriting_inputs
        from .scenario import load_scenario

        dumps = [*dump_dir.glob(atoms), *dump_dir.glob(pairs)] if dump_dir.is_dir() else []
        refuse_overwriting_inputs([out], [*dumps, *([scenario] if scenario and Path(scenario).is_file() else [])])

        geometry = load_scenario(scenario) if scenario else None
        n = write_log(dump_dir, out, geometry, timestep=timestep, atoms=atoms, pairs=pairs,
                      plane=plane, follow=follow, idle=idle)
    click.echo(f"wrote {out}: {n} frames")
