"""The demo end to end: a simulator child process, the live monitor, the figure."""

import io

from slopewatch.demo import run_demo, sim_command


def test_sim_command_runs_the_simulator_cli(tmp_path):
    cmd = sim_command("quick", "B", 3, tmp_path / "run.mcap", tmp_path / "cache")
    assert cmd[1:5] == ["-m", "slopewatch", "sim", "run"]
    assert cmd[cmd.index("--seed") + 1] == "3" and cmd[cmd.index("--plate") + 1] == "B"


def test_demo_runs_sim_and_live_monitor_as_two_processes(tmp_path, pile_cache, quick_pile):
    lines: list[str] = []
    out = io.StringIO()
    result = run_demo(tmp_path / "demo", cache_dir=pile_cache, echo=lines.append, stream=out)
    assert result.log.exists() and result.metrics.exists()
    assert [f.suffix for f in result.figure] == [".png", ".svg"]
    assert result.summary.status == "finished" and result.summary.frames > 10
    assert any(line.startswith("E probe peak downward velocity at") for line in lines)
    assert "summary:" in out.getvalue() and "  II  <k>=" in out.getvalue()
