"""``slopewatch log info/export/recover`` through click's CliRunner (via the lazy root group)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from slopewatch.cli import main
from sim.frame import Frame
from tests.log_samples import CODE_VERSION, SCENARIO, as_v2, make_records, write_log


@pytest.fixture
def logs(tmp_path):
    records = make_records(5, seed=8)
    finished = tmp_path / "run.mcap"
    write_log(finished, records)
    crashed = tmp_path / "crashed.mcap"
    data = finished.read_bytes()
    crashed.write_bytes(data[: len(data) // 2])
    return finished, crashed, [r for r in records if isinstance(r, Frame)]


def _single_line_error(result, *needles):
    assert result.exit_code != 0
    assert result.exception is None or isinstance(result.exception, SystemExit)  # no traceback
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_info_json(runner, logs):
    finished, _, frames = logs
    result = runner.invoke(main, ["log", "info", str(finished), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert {"frames", "finished", "t_start_s", "t_end_s", "channels", "scenario", "code_version",
            "format_version"} <= set(info)
    assert info["frames"] == 5 and info["finished"] is True
    assert (info["t_start_s"], info["t_end_s"]) == (0.0, frames[-1].t)
    assert info["channels"]["/frames"]["messages"] == 5
    assert info["channels"]["/run_end"]["messages"] == 1
    assert info["scenario"]["plate"]["x"] == SCENARIO["plate"]["x"]
    assert info["code_version"] == CODE_VERSION and result.stderr == ""


def test_info_text(runner, logs):
    finished, _, _ = logs
    result = runner.invoke(main, ["log", "info", str(finished)])
    assert result.exit_code == 0, result.output
    assert "frames    5 (0 .. 0.004 s)" in result.stdout
    assert "run       finished" in result.stdout
    assert "plate B at x = -62.5 mm" in result.stdout
    assert "/bond_breaks" in result.stdout


def test_info_on_a_crashed_log_warns_on_one_stderr_line(runner, logs):
    _, crashed, _ = logs
    result = runner.invoke(main, ["log", "info", str(crashed), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["finished"] is False and info["truncated_at"] is not None
    warning = result.stderr.strip().splitlines()
    assert len(warning) == 1 and warning[0].startswith("warning: ")
    assert f"read {info['frames']} complete frame(s)" in warning[0]
    assert f"byte {info['truncated_at']}" in warning[0]


def test_errors_are_one_line(runner, tmp_path):
    _single_line_error(runner.invoke(main, ["log", "info", str(tmp_path / "missing.mcap")]),
                       "missing.mcap", "no such log")
    foreign = tmp_path / "notes.txt"
    foreign.write_text("hello, not a log at all")
    _single_line_error(runner.invoke(main, ["log", "info", str(foreign)]),
                       "notes.txt", "not an MCAP file", "byte 0")
    _single_line_error(runner.invoke(main, ["log", "export", str(foreign), "--out", str(tmp_path / "o")]),
                       "not an MCAP file")


def test_export(runner, logs, tmp_path):
    import pyarrow.parquet as pq

    finished, _, frames = logs
    out = tmp_path / "tables"
    result = runner.invoke(main, ["log", "export", str(finished), "--out", str(out), "--every", "2"])
    assert result.exit_code == 0, result.output
    assert "from 3 frames" in result.stdout
    particles = pq.read_table(out / "particles.parquet")
    contacts = pq.read_table(out / "contacts.parquet")
    assert sorted(set(particles.column("frame").to_pylist())) == [0, 2, 4]
    assert {"frame", "t", "id", "x", "y", "vx", "vy", "omega", "radius"} <= set(particles.column_names)
    assert {"frame", "t", "i", "j", "fn", "ft", "bonded"} <= set(contacts.column_names)
    last = contacts.filter(contacts.column("frame").to_numpy() == 4)
    np.testing.assert_array_equal(last.column("ft").to_numpy(), as_v2(frames[4]).contacts.ft)
    bad = runner.invoke(main, ["log", "export", str(finished), "--out", str(out), "--every", "0"])
    assert bad.exit_code == 2 and "--every" in bad.stderr


def test_recover(runner, logs, tmp_path):
    _, crashed, _ = logs
    out = tmp_path / "fixed.mcap"
    result = runner.invoke(main, ["log", "recover", str(crashed), str(out)])
    assert result.exit_code == 0, result.output
    assert "added an end-of-run marker" in result.stdout
    assert result.stderr.startswith("warning: ") and len(result.stderr.strip().splitlines()) == 1
    info = json.loads(runner.invoke(main, ["log", "info", str(out), "--json"]).stdout)
    assert info["finished"] and info["indexed"] and info["run_end"]["status"] == "error"
    assert info["truncated_at"] is None
    _single_line_error(runner.invoke(main, ["log", "recover", str(out), str(out)]), "refusing to overwrite")


def test_log_help_lists_the_commands(runner):
    result = runner.invoke(main, ["log", "--help"])
    assert result.exit_code == 0
    for name in ("info", "export", "recover"):
        assert name in result.stdout
