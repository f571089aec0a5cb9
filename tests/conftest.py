"""Shared fixtures of the suite.  The folders follow the package's layers (docs/architecture.md);
this directory is on ``sys.path`` (pytest's rootdir-conftest rule), so tests import the plain
helper modules beside it: ``helpers`` (small settings, cameras, bit equality) and
``raster_reference`` (docs/rasterization.md in plain Python)."""
from pathlib import Path

import pytest

import helpers

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root():
    """The repository's root directory (data/, examples/, notebooks/ beside tests/)."""
    return REPO


@pytest.fixture
def small_settings():
    """A RenderSettings small enough for unit tests (64 x 48, 8 lights, 64^2 maps, 8 SSAO samples)."""
    return helpers.small_settings()
