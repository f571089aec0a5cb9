"""pytest plugin: hybridocc reference buffers as fixtures, cached on disk, artifacts on failure.

Contract (docs/oracle.md, "pytest plugin"):

* ``hybridocc_reference`` -- a factory fixture.  ``hybridocc_reference("default-small")``,
  ``hybridocc_reference("sphere-small", seed=3)``, ``hybridocc_reference(RenderSettings(...),
  scene="plane")`` or ``hybridocc_reference(scene="bunny.glb", width=64, ...)`` returns a
  :class:`hybridocc.testing.Reference` (``ref["ao"]``, ``ref.inputs``, ``ref.path``,
  ``ref.assert_matches(candidate, layer=...)``; ``fed=True`` for a stage fed with the
  reference's own inputs, :mod:`hybridocc.oracle.fed`), rendered and exported on first use and cached
  under the cache directory, keyed by the configuration and ``OUTPUT_FORMAT_VERSION``
  (:func:`hybridocc.testing.reference`).  ``hybridocc_reference(store=STORE, key=KEY)`` or
  ``hybridocc_reference(store=STORE, scene="default", lights=128)`` returns an entry of a sweep
  store instead (:func:`hybridocc.testing.reference_from_store`, docs/sweep.md).
* ``--hybridocc-cache DIR`` -- the cache (default: ``hybridocc`` in pytest's cache directory,
  ``.pytest_cache/d/hybridocc``).  ``--hybridocc-update`` -- render every requested
  reference again, once per session.  ``--hybridocc-verify`` -- likewise, and warn where the
  cache held other bits than the fresh render (the one check against a cache rewritten whole;
  without it every cached reference is checked against its request, the cache's own index and
  its SHA-256s, and rendered again with a warning if it fails: :func:`hybridocc.testing.reference`).
* ``--hybridocc-artifacts DIR`` -- where ``ref.assert_matches`` writes the result, reference
  and diff images of a failing comparison, one sub-directory per test (default:
  ``hybridocc-artifacts`` in pytest's base temporary directory).  ``hybridocc_artifacts`` is
  that per-test directory (a Path, created only when something is written).  A failing test's
  report gets a "hybridocc artifacts" section, and the terminal summary lists them.

Loaded through the ``pytest11`` entry point of the hybridocc distribution, or explicitly with
``-p hybridocc.oracle.pytest_plugin`` / ``pytest_plugins = ["hybridocc.oracle.pytest_plugin"]``.
"""
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from ..errors import ParameterError
from .testing import Configuration, ReferenceMismatch, configuration, reference, reference_from_store


@dataclass
class _State:
    updated: set = field(default_factory=set)  # cache keys rendered again (update / verify) in this session
    artifacts: list = field(default_factory=list)  # (nodeid, [paths])


_STATE = pytest.StashKey[_State]()


def pytest_addoption(parser):
    group = parser.getgroup("hybridocc", "hybridocc reference renders")
    group.addoption("--hybridocc-cache", metavar="DIR", default=None,
                    help="cache of hybridocc reference exports (default: .pytest_cache/d/hybridocc)")
    group.addoption("--hybridocc-update", action="store_true", default=False,
                    help="render every requested hybridocc reference again (once per session)")
    group.addoption("--hybridocc-verify", action="store_true", default=False,
                    help="render every requested hybridocc reference again (once per session) and warn "
                         "where the cache held other bits")
    group.addoption("--hybridocc-artifacts", metavar="DIR", default=None,
                    help="where failing hybridocc comparisons write result, reference and diff images "
                         "(default: hybridocc-artifacts in pytest's base temporary directory)")


def pytest_configure(config):
    config.stash[_STATE] = _State()


def _cache_dir(config):
    option = config.getoption("hybridocc_cache")
    if option:
        return Path(option).absolute()
    cache = getattr(config, "cache", None)
    if cache is not None:
        return Path(cache.mkdir("hybridocc"))
    return None


def pytest_report_header(config):
    path = _cache_dir(config)
    return f"hybridocc: reference cache {path if path is not None else '(in the base temporary directory)'}"


@pytest.fixture(scope="session")
def hybridocc_cache_dir(pytestconfig, tmp_path_factory):
    """Root directory of the reference cache (a Path)."""
    path = _cache_dir(pytestconfig)
    return path if path is not None else tmp_path_factory.getbasetemp() / "hybridocc-cache"


@pytest.fixture(scope="session")
def _hybridocc_artifacts_root(pytestconfig, tmp_path_factory):
    option = pytestconfig.getoption("hybridocc_artifacts")
    return Path(option).absolute() if option else tmp_path_factory.getbasetemp() / "hybridocc-artifacts"


def _test_directory_name(nodeid):
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", nodeid).strip("_.")
    return name[-150:] or "test"


@pytest.fixture
def hybridocc_artifacts(request, _hybridocc_artifacts_root):
    """This test's artifact directory (a Path; created only when a comparison fails)."""
    return _hybridocc_artifacts_root / _test_directory_name(request.node.nodeid)


@pytest.fixture
def hybridocc_reference(request, hybridocc_cache_dir, hybridocc_artifacts):
    """Factory: ``hybridocc_reference(config=None, **kwargs)`` -> hybridocc.testing.Reference.

    ``config`` is a name of ``hybridocc.testing.CONFIGURATIONS``, a RenderSettings or a
    Configuration; ``kwargs`` (scene, probe, settings, shadow_maps, RenderSettings fields) go to
    :func:`hybridocc.testing.configuration`.  With ``store=STORE`` the reference is an entry of a
    sweep store instead, by ``key=`` or by parameters (``store=..., scene="default", lights=128``;
    :func:`hybridocc.testing.reference_from_store`).
    """
    state = request.config.stash[_STATE]
    update = request.config.getoption("hybridocc_update")
    verify = request.config.getoption("hybridocc_verify")

    def get(config=None, *, store=None, key=None, **kwargs):
        if store is not None or key is not None:  # an entry of a sweep store (docs/sweep.md)
            if store is None or config is not None:
                raise ParameterError("a store reference needs store=... and a key or parameters, no configuration")
            return reference_from_store(store, key, artifacts_dir=hybridocc_artifacts, **kwargs)
        conf = config if isinstance(config, Configuration) else configuration(config, **kwargs)
        key = conf.key()
        again = key not in state.updated  # update / verify render each reference once per session
        ref = reference(conf, cache_dir=hybridocc_cache_dir, update=update and again, verify=verify and again,
                        artifacts_dir=hybridocc_artifacts)
        state.updated.add(key)
        return ref

    return get


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    error = call.excinfo.value if call.excinfo is not None else None
    if isinstance(error, ReferenceMismatch):
        paths = [str(p) for p in error.artifacts.values()]
        report.sections.append(("hybridocc artifacts", "\n".join(paths)))
        state = item.config.stash.get(_STATE, None)
        if state is not None:
            state.artifacts.append((item.nodeid, paths))
    return report


def pytest_terminal_summary(terminalreporter, config):
    state = config.stash.get(_STATE, None)
    if not state or not state.artifacts:
        return
    terminalreporter.write_sep("-", "hybridocc comparison artifacts")
    for nodeid, paths in state.artifacts:
        terminalreporter.write_line(f"{nodeid}:")
        for path in paths:
            terminalreporter.write_line(f"    {path}")
