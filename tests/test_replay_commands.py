import json

import pytest

from monitor.synthetic import crack_run
from slopewatch.cli import main
from sim.frame import RunEnd
from sim.log import LogWriter
from sim.scenario import load_scenario


@pytest.fixture(scope="module")
def crack_log(tmp_path_factory):
    s = load_scenario("paper")
    path = tmp_path_factory.mktemp("cmd") / "crack.mcap"
    with LogWriter(path, s.to_dict(), "test") as w:
        for r in crack_run(s, frames=90, crack_frame=60):
            w.finish(r) if isinstance(r, RunEnd) else w.write_record(r)
    return path


def test_replay_json_and_plots(runner, crack_log, tmp_path):
    result = runner.invoke(main, ["replay", str(crack_log), "--json", "--plots", str(tmp_path / "figs")])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["frames"] == 90 and summary["alarm_time_s"] == pytest.approx(0.06)
    names = {p.name for p in (tmp_path / "figs").iterdir()}
    for stem in ("e_velocity", "network_regions", "metrics_avg_degree", "metrics_avg_shortest_path",
                 "metrics_clustering", "velocity_0", "bond_breaks"):
        assert f"{stem}.png" in names and f"{stem}.svg" in names


def test_replay_text_and_errors(runner, crack_log, tmp_path):
    result = runner.invoke(main, ["replay", str(crack_log)])
    assert result.exit_code == 0 and "alarm (II avg_shortest_path) onset 0.0600 s" in result.output
    bad = tmp_path / "foreign.mcap"
    bad.write_bytes(b"not an mcap file at all")
    result = runner.invoke(main, ["replay", str(bad)])
    assert result.exit_code != 0 and "Traceback" not in result.output
    assert result.output.strip().startswith("Error:") and str(bad) in result.output
    assert len(result.output.strip().splitlines()) == 1
