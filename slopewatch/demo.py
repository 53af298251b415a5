"""The demo: a simulator and a live monitor as two processes, the alarm, and a figure.

:func:`run_demo` packs the built-in pile (once; cached), starts ``slopewatch sim run`` in a
child process writing the frame log, follows that log as it grows with the same monitor code
as ``slopewatch monitor --follow``, prints the zone II metrics as they update and the alarm
when it fires, and at the end the E velocity peak time beside the alarm time. It writes the
log, the metrics table and a figure into one folder.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from monitor.online import Monitor, ParquetSink, Summary, TextSink, run
from sim.log import open_records


#: how long the monitor waits for the simulator to create the log, s
_WAIT_FOR_LOG_S = 120.0


@dataclass(frozen=True)
class DemoResult:
    """Where the demo wrote its files and what the monitor concluded."""

    folder: Path
    log: Path
    metrics: Path
    figure: list[Path]
    summary: Summary


def sim_command(scenario: str, position: str, seed: int | None, out: Path,
                cache_dir: Path | None = None, extra: tuple[str, ...] = ()) -> list[str]:
    """The child-process command line that runs the simulator (``slopewatch sim run``)."""
    cmd = [sys.executable, "-m", "slopewatch", "sim", "run", "--scenario", scenario, "--plate", position,
           "--out", str(out), "--quiet"]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    if cache_dir is not None:
        cmd += ["--cache-dir", str(cache_dir)]
    return cmd + list(extra)


def run_demo(folder: str | Path = "slopewatch-demo", *, scenario: str = "quick", position: str | None = "B",
             seed: int | None = None, every: int | None = None, cache_dir: Path | None = None,
             echo: Callable[[str], None] = print, stream=None) -> DemoResult:
    """Run the demo (see the module docstring) and return where its outputs are.

    Parameters
    ----------
    folder : output folder (created); holds ``run.mcap``, ``metrics.parquet``, ``demo.png/.svg``
    scenario, position, seed : the run; by default the built-in ``quick`` scenario at B, the
        paper's showcase: in its seed-1 pile the block beyond the plate slides 6.8 mm along a
        44 deg crack, the alarm comes 1 ms after the crack runs through to the face (0.026 s)
        and the E peak at 0.084 s (at B the quick pile slid in 5 packings of 5). None = the
        scenario's own position
    every : print the zone II metrics every this many frames (default: about 25 lines a run)
    """
    from sim.packing import load_or_build_pile
    from sim.scenario import load_scenario, plate_override

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    log_path, metrics_path = folder / "run.mcap", folder / "metrics.parquet"
    for stale in (log_path, metrics_path):
        stale.unlink(missing_ok=True)

    s = load_scenario(scenario).with_overrides(seed=seed, **plate_override(position))
    position = s.plate.position or f"{s.plate.x * 1e3:g}"
    if every is None:
        every = max(1, round(s.run.duration / s.run.frame_interval / 25))
    echo(f"slopewatch demo: scenario {s.name!r}, plate at {position} (x = {s.plate.x * 1e3:.1f} mm), "
         f"seed {s.seed}, {s.run.duration:.2f} s of loading at {s.plate.speed * 1e3:.1f} mm/s")
    echo("packing the settled, bonded pile (cached after the first run) ...")
    pile = load_or_build_pile(s, cache_dir)
    echo(f"  {pile.facts['particles']} grains, {pile.facts['bonds_intact']} bonds"
         f"{' (from the cache)' if pile.facts['cached'] else ''}")

    echo(f"starting the simulator (child process) -> {log_path}")
    child = subprocess.Popen(sim_command(scenario, position, s.seed, log_path, cache_dir),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        echo("monitor attached; zone II metrics as frames arrive (<k> avg degree, C clustering, "
             "L avg shortest path):")
        try:
            reader, log_scenario = open_records(log_path, follow=True, wait_timeout=_WAIT_FOR_LOG_S)
        except FileNotFoundError:
            reader = None
        if reader is not None:
            with reader:
                mon = Monitor(log_scenario)
                summary = run(reader, mon, [TextSink(stream, region=mon.layout.alarm_region, every=every),
                                            ParquetSink(metrics_path)])
    finally:
        _, err = child.communicate()
    if child.returncode != 0 or reader is None:
        last = (err.decode(errors="replace").strip().splitlines() or ["(no message)"])[-1]
        raise RuntimeError(f"the simulator failed (exit {child.returncode}): {last}")

    from replay.report import demo_figure

    figure = demo_figure(log_path, metrics_path, summary, folder / "demo")
    echo(f"E probe peak downward velocity at {_t(summary.e_peak_time_s)}; "
         f"alarm onset at {_t(summary.alarm_time_s)} (detected {_t(summary.alarm_detected_time_s)})")
    echo(f"wrote {log_path}, {metrics_path}, {figure[0]}")
    return DemoResult(folder=folder, log=log_path, metrics=metrics_path, figure=figure, summary=summary)


def _t(v: float | None) -> str:
    return "none" if v is None else f"{v:.3f} s"
