"""``slopewatch validate``, ``srm``, ``sweep`` and ``demo`` through click's CliRunner, on the
quick pile with short runs (``short_quick``: 0.02 s; the session's packed pile is reused)."""

import json

import pyarrow.parquet as pq
import pytest

from slopewatch.cli import main


def test_validate_prints_rows_and_checks_as_json(runner, short_quick, cli_cache, quick_pile, tmp_path):
    out = tmp_path / "report"
    result = runner.invoke(main, ["validate", "--scenario", str(short_quick), "--positions", "A",
                                  "--no-rest-run", "--workers", "1", "--runs-dir", str(tmp_path / "runs"),
                                  "--out", str(out), "--json"])
    j = json.loads(result.stdout.splitlines()[-1])
    # a 0.02 s run is too short for A to alarm: the check fails, so the exit status is 1
    assert result.exit_code == (0 if j["passed"] else 1), result.output
    (row,) = j["rows"]
    assert row["position"] == "A" and row["seed"] == 1 and row["error"] is None and row["frames"] == 11
    assert row["x_mm"] == row["plate_x_mm"] == pytest.approx(-22.5)
    assert [c["name"] for c in j["checks"]] == ["A alarms near its E peak"]
    assert pq.read_table(out / "validation.parquet").num_rows == 1 and (out / "validation.md").exists()


def test_srm_writes_its_table_and_figure(runner, short_quick, cli_cache, quick_pile, tmp_path):
    out = tmp_path / "srm"
    result = runner.invoke(main, ["srm", "--scenario", str(short_quick), "--positions", "A", "--k-min", "1",
                                  "--k-max", "4", "--tolerance", "3", "--workers", "1",
                                  "--runs-dir", str(tmp_path / "runs"), "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    j = json.loads(result.stdout)
    # k = 1 first; failed there (still moving when the short run ends) the search stops, else
    # k = 4 ends it (bracketed within the tolerance 3, or stable to the top)
    ks = [r["k"] for r in j["runs"]]
    assert ks == ([1.0] if j["runs"][0]["failed"] else [1.0, 4.0]) and j["positions"]["A"]["runs"] == len(ks)
    table = pq.read_table(out / "srm_runs.parquet").to_pylist()
    assert [r["k"] for r in table] == ks and {"failed", "log", "alarm_time_s", "final_e_speed_m_s"} <= set(table[0])
    assert (out / "srm_e_speed.png").exists()


def test_sweep_runs_every_combination_and_resumes(runner, cli_cache, quick_pile, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "quick"\n[parameters]\n"run.duration_s" = [0.01]\n'
                    '"run.frame_interval_s" = [0.002]\n"plate.position" = ["A", "B"]\n')
    out = tmp_path / "sweep"
    result = runner.invoke(main, ["sweep", str(spec), "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "2 runs in" in result.stdout and "(0 failed)" in result.stdout
    rows = pq.read_table(out / "sweep.parquet").to_pylist()
    assert [r["plate.position"] for r in rows] == ["A", "B"] == [r["plate_position"] for r in rows]
    assert all(r["error"] is None and r["frames"] == 6 for r in rows)
    again = runner.invoke(main, ["sweep", str(spec), "--workers", "1", "--out", str(out)])
    assert again.exit_code == 0 and "[1/2]" not in again.output  # nothing left to run


def test_sweep_spec_error_is_one_line(runner, tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('scenario = "quick"\n[parameters]\n"plate.speed_mm_s" = []\n')
    result = runner.invoke(main, ["sweep", str(spec)])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [f"Error: {spec}: parameters.plate.speed_mm_s must be a "
                                                  "non-empty list of values"]


def test_demo_command_writes_its_files(runner, short_quick, cli_cache, quick_pile, tmp_path):
    out = tmp_path / "demo"
    result = runner.invoke(main, ["demo", "--scenario", str(short_quick), "--out", str(out), "--every", "5"])
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} == {"run.mcap", "metrics.parquet", "demo.png", "demo.svg"}
    assert "summary: 11 frames, status finished" in result.output
    assert f"wrote {out / 'run.mcap'}" in result.output
