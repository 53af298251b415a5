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
    """The packed, bonded pile of the built-in ``quick`` scenario (built once per session)."""
    from sim.packing import load_or_build_pile
    from sim.scenario import load_scenario

    return load_or_build_pile(load_scenario("quick"), pile_cache)
