"""The front door: ``python -m slopewatch``, the version, the re-exported API, and the check
that the generic top-level names are slopewatch's own."""

import os
import subprocess
import sys
from pathlib import Path

import slopewatch


def test_python_m_slopewatch_is_the_command():
    out = subprocess.run([sys.executable, "-m", "slopewatch", "--version"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"slopewatch, version {slopewatch.__version__}"


def test_every_public_name_resolves():
    missing = [n for n in slopewatch.__all__ if getattr(slopewatch, n, None) is None]
    assert not missing
    from monitor.online import Monitor, run
    from replay.studies.validate import validate
    from sim.log import open_log

    assert slopewatch.Monitor is Monitor and slopewatch.run_monitor is run
    assert slopewatch.validate is validate and slopewatch.open_log is open_log


def test_version_is_written_once():
    pyproject = (Path(slopewatch.__file__).parent.parent / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and 'version = {attr = "slopewatch.__version__"}' in pyproject
    import sim

    assert not hasattr(sim, "__version__")


def test_a_foreign_package_named_sim_is_refused(tmp_path):
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "__init__.py").write_text("")
    here = str(Path(slopewatch.__file__).parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), here])}
    out = subprocess.run([sys.executable, "-c", "import slopewatch"], capture_output=True, text=True,
                         env=env, timeout=120, cwd=tmp_path)
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: slopewatch: the top-level package 'sim' is ")
    assert str(tmp_path / "sim" / "__init__.py") in last and "another installed project" in last
