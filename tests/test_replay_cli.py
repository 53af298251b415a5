from slopewatch.cli import main


def test_help_lists_commands(runner):
    from slopewatch.cli import SUBCOMMANDS

    result = runner.invoke(main, ["--help"])
    assert result.exit_code == 0, result.output
    listed = result.output.split("Commands:")[1].splitlines()
    names = [line.split()[0] for line in listed if line.strip()]
    assert names == sorted(SUBCOMMANDS) == ["demo", "log", "monitor", "replay", "sim", "srm", "sweep", "validate"]
    for name in names:  # and each resolves to a command whose own --help works
        sub = runner.invoke(main, [name, "--help"])
        assert sub.exit_code == 0 and "Usage:" in sub.output, (name, sub.output)


def test_help_imports_no_heavy_modules():
    import subprocess
    import sys

    code = ("import sys; from slopewatch.cli import main; "
            "from click.testing import CliRunner; CliRunner().invoke(main, ['--help']); "
            "print(','.join(m for m in ('numba', 'matplotlib', 'igraph', 'mcap') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
