from slopewatch.cli import main


def test_help_lists_commands(runner):
    result = runner.invoke(main, ["--help"])
    assert result.exit_code == 0, result.output
    assert "slopewatch" in result.output


def test_help_imports_no_heavy_modules():
    import subprocess
    import sys

    code = ("import sys; from slopewatch.cli import main; "
            "from click.testing import CliRunner; CliRunner().invoke(main, ['--help']); "
            "print(','.join(m for m in ('numba', 'matplotlib', 'igraph', 'mcap') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
