"""``slopewatch log``: the sim-level log commands plus ``export`` and ``view``, which see the run
through the monitor's regions (so they live here, above ``monitor``).

The group the front door mounts is :data:`log`: :data:`sim.cli_log.log`'s commands and the two
below. Libraries are imported inside the command bodies so ``--help`` stays instant.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from sim.cli_log import log as _sim_log
from sim.cli_options import cli_errors

_LOG = click.Path(dir_okay=False, path_type=Path)
_DIR = click.Path(file_okay=False, path_type=Path)
_every_option = click.option("--every", default=1, show_default=True, type=click.IntRange(min=1),
                             help="Keep every N-th frame.")
_regions_option = click.option("--regions", "regions_file", type=click.Path(dir_okay=False),
                               help="TOML file of region polygons in mm (default: the five regions I-V).")


def _layout(regions_file, scenario_dict):
    from monitor.regions import default_regions, load_regions
    from sim.scenario import Scenario

    return load_regions(regions_file) if regions_file else default_regions(Scenario.from_dict(scenario_dict))


@click.command()
@click.argument("log_path", metavar="LOG", type=_LOG)
@click.option("--out", "out_dir", type=_DIR,
              help="Folder for particles.parquet and contacts.parquet (created if missing).")
@click.option("--vtk", "vtk_dir", type=_DIR,
              help="Folder for a ParaView series: grains_*.vtu, contacts_*.vtu and LOG.pvd.")
@_every_option
@_regions_option
def export(log_path: Path, out_dir: Path | None, vtk_dir: Path | None, every: int,
           regions_file: str | None) -> None:
    """Export the frames as Parquet tables (--out) and/or a ParaView VTK series (--vtk), SI units.

    particles.parquet: frame, t, id, x, y, vx, vy, omega, radius.
    contacts.parquet: frame, t, i, j, fn, fn_contact, fn_bond, ft, bonded.
    VTK: grains (radius, velocity, speed, displacement, region) and contacts as lines
    (fn, fn_contact, fn_bond, ft, bonded) per kept frame; open LOG.pvd in ParaView.
    """
    if out_dir is None and vtk_dir is None:
        raise click.UsageError("give --out (Parquet) or --vtk (ParaView), or both")
    with cli_errors():
        from sim.log import export_parquet, open_log
        from sim.outputs import refuse_overwriting_inputs

        refuse_overwriting_inputs([], [log_path, *([regions_file] if regions_file else [])],
                                  folders=[d for d in (out_dir, vtk_dir) if d is not None])
        for kind, target in (("parquet", out_dir), ("vtk", vtk_dir)):
            if target is None:
                continue
            with open_log(log_path) as lf:
                with click.progressbar(length=lf.frame_count, label=f"exporting frames ({kind})",
                                       file=sys.stderr) as bar:
                    if kind == "parquet":
                        r = export_parquet(lf, target, every=every, progress=bar.update)
                        msg = (f"wrote {r['particles']} ({r['particle_rows']} rows) and {r['contacts']} "
                               f"({r['contact_rows']} rows) from {r['frames']} frames")
                    else:
                        from .vtk import export_vtk

                        r = export_vtk(lf, _layout(regions_file, lf.scenario), target, every=every,
                                       progress=bar.update)
                        msg = (f"wrote {r['pvd']}: {r['frames']} frames, {r['bytes'] / 1e6:.1f} MB "
                               f"in {r['seconds']:.1f} s")
            click.echo(msg)


@click.command()
@click.argument("log_path", metavar="LOG", type=_LOG)
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The view: an MCAP file Foxglove opens (overwritten).")
@_every_option
@click.option("--colour", "colour_by", type=click.Choice(["speed", "displacement"]), default="speed",
              show_default=True, help="What the grains are coloured by.")
@_regions_option
def view(log_path: Path, out_path: Path, every: int, colour_by: str, regions_file: str | None) -> None:
    """Write a Foxglove view of LOG: the slope as a 3D scene, the metrics and the alarm as plots.

    A scene for every N-th frame (grains coloured by speed or displacement, force chains by
    normal force, the plate, probe E, the alarm as a text marker); every frame's region
    metrics (/metrics/<region>), alarm state (/alarm), probe E (/probe_e) and plate (/plate).
    Open OUT in Foxglove with the layout docs/foxglove-layout.json. Needs the [view] extra.
    """
    with cli_errors():
        try:
            import foxglove  # noqa: F401  (only to say which extra is missing)
        except ImportError:
            raise click.ClickException("log view needs foxglove-sdk: pip install 'slopewatch[view]'") from None
        from monitor.online import Monitor
        from sim.log import open_log
        from sim.outputs import refuse_overwriting_inputs
        from sim.scenario import Scenario

        refuse_overwriting_inputs([out_path], [log_path, *([regions_file] if regions_file else [])])

        from .foxglove import write_view

        with open_log(log_path) as lf:
            scenario = Scenario.from_dict(lf.scenario)
            monitor = Monitor(scenario, regions=_layout(regions_file, lf.scenario))
            with click.progressbar(length=lf.frame_count, label="writing the view", file=sys.stderr) as bar:
                r = write_view(lf.records(), scenario, out_path, every=every, colour_by=colour_by,
                               monitor=monitor, progress=bar.update)
    alarm = "no alarm" if r["alarm_time_s"] is None else f"alarm at {r['alarm_time_s']:.4f} s"
    click.echo(f"wrote {r['path']}: {r['scenes']} scenes of {r['frames']} frames, {alarm}, "
               f"{r['bytes'] / 1e6:.1f} MB in {r['seconds']:.1f} s")


#: The ``slopewatch log`` group of the front door.
log = click.Group(name=_sim_log.name, help=_sim_log.help,
                  commands={**_sim_log.commands, "export": export, "view": view})
