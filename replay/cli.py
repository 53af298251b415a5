"""``slopewatch replay``: a thin click wrapper over :func:`replay.session.replay_log`.

The library is imported inside the command body so ``--help`` stays instant.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from sim.cli_options import cli_errors, json_option, out_option

#: The paper's Fig. 2 snapshot times as fractions of the run: 20%, 60%, 80% and 100%.
SNAPSHOT_FRACTIONS = (0.2, 0.6, 0.8, 1.0)


def format_seconds(v: float | None) -> str:
    """``"0.0250 s"``, or ``"none"`` for a run without that event."""
    return "none" if v is None else f"{v:.4f} s"


@click.command()
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@out_option("Write the run's figures (PNG and SVG) into this folder.", "--plots")
@json_option
@click.option("--speed", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Pace the replay at this many times simulated time (default: as fast as possible).")
@click.option("--edge-rule", default=None, help="Edge rule (default: the monitor's).")
@click.option("--detector", default=None, metavar="NAME",
              help="Detector, by its name in monitor.detectors.DETECTORS (default: the monitor's).")
@click.option("--metrics-out", type=click.Path(dir_okay=False), default=None,
              help="Write all metrics to this Parquet file.")
def replay(log: Path, out: Path | None, as_json: bool, speed: float | None, edge_rule: str | None,
           detector: str | None, metrics_out: str | None) -> None:
    """Replay a finished or crashed LOG through the monitor (same code as live)."""
    from monitor.online import Monitor, MonitorError, ParquetSink, summary_lines
    from sim.log import LogFormatError

    from .session import replay_log

    options = {k: v for k, v in (("edge_rule", edge_rule), ("detector_factory", detector)) if v is not None}
    with cli_errors(LogFormatError, MonitorError):
        result = replay_log(log, monitor=lambda scenario: Monitor(scenario, **options),
                            sinks=[ParquetSink(metrics_out)] if metrics_out else [], speed=speed,
                            snapshot_fractions=SNAPSHOT_FRACTIONS if out else ())
        if out:
            from .report import run_figures

            written = run_figures(result, out)
            click.echo(f"wrote {len(written)} figure files to {out}", err=True)
    run = result.run_summary
    if as_json:
        click.echo(json.dumps(run.to_dict()))
        return
    for line in summary_lines(result.summary):
        click.echo(line)
    angle = run.slip_angle_deg
    click.echo(f"  slip surface {'none' if angle is None else f'{angle:.1f} deg'}, "
               f"lead time {format_seconds(run.lead_time_s)}")
