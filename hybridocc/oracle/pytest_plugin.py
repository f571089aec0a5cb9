"""pytest plugin: hybridocc reference buffers as fixtures, cached on disk or read from a sweep
store, artifacts on failure.

Contract (docs/oracle.md, "pytest plugin"):

* ``hybridocc_reference`` -- a factory fixture.  ``hybridocc_reference("default-small")``,
  ``hybridocc_reference("sphere-small", seed=3)``, ``hybridocc_reference(RenderSettings(...),
  scene="plane")`` or ``hybridocc_reference(scene="bunny.glb", width=64, ...)`` returns a
  :class:`hybridocc.testing.Reference` (``ref["ao"]``, ``ref.inputs``, ``ref.path``,
  ``ref.assert_matches(candidate, layer=...)``; ``fed=True`` for a stage fed with the
  reference's own inputs, :mod:`hybridocc.oracle.fed`) of that configuration's export:

  - without a store, rendered and exported on first use and cached under the cache directory,
    keyed by the configuration and ``OUTPUT_FORMAT_VERSION`` (:func:`hybridocc.testing.reference`);
  - with a store (``--hybridocc-store`` / ini ``hybridocc_store``, or ``store=`` beside the
    configuration), the store's export entry of that configuration, under the key a sweep
    gives it (:func:`hybridocc.testing.store_entry_of`), read through the cache (an object
    store's files are copied into ``<cache>/stores``) and checked on every read; it is never
    rendered and no kernel is compiled.  An entry the store lacks fails the test with an
    InputFileError that names it and the spec entry that produces it, and the terminal summary
    lists every missing entry with a spec of them all (written to
    ``<cache>/missing-references.toml``) -- unless ``--hybridocc-render-missing`` (ini
    ``hybridocc_render_missing``; ``render_on_miss=True`` per call): then the entry is rendered
    here as a sweep worker would (same plan, same code, same key) into the local store
    ``<cache>/rendered-misses``, with a HybridoccWarning.

  ``hybridocc_reference(store=STORE, key=KEY)``, ``hybridocc_reference(key=KEY)`` (the default
  store) or ``hybridocc_reference(store=STORE, scene="default", lights=64)`` returns the store
  entry of that key or those parameters instead (:func:`hybridocc.testing.reference_from_store`:
  exactly one must match; never rendered).  ``hybridocc_store`` is the default store (opened,
  or None).
* ``--hybridocc-cache DIR`` -- the cache (default: ``hybridocc`` in pytest's cache directory,
  ``.pytest_cache/d/hybridocc``).  ``--hybridocc-update`` -- render every requested
  reference again, once per session (not with a store: a store is read only to tests).
  ``--hybridocc-verify`` -- likewise, and warn where the cache held other bits than the fresh
  render (the one check against a cache rewritten whole; without it every cached reference is
  checked against its request, the cache's own index and its SHA-256s, and rendered again with
  a warning if it fails: :func:`hybridocc.testing.reference`); with a store, each store
  reference is rendered again once per session and must hold the fresh render's bits
  (:func:`hybridocc.testing.verify_store_entry`), else the test errors.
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

from ..errors import HybridoccError, ParameterError
from ..formats.store import canonical_json
from ..io.atomic import write_bytes_atomic
# the one import upwards (pyproject.toml's layers contract lets it): the plugin is the outermost
# test integration, fixtures over hybridocc.testing -- stores included, which need the sweep's planning
from ..testing import (STORE_CACHE_DIR, Configuration, ReferenceMismatch, configuration, open_reference_store,
                       reference, reference_from_store, spec_text, store_reference)

#: the spec of the references a session found missing from its store, in the cache
MISSING_SPEC = "missing-references.toml"
_RENDER_MISSING = "--hybridocc-render-missing"


@dataclass
class _State:
    updated: set = field(default_factory=set)  # cache keys rendered again (update / verify) in this session
    artifacts: list = field(default_factory=list)  # (nodeid, [paths])
    stores: dict = field(default_factory=dict)  # location -> opened store
    misses: list = field(default_factory=list)  # (Configuration, spec point, key, store url) of entries a store lacks
    rendered: set = field(default_factory=set)  # keys of missing entries rendered here


_STATE = pytest.StashKey[_State]()


def pytest_addoption(parser):
    group = parser.getgroup("hybridocc", "hybridocc reference renders")
    group.addoption("--hybridocc-cache", metavar="DIR", default=None,
                    help="cache of hybridocc reference exports (default: .pytest_cache/d/hybridocc)")
    group.addoption("--hybridocc-store", metavar="URL", default=None,
                    help="sweep store (a directory or an fsspec URL such as s3://bucket/refs) that hybridocc "
                         "references are read from, never rendered (default: the ini value hybridocc_store; "
                         "--hybridocc-store= for none)")
    group.addoption(_RENDER_MISSING, action="store_true", default=None,
                    help="with a store: render a reference the store lacks here, as a sweep would (default: "
                         "the ini value hybridocc_render_missing; off: a missing entry fails its test)")
    group.addoption("--hybridocc-update", action="store_true", default=False,
                    help="render every requested hybridocc reference again (once per session)")
    group.addoption("--hybridocc-verify", action="store_true", default=False,
                    help="render every requested hybridocc reference again (once per session) and warn "
                         "where the cache held other bits (with a store: fail where the store does)")
    group.addoption("--hybridocc-artifacts", metavar="DIR", default=None,
                    help="where failing hybridocc comparisons write result, reference and diff images "
                         "(default: hybridocc-artifacts in pytest's base temporary directory)")
    parser.addini("hybridocc_store", "sweep store (directory or fsspec URL) hybridocc references are read from",
                  default="")
    parser.addini("hybridocc_render_missing", "with a store: render references the store lacks (true/false)",
                  type="bool", default=False)


def _store_location(config):
    """The default store (a directory or URL), or None: the option, else the ini value."""
    option = config.getoption("hybridocc_store")
    location = option if option is not None else config.getini("hybridocc_store")
    return location.strip() or None


def _render_missing(config):
    option = config.getoption("hybridocc_render_missing")
    return bool(option) if option is not None else bool(config.getini("hybridocc_render_missing"))


def pytest_configure(config):
    config.stash[_STATE] = _State()
    if _store_location(config) and config.getoption("hybridocc_update"):
        raise pytest.UsageError("--hybridocc-update renders the local reference cache again, but references come "
                                f"from the store {_store_location(config)} (read only to tests; hybridocc sweep "
                                "redoes its entries): give --hybridocc-store= to use the local cache")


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
    where = path if path is not None else "(in the base temporary directory)"
    store = _store_location(config)
    if store is None:
        return f"hybridocc: reference cache {where}"
    miss = "rendered here" if _render_missing(config) else "an error"
    return f"hybridocc: references from the store {store} (a missing entry is {miss}); cache {where}"


@pytest.fixture(scope="session")
def hybridocc_cache_dir(pytestconfig, tmp_path_factory):
    """Root directory of the reference cache (a Path)."""
    path = _cache_dir(pytestconfig)
    return path if path is not None else tmp_path_factory.getbasetemp() / "hybridocc-cache"


def _open(config, cache_dir, location):
    """The store at ``location``, opened once per session (its read-through cache in ``cache_dir``)."""
    state = config.stash[_STATE]
    if isinstance(location, (str, Path)):
        name = str(location)
        if name not in state.stores:
            state.stores[name] = open_reference_store(name, cache_dir=cache_dir / STORE_CACHE_DIR)
        return state.stores[name]
    return open_reference_store(location)


@pytest.fixture(scope="session")
def hybridocc_store(pytestconfig, hybridocc_cache_dir):
    """The default store (``--hybridocc-store`` / ini ``hybridocc_store``), opened; None when none is named."""
    location = _store_location(pytestconfig)
    return None if location is None else _open(pytestconfig, hybridocc_cache_dir, location)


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
    """Factory: ``hybridocc_reference(config=None, *, store=None, key=None, render_on_miss=None,
    **kwargs)`` -> hybridocc.testing.Reference.

    ``config`` is a name of ``hybridocc.testing.CONFIGURATIONS``, a RenderSettings or a
    Configuration; ``kwargs`` (scene, probe, settings, shadow_maps, RenderSettings fields) go to
    :func:`hybridocc.testing.configuration`.  With a store (``store=``, else
    ``--hybridocc-store``) the configuration's export is the store's entry, never rendered
    unless ``render_on_miss`` (default ``--hybridocc-render-missing``).  With ``key=``, or with
    ``store=`` and no configuration, the reference is the store entry of that key or of the
    parameters ``kwargs`` (``store=..., scene="default", lights=64``;
    :func:`hybridocc.testing.reference_from_store`).
    """
    config = request.config
    state = config.stash[_STATE]
    update = config.getoption("hybridocc_update")
    verify = config.getoption("hybridocc_verify")
    default_store = _store_location(config)

    def get(wanted=None, *, store=None, key=None, render_on_miss=None, **kwargs):
        if key is not None or (store is not None and wanted is None):  # an entry by key or parameters
            if wanted is not None:
                raise ParameterError("give a configuration or a store key, not both")
            location = store if store is not None else default_store
            if location is None:
                raise ParameterError("key= names an entry of a sweep store: give store=... or --hybridocc-store")
            opened = _open(config, hybridocc_cache_dir, location)
            ident = ("entry", key, canonical_json(kwargs), str(location))  # kwargs may hold lists
            again = ident not in state.updated
            state.updated.add(ident)
            return reference_from_store(opened, key, verify=verify and again, artifacts_dir=hybridocc_artifacts,
                                        **kwargs)
        conf = wanted if isinstance(wanted, Configuration) else configuration(wanted, **kwargs)
        location = store if store is not None else default_store
        if location is not None:
            miss = _render_missing(config) if render_on_miss is None else bool(render_on_miss)
            ident = ("store", conf.key(), str(location))
            again = ident not in state.updated
            state.updated.add(ident)
            before = len(state.misses)
            try:
                return store_reference(conf, _open(config, hybridocc_cache_dir, location),
                                        cache_dir=hybridocc_cache_dir, render_on_miss=miss, verify=verify and again,
                                        artifacts_dir=hybridocc_artifacts, misses=state.misses,
                                        miss_option=f"{_RENDER_MISSING}, or render_on_miss=True")
            finally:
                if miss and len(state.misses) > before:
                    state.rendered.add(state.misses[-1][2])
        if render_on_miss is not None:
            raise ParameterError("render_on_miss applies to a reference from a store: give store=... or "
                                 "--hybridocc-store")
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


def _report_misses(terminalreporter, config, state):
    """List the entries the store lacked, and write a spec of them into the cache."""
    unique = {}
    for conf, point, key, url in state.misses:
        unique.setdefault((url, key), (conf, point))
    stores = sorted({url for url, _ in unique})
    terminalreporter.write_sep("-", "hybridocc references missing from the store")
    for (url, key), (conf, _) in unique.items():
        how = "rendered here (--hybridocc-render-missing)" if key in state.rendered else "its tests failed"
        terminalreporter.write_line(f"{key[:16]}  {conf.name}: not in {url}, {how}")
    text = spec_text([point for _, point in unique.values()], name="missing-references")
    cache = _cache_dir(config)
    spec = None
    if cache is not None:
        try:
            cache.mkdir(parents=True, exist_ok=True)
            spec = cache / MISSING_SPEC
            write_bytes_atomic(spec, text.encode("utf-8"))  # never through a symlink, never half written
        except (OSError, HybridoccError):
            spec = None
    terminalreporter.write_line(f"{len(unique)} entr{'y' if len(unique) == 1 else 'ies'} missing; to add "
                                f"{'them' if len(unique) > 1 else 'it'}: hybridocc sweep "
                                f"{spec if spec is not None else 'SPEC'} --out {stores[0]}"
                                + (f" (and likewise for {', '.join(stores[1:])})" if len(stores) > 1 else "")
                                + ", the spec being:")
    for line in text.splitlines():
        terminalreporter.write_line(f"    {line}")


def pytest_terminal_summary(terminalreporter, config):
    state = config.stash.get(_STATE, None)
    if state and state.misses:
        _report_misses(terminalreporter, config, state)
    if not state or not state.artifacts:
        return
    terminalreporter.write_sep("-", "hybridocc comparison artifacts")
    for nodeid, paths in state.artifacts:
        terminalreporter.write_line(f"{nodeid}:")
        for path in paths:
            terminalreporter.write_line(f"    {path}")
