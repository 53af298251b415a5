"""Shared fixtures: click's CliRunner and a temporary folder for logs."""

import pytest
from click.testing import CliRunner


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
