"""This project's test set-up: the client on the path, a GL context or a named skip, a frame cache."""
import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

from hybridocc_gl import Inputs, Renderer, context_unavailable, create_context  # noqa: E402

import configurations  # noqa: E402


@pytest.fixture(scope="session")
def gl_context():
    """A headless OpenGL 4.3 context; the test is skipped, with the reason, where there is none."""
    reason = context_unavailable()
    if reason is not None:
        pytest.skip(reason)
    return create_context()


def _env_bugs():
    return [b for b in os.environ.get("HYBRIDOCC_GL_BUG", "").split(",") if b]


_RENDERERS = {}
_FRAMES = {}


@pytest.fixture(scope="session")
def renderer(gl_context):
    """``renderer(bugs=None, config=None)``: one compiled Renderer per set of seeded bugs and batch
    size (that of configuration ``config``, configurations.batch_size), shared by the session.

    ``bugs=None`` is the client as configured: correct, or with the bugs named in
    $HYBRIDOCC_GL_BUG (``HYBRIDOCC_GL_BUG=bias_halved pytest`` shows the suite catching one)."""
    def get(bugs=None, config=None):
        key = (frozenset(_env_bugs() if bugs is None else bugs), configurations.batch_size(config))
        if key not in _RENDERERS:
            _RENDERERS[key] = Renderer(gl_context, bugs=key[0], batch_size=key[1])
        return _RENDERERS[key]
    return get


@pytest.fixture
def config_reference(hybridocc_reference):
    """``config_reference(name)``: the oracle's export of a configuration of configurations.py."""
    def get(name):
        if name == "edges":
            return configurations.edges_reference(hybridocc_reference)
        return configurations.reference(hybridocc_reference, name)
    return get


@pytest.fixture
def frame(config_reference, renderer):
    """``frame(name, bugs=())`` -> (reference, inputs, the client's whole frame, its shadow maps)."""
    def get(name, bugs=None):
        ref = config_reference(name)
        bugs = frozenset(_env_bugs() if bugs is None else bugs)
        key = (str(ref.path), bugs)
        if key not in _FRAMES:
            r = renderer(bugs, name)
            inp = Inputs.from_export(ref.inputs)
            _FRAMES[key] = (inp, r.render(inp), r.shadow_maps(inp, ref.inputs["shadow_map_indices"]))
        inp, out, maps = _FRAMES[key]
        return ref, inp, out, maps
    return get
