"""Shared fixtures: click's CliRunner and a temporary folder for logs."""

import pytest
from click.testing import CliRunner


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()
