"""``slopewatch monitor``: a thin click wrapper over :mod:`monitor.online`.

The library is imported inside the command body so ``--help`` stays instant.
"""

from __future__ import annotations

import sys

import click

from sim.cli_options import cli_errors


@click.command()
@click.argument("log", metavar="LOG|-")
@click.option("--follow", is_flag=True, help="Attach to a log still being written; end on its end "
              "marker or when the writer is gone.")
@click.option("--json", "as_json", is_flag=True,
              help="JSON lines, one object per event (type = metrics, alarm, lag, summary).")
@click.option("--metrics-out", type=click.Path(dir_okay=False), help="Write all metrics to this Parquet file.")
@click.option("--mcap-out", type=click.Path(dir_okay=False), help="Write metrics and alarms as JSON MCAP channels.")
@click.option("--edge-rule", default="persistent", show_default=True,
              help="all | compressive | strong | bonds | persistent | persistent:K")
@click.option("--regions", "regions_file", type=click.Path(dir_okay=False),
              help="TOML file of region polygons in mm (default: the five regions I-V).")
@click.option("--membership", type=click.Choice(["initial", "current"]), default="initial", show_default=True,
              help="A grain's region: where it was in the first frame, or where it is now.")
@click.option("--watch", "watch", multiple=True, metavar="METRIC",
              help="Metric(s) of the alarm region the detector watches (repeatable; the first is the "
                   "summary's alarm). Default avg_shortest_path; e.g. --watch avg_shortest_path --watch efficiency.")
@click.option("--detector", default="jump", show_default=True, metavar="NAME",
              help="Detector on the watched metric(s), by its name in monitor.detectors.DETECTORS.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Text output: print the alarm region's metrics every N frames.")
@click.option("--stall-timeout", type=click.FloatRange(min=0, min_open=True), default=None,
              help="--follow: give up when the log has not grown for this many seconds.")
def monitor(log, follow, as_json, metrics_out, mcap_out, edge_rule, regions_file, membership, watch,
            detector, every, stall_timeout):
    """Follow a frame log, print force-chain metrics and raise the instability alarm.

    LOG is a log file (finished, crashed, or with --follow still being written) or - for a
    stream on stdin. Ends with a summary: the alarm time beside the E velocity peak time.
    """
    from sim.log import LogFormatError, open_records
    from sim.outputs import refuse_overwriting_inputs

    from .network import make_edge_rule
    from .online import LagMeter, Monitor, MonitorError, prepare_live, run
    from .sinks import JsonLinesSink, McapSink, ParquetSink, TextSink
    from .regions import RegionError, default_regions, load_regions

    if log == "-" and follow:
        raise click.UsageError("--follow needs a file; a stream on stdin is followed anyway")
    with cli_errors(LogFormatError, RegionError, MonitorError):
        refuse_overwriting_inputs([metrics_out, mcap_out], [log, regions_file])
        rule = make_edge_rule(edge_rule)
        layout = load_regions(regions_file) if regions_file else None
        if follow or log == "-":
            prepare_live()  # while nothing waits: the first frame's latency is then like the rest
        reader, scenario = open_records(log, follow=follow, stdin=sys.stdin.buffer, stall_timeout=stall_timeout)
        with reader:
            layout = layout or default_regions(scenario)
            mon = Monitor(scenario, edge_rule=rule, regions=layout, membership=membership,
                          watch=[(layout.alarm_region, m) for m in watch] if watch else None,
                          detector_factory=detector)
            out = sys.stdout
            sinks = [JsonLinesSink(out) if as_json else TextSink(out, region=mon.layout.alarm_region, every=every)]
            if metrics_out:
                sinks.append(ParquetSink(metrics_out))
            if mcap_out:
                sinks.append(McapSink(mcap_out))
            run(reader, mon, sinks, lag=LagMeter() if (follow or log == "-") else None)
