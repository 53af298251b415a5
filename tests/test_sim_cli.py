from slopewatch.cli import main


def test_sim_help_lists_pack_and_run(runner):
    result = runner.invoke(main, ["sim", "--help"])
    assert result.exit_code == 0, result.output
    assert "pack" in result.output and "run" in result.output


def test_run_help_names_every_option(runner):
    result = runner.invoke(main, ["sim", "run", "--help"])
    assert result.exit_code == 0
    for option in ("--scenario", "--seed", "--plate", "--duration", "--frame-interval",
                   "--strength-reduction", "--dt", "--out", "--cache-dir"):
        assert option in result.output


def test_pack_prints_pile_facts(runner, quick_pile, pile_cache):
    result = runner.invoke(main, ["sim", "pack", "--scenario", "quick", "--cache-dir", str(pile_cache), "--quiet"])
    assert result.exit_code == 0, result.output
    assert f"particles {quick_pile.n_particles}" in result.output
    assert "cached pile" in result.output and "at rest" in result.output


def test_run_writes_a_log_file(runner, quick_pile, pile_cache, tmp_path):
    out = tmp_path / "q.mcap"
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--duration", "0.01",
                                  "--frame-interval", "0.005", "--plate", "B", "--cache-dir", str(pile_cache),
                                  "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 0
    assert "3 frames" in result.output


def test_run_streams_the_log_on_stdout(quick_pile, pile_cache):
    from click.testing import CliRunner

    runner = CliRunner(mix_stderr=False) if "mix_stderr" in CliRunner.__init__.__code__.co_varnames else CliRunner()
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--duration", "0.005",
                                  "--frame-interval", "0.005", "--cache-dir", str(pile_cache), "--out", "-"])
    assert result.exit_code == 0, result.stderr
    assert result.stdout_bytes.startswith(b"\x89MCAP")
    assert "frames to -" in result.stderr


def test_blow_up_is_one_line_naming_step_time_and_dt(runner, quick_pile, pile_cache, tmp_path):
    out = tmp_path / "bad.mcap"
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--duration", "0.02", "--dt", "1e-4",
                                  "--cache-dir", str(pile_cache), "--out", str(out), "--quiet"])
    assert result.exit_code == 1
    error = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(error) == 1 and "blew up at step" in error[0] and "smaller time step" in error[0]
    assert "Traceback" not in result.output and out.exists()


def test_bad_options_are_one_line_errors(runner, tmp_path):
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--plate", "Z", "--out", str(tmp_path / "x")])
    assert result.exit_code == 1 and "unknown plate position 'Z'" in result.output
    result = runner.invoke(main, ["sim", "pack", "--scenario", str(tmp_path / "nope.toml")])
    assert result.exit_code == 1 and "no such scenario file" in result.output
    result = runner.invoke(main, ["sim", "run", "--scenario", "quick", "--duration", "-1", "--out", "-"])
    assert result.exit_code == 1 and "run.duration must be > 0" in result.output


def test_run_with_monitor_attaches_a_live_monitor_process(tmp_path, pile_cache, quick_pile):
    import subprocess
    import sys

    log = tmp_path / "live.mcap"
    out = subprocess.run([sys.executable, "-m", "slopewatch", "sim", "run", "--scenario", "quick",
                          "--duration", "0.02", "--cache-dir", str(pile_cache), "--out", str(log),
                          "--quiet", "--monitor"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "summary:" in out.stdout and "status finished" in out.stdout
    assert log.exists()
