"""Shared fixtures of the suite.  The folders follow the package's layers (docs/architecture.md);
this directory is on ``sys.path`` (pytest's rootdir-conftest rule), so tests import the plain
helper modules beside it: ``helpers`` (small settings, cameras, bit equality),
``raster_reference`` (docs/rasterization.md in plain Python) and ``s3_server`` (an S3 server on
loopback for the object-store tests; its fixtures are registered here, once for the session)."""
from pathlib import Path

import pytest

import helpers
from s3_server import s3_server, s3_store_url  # noqa: F401 - fixtures: one loopback S3 server a session

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root():
    """The repository's root directory (data/, examples/, notebooks/ beside tests/)."""
    return REPO


@pytest.fixture
def small_settings():
    """A RenderSettings small enough for unit tests (64 x 48, 8 lights, 64^2 maps, 8 SSAO samples)."""
    return helpers.small_settings()
