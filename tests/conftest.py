"""Shared fixtures: click's CliRunner, the quick pile, short scenario files, synthetic frames."""

import math
import re

import numpy as np
import pytest
from click.testing import CliRunner

from sim.frame import Contacts, Frame, Particles


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="session")
def pile_cache(tmp_path_factory):
    """One pile cache folder for the whole test session (the quick pile is packed once)."""
    return tmp_path_factory.mktemp("pile-cache")


@pytest.fixture(scope="session")
def quick_pile(pile_cache):
    """The packed, bonded pile of the built-in ``quick`` scenario (built once per session).

    Packed in a child process with ``NUMBA_NUM_THREADS=1`` (read only at numba's import): the
    engine's parallel step synchronises its threads every step, and on a busy machine that made
    packing this pile 8-13x slower (261-425 s instead of 32 s, measured with four test suites
    sharing 2 cores). The child writes the cache; this process then reads it.
    """
    import os
    import subprocess
    import sys

    from sim.packing import load_or_build_pile
    from sim.scenario import load_scenario

    code = ("import sys; from sim.packing import load_or_build_pile; from sim.scenario import load_scenario; "
            "load_or_build_pile(load_scenario('quick'), sys.argv[1])")
    subprocess.run([sys.executable, "-c", code, str(pile_cache)], check=True,
                   env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    pile = load_or_build_pile(load_scenario("quick"), pile_cache)
    assert pile.facts["cached"], "the child process packed a different pile than this process asks for"
    return pile


def _lattice_frame(positions: np.ndarray, d: float, index: int = 0, t: float = 0.0) -> Frame:
    """Grains of diameter ``d`` at ``positions`` (m); neighbours closer than 1.01 d are bonded contacts."""
    n = len(positions)
    parts = Particles.from_arrays(id=np.arange(n), x=positions[:, 0], y=positions[:, 1],
                                  vx=np.zeros(n), vy=np.zeros(n), omega=np.zeros(n),
                                  radius=np.full(n, d / 2))
    diff = positions[:, None, :] - positions[None, :, :]
    dist = np.linalg.norm(diff, axis=2)
    i, j = np.nonzero(np.triu(dist < 1.01 * d, k=1))
    m = len(i)
    cons = Contacts.from_arrays(i=i, j=j, fn=np.ones(m), fn_contact=np.ones(m), fn_bond=np.zeros(m),
                                ft=np.zeros(m), bonded=np.ones(m))
    return Frame(index=index, t=t, particles=parts, contacts=cons)


def _hex_pile(d=0.003, nx=40, ny=25):
    pts = [((ix + 0.5 * (iy % 2)) * d, iy * d * math.sqrt(3) / 2) for iy in range(ny) for ix in range(nx)]
    return np.array(pts)


@pytest.fixture(scope="session")
def lattice_frame():
    """``lattice_frame(positions, d, index=0, t=0.0) -> Frame`` (see :func:`_lattice_frame`)."""
    return _lattice_frame


@pytest.fixture(scope="session")
def hex_pile():
    """``hex_pile(d=0.003, nx=40, ny=25)``: (nx*ny, 2) positions of a hexagonal packing, m."""
    return _hex_pile


@pytest.fixture
def short_quick(tmp_path):
    """A scenario file: the built-in quick scenario with a 0.02 s run and 2 ms frames (the
    same pile, so the session's packed quick pile serves it)."""
    from importlib import resources

    text = resources.files("sim").joinpath("scenarios", "quick.toml").read_text()
    text = re.sub(r"^duration_s = .*$", "duration_s = 0.02", text, count=1, flags=re.M)
    text = re.sub(r"^frame_interval_s = [0-9.]+", "frame_interval_s = 0.002", text, count=1, flags=re.M)
    path = tmp_path / "short_quick.toml"
    path.write_text(text)
    return path


@pytest.fixture
def cli_cache(tmp_path, pile_cache, monkeypatch):
    """``$SLOPEWATCH_CACHE`` for a command run: its piles are the session's pile cache."""
    root = tmp_path / "cache"
    root.mkdir()
    (root / "piles").symlink_to(pile_cache, target_is_directory=True)
    monkeypatch.setenv("SLOPEWATCH_CACHE", str(root))
    return root
