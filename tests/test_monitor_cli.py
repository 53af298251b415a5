"""`slopewatch monitor` through click's CliRunner (and once as a live process)."""

import json
import subprocess
import sys

import pytest

from monitor.cli import monitor
from monitor.synthetic import write_crack_log
from sim.scenario import load_scenario

FRAMES, CRACK = 36, 26


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "crack.mcap"
    write_crack_log(path, load_scenario("paper"), frames=FRAMES, crack_frame=CRACK)
    return path


def test_text_output_has_metrics_alarm_and_summary(runner, log_path):
    result = runner.invoke(monitor, [str(log_path), "--every", "10"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert sum(line.startswith("t=") for line in lines) == 4          # frames 0, 10, 20, 30
    assert any(line.startswith("ALARM") and "region II" in line for line in lines)
    assert "summary: 36 frames, status finished" in result.output


def test_json_and_table_outputs(runner, log_path, tmp_path):
    out = tmp_path / "m.parquet"
    result = runner.invoke(monitor, [str(log_path), "--json", "--metrics-out", str(out),
                                     "--mcap-out", str(tmp_path / "m.mcap")])
    assert result.exit_code == 0, result.output
    events = [json.loads(s) for s in result.output.splitlines()]
    summary = events[-1]
    assert summary["type"] == "summary" and summary["frames"] == FRAMES
    assert summary["alarm_time_s"] == pytest.approx(CRACK * 1e-3)
    import pyarrow.parquet as pq
    assert pq.read_table(out).num_rows == 5 * FRAMES
    assert (tmp_path / "m.mcap").stat().st_size > 0


def test_stdin_stream(runner, log_path):
    result = runner.invoke(monitor, ["-", "--json"], input=log_path.read_bytes())
    assert result.exit_code == 0, result.output
    assert json.loads(result.output.splitlines()[-1])["frames"] == FRAMES


def test_user_regions_and_edge_rule(runner, log_path, tmp_path):
    regions = tmp_path / "r.toml"
    regions.write_text('[[region]]\nname = "crest"\npolygon_mm = [[-70, 10], [0, 10], [0, 60], [-70, 60]]\n')
    result = runner.invoke(monitor, [str(log_path), "--json", "--regions", str(regions),
                                     "--edge-rule", "all"])
    assert result.exit_code == 0, result.output
    events = [json.loads(s) for s in result.output.splitlines()]
    assert {e["region"] for e in events if e["type"] == "metrics"} == {"crest"}
    assert events[-1]["alarm_region"] == "crest" and events[-1]["edge_rule"] == "all"


def test_watch_more_metrics(runner, log_path):
    result = runner.invoke(monitor, [str(log_path), "--json", "--watch", "avg_shortest_path",
                                     "--watch", "efficiency"])
    assert result.exit_code == 0, result.output
    summary = [json.loads(s) for s in result.output.splitlines()][-1]
    assert summary["alarm_metric"] == "avg_shortest_path"
    assert {a["metric"] for a in summary["alarms"]} <= {"avg_shortest_path", "efficiency"}
    bad = runner.invoke(monitor, [str(log_path), "--watch", "diameter"])
    assert bad.exit_code == 1 and "watched metric 'diameter'" in bad.output


@pytest.mark.parametrize("args, message", [
    (["{missing}"], "no such log file"),
    (["{log}", "--edge-rule", "nope"], "unknown edge rule"),
    (["{log}", "--regions", "{missing}"], "no such region file"),
    (["{garbage}"], "garbage"),
])
def test_errors_are_one_line(runner, log_path, tmp_path, args, message):
    garbage = tmp_path / "garbage"
    garbage.write_bytes(b"not a log at all" * 10)
    names = {"log": str(log_path), "missing": str(tmp_path / "none.mcap"), "garbage": str(garbage)}
    result = runner.invoke(monitor, [a.format(**names) for a in args])
    assert result.exit_code == 1
    assert message in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_truncated_log_warns_and_summarises(runner, log_path, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = log_path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    result = runner.invoke(monitor, [str(cut), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads([s for s in result.output.splitlines() if s.startswith("{")][-1])
    assert summary["type"] == "summary" and 0 < summary["frames"] < FRAMES
    assert summary["status"] == "incomplete"


def test_live_follow_in_two_processes(tmp_path):
    path = tmp_path / "live.mcap"
    writer = subprocess.Popen([sys.executable, "-m", "monitor.synthetic", str(path), "0.01",
                               str(FRAMES), str(CRACK)], stderr=subprocess.DEVNULL)
    try:
        # the monitor may start before the file exists: follow waits for it
        out = subprocess.run([sys.executable, "-m", "slopewatch", "monitor", str(path), "--follow",
                              "--json"], capture_output=True, text=True, timeout=120)
    finally:
        writer.wait(timeout=60)
    assert out.returncode == 0, out.stderr
    events = [json.loads(s) for s in out.stdout.splitlines()]
    assert events[-1]["frames"] == FRAMES and events[-1]["status"] == "finished"
    assert [e for e in events if e["type"] == "alarm"][0]["onset_frame"] == CRACK
