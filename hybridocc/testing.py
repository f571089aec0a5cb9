"""Public home of the reference fixtures and assertions for GPU test suites (docs/oracle.md):
``hybridocc.testing.assert_matches_reference`` and friends, implemented in
:mod:`hybridocc.oracle.testing`, and references read from a sweep store (docs/sweep.md).

Contract (docs/oracle.md, "References from a store"):

* :func:`reference` ``(config, *, cache_dir, store=None, ...)`` -- without a store, the cached
  or freshly rendered export of a configuration (:func:`hybridocc.oracle.testing.reference`).
  With ``store`` (a store directory, an fsspec URL such as ``s3://bucket/refs``, or an open
  Store), the store's export entry of that configuration: the entry a sweep of
  :func:`store_point` writes, under the key the sweep's planning gives it
  (:func:`store_entry_of`).  It is read through ``cache_dir/stores`` (an object store's files
  are copied there once and used again while the object and its SHA-256 are unchanged) and
  checked on every read by the store (every file against the SHA-256 its ``entry.json``
  records, what the files say against the key's inputs, which hash to the key).  Nothing is
  rendered and no kernel is compiled or run.
* An entry the store lacks raises InputFileError naming the configuration, the store key and
  the store, with the command and the spec entry (one TOML line) that produce it -- unless
  ``render_on_miss=True``: then it is produced here, by :func:`hybridocc.sweep.execute_entry`
  of the same planned entry (the code a sweep worker runs, so the same inputs and bits), into
  the local store ``cache_dir/rendered-misses``, used from there on later misses, with a
  HybridoccWarning each time that the store lacks it.  A damaged entry is an error either way.
* ``verify=True`` renders a store entry again and raises InputFileError unless the stored
  files, ``entry.json``'s digests and the fresh render agree (:func:`verify_store_entry`, the
  check of ``hybridocc sweep --verify``): the one check against a store rewritten whole.
  ``update=True`` with a store is refused (the store is read only here).
* :func:`reference_from_store` ``(store, key=None, **parameters)`` -- a store entry by key (or
  unique prefix) or by parameters; exactly one must match (the error of several lists each
  with the selector that names it).  Never rendered.
"""
import json
import os
import warnings
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from .errors import HybridoccError, HybridoccWarning, InputFileError, ParameterError
from .formats.store import Store, canonical_json
from .formats.store_location import open_store
from .model.probe import Probe
from .model.scene import Scene
from .oracle import testing as _local
from .oracle.testing import (CONFIGURATIONS, Configuration, Reference, ReferenceMismatch, assert_matches_reference,
                             configuration, write_artifacts)
from .pipeline import RenderSettings
from .scenes import BUILTIN_SCENES
from .sweep.entry import execute_entry, recompute_digests
from .sweep.planning import plan
from .sweep.spec import parse_spec
from .sweep.verify import compare_entry, stored_entry_digests

__all__ = ["CONFIGURATIONS", "Configuration", "configuration", "Reference", "reference", "ReferenceMismatch",
           "assert_matches_reference", "write_artifacts", "reference_from_store", "open_reference_store",
           "store_point", "store_entry_of", "spec_text", "spec_entry_text", "verify_store_entry", "STORE_CACHE_DIR",
           "MISSES_DIR"]

#: under a reference cache: the read-through cache of object stores' entries
STORE_CACHE_DIR = "stores"
#: under a reference cache: the local store of entries rendered on a miss (``render_on_miss``)
MISSES_DIR = "rendered-misses"
#: RenderSettings fields a spec entry names by their spec name (docs/sweep.md, "Names")
_SPEC_NAMES = {"shadow_resolution": "shadow_res"}
#: settings left out of store keys and spec entries: they change no output bit
_NO_BITS = ("shadow_batch_size",)
#: RenderSettings fields of type float (an int given for one is written as a float)
_FLOAT_FIELDS = {f.name for f in fields(RenderSettings) if "float" in str(f.type)}


def reference(config=None, *, cache_dir, store=None, render_on_miss=False, update=False, verify=False,
              artifacts_dir=None, **kwargs):
    """The :class:`Reference` of a configuration: from the reference cache or rendered now
    (:func:`hybridocc.oracle.testing.reference`) -- or, with ``store``, the store's entry of it,
    never rendered unless ``render_on_miss`` (module docstring).

    Parameters
    ----------
    config : str, RenderSettings, Configuration or None
        A named configuration, settings, or a ready :class:`Configuration`; ``kwargs`` go to
        :func:`configuration`.
    cache_dir : str or os.PathLike, keyword-only
        Root of the cache.  With ``store``: ``cache_dir/stores`` is the read-through cache of an
        object store, ``cache_dir/rendered-misses`` the local store of entries rendered on a miss.
    store : str, os.PathLike, Store or None
        A sweep store: a directory, an fsspec URL (``s3://bucket/refs``) or an open Store.
    render_on_miss : bool
        With ``store``: produce an entry the store lacks here, as a sweep worker would, and warn.
    update, verify : bool
        As for :func:`hybridocc.oracle.testing.reference`; with ``store``, ``verify`` renders
        the entry again and raises InputFileError if the store holds other bits, and ``update``
        is refused.
    artifacts_dir : str or os.PathLike, optional
        Where :meth:`Reference.assert_matches` writes images on failure.
    """
    if store is None:
        if render_on_miss:
            raise ParameterError("render_on_miss applies to a reference from a store: give store=...")
        return _local.reference(config, cache_dir=cache_dir, update=update, verify=verify,
                                artifacts_dir=artifacts_dir, **kwargs)
    config = config if isinstance(config, Configuration) else configuration(config, **kwargs)
    if update:
        raise ParameterError("update=True renders the local cache again; a store is read only to tests "
                             "(hybridocc sweep redoes its entries): give one or the other")
    return store_reference(config, store, cache_dir=Path(cache_dir), render_on_miss=render_on_miss, verify=verify,
                           artifacts_dir=artifacts_dir)


def open_reference_store(store, *, cache_dir=None):
    """The store ``store`` names: a Store (or ObjectStore) as is, else
    :func:`hybridocc.formats.store_location.open_store` of a directory or URL, ``cache_dir`` the
    read-through cache of an object store (None: ``$HYBRIDOCC_STORE_CACHE``, else
    ``$XDG_CACHE_HOME/hybridocc/stores``, by default ``~/.cache/hybridocc/stores``)."""
    if isinstance(store, Store):
        return store
    if not isinstance(store, (str, os.PathLike)):
        raise ParameterError(f"store must be a store directory, an fsspec URL or a Store, got {type(store).__name__}")
    return open_store(os.fspath(store), cache_dir=None if cache_dir is None else Path(cache_dir))


def store_point(config):
    """The sweep spec entry (a dict of spec names) whose planned entry is ``config``'s export:
    method ``export``, its scene and probe (built-in names, or files by absolute path), the
    probe layout unless ``auto``, every setting whose value differs from the RenderSettings
    default (performance-only ones left out; an int given for a float setting written as a
    float, as a spec writes it) and its shadow-map selection.
    ParameterError for a configuration a spec cannot name (a Scene or Probe given as arrays)."""
    if isinstance(config.scene, Scene) or isinstance(config.probe, Probe):
        what = "scene" if isinstance(config.scene, Scene) else "probe"
        raise ParameterError(f"configuration {config.name!r}: a {what} given as arrays has no name a sweep spec "
                             f"can give, so no store entry; give a built-in name or a file, or no store")
    scene = config.scene
    point = {"method": "export", "scene": scene if isinstance(scene, str) and scene in BUILTIN_SCENES
             else os.path.abspath(os.fspath(scene))}
    if config.probe is not None:
        point["probe"] = os.path.abspath(os.fspath(config.probe))
    if config.probe_layout != "auto":
        point["probe_layout"] = config.probe_layout
    defaults = asdict(RenderSettings())
    for name, value in asdict(config.settings).items():
        if isinstance(value, np.generic):
            value = value.item()  # np.float64(1.5) -> 1.5: what a spec (TOML) can write
        if name in _FLOAT_FIELDS and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # a spec writes a float setting as 1.0: ssao_radius=1 is that entry
        if name not in _NO_BITS and value != defaults[name]:
            if value is None:
                raise ParameterError(f"configuration {config.name!r}: {name} = None cannot be written in a sweep "
                                     f"spec (TOML has no null); leave it at its default")
            point[_SPEC_NAMES.get(name, name)] = value
    maps = config.shadow_maps
    if maps is not None:
        point["shadow_maps"] = maps if isinstance(maps, str) else [int(i) for i in maps]
    return point


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ParameterError(f"cannot write {value!r} in a sweep spec")


def spec_entry_text(point):
    """``{method = "export", scene = "default", ...}``: a spec entry as a TOML inline table."""
    return "{" + ", ".join(f"{name} = {_toml_value(value)}" for name, value in point.items()) + "}"


def spec_text(points, name="references"):
    """A sweep spec (TOML) whose ``[[entries]]`` are ``points`` (spec entries, :func:`store_point`)."""
    lines = ["[sweep]", f"name = {json.dumps(name)}"]
    for point in points:
        lines += ["", "[[entries]]"] + [f"{k} = {_toml_value(v)}" for k, v in point.items()]
    return "\n".join(lines) + "\n"


_PLANNED = {}


def store_entry_of(config):
    """The planned store entry of ``config``'s export (``{"key", "inputs", "parameters",
    "task"}``: :func:`hybridocc.sweep.plan` of :func:`store_point`), which a sweep of that spec
    entry writes under that key.  Planning loads the scene and probe to hash them and renders
    nothing; the plan is kept for the process, per configuration key (which covers the
    content of scene and probe files)."""
    point = store_point(config)
    memo = (config.key(), canonical_json(point))
    if memo not in _PLANNED:
        (task,) = plan(parse_spec({"entries": [point]}, base_dir=os.getcwd())).tasks
        _PLANNED[memo] = task
    return _PLANNED[memo]


def missing_entry_message(store, config, point, key, *, option="render_on_miss=True"):
    """One line: which entry ``store`` lacks and how to produce it."""
    return (f"hybridocc reference {config.name!r} (store key {key[:16]}) is not in the store {store.url}; produce "
            f"it with `hybridocc sweep SPEC --out {store.url}`, SPEC a TOML file holding entries = "
            f"[{spec_entry_text(point)}] (or that [[entries]] table beside the spec's others), or render it locally "
            f"on a miss ({option})")


def _valid_entry(store, key):
    """``store``'s StoreEntry of ``key`` (checked: every file against its SHA-256, what they say
    against the key's inputs), or None when the store lacks it; a damaged entry raises."""
    try:
        return store.entry(key)
    except HybridoccError:
        status, _ = store.check(key)
        if status == "missing":
            return None
        raise


def store_reference(config, store, *, cache_dir, render_on_miss=False, verify=False, artifacts_dir=None,
                    misses=None, miss_option=None):
    """:func:`reference` of a Configuration with a store (module docstring); ``cache_dir`` a Path.
    ``misses``: a list that gets ``(config, spec point, key, store url)`` of each entry the store
    lacks; ``miss_option``: how the missing-entry error names the opt-in to render on a miss."""
    store = open_reference_store(store, cache_dir=cache_dir / STORE_CACHE_DIR)
    point = store_point(config)
    task = store_entry_of(config)
    key = task["key"]
    source, entry = store, _valid_entry(store, key)
    if entry is None:
        if misses is not None:
            misses.append((config, point, key, store.url))
        if not render_on_miss:
            raise InputFileError(missing_entry_message(store, config, point, key,
                                                       option=miss_option or "render_on_miss=True"))
        source, entry = _rendered_miss(task, cache_dir / MISSES_DIR)
        warnings.warn(f"hybridocc reference {config.name!r} (store key {key[:16]}) is not in the store {store.url}: "
                      f"rendered locally into {entry.path}, as a sweep would; add entries = "
                      f"[{spec_entry_text(point)}] to the store's spec", HybridoccWarning, stacklevel=3)
    if verify:
        verify_store_entry(source, entry)
    return Reference(config, entry.export, None if artifacts_dir is None else Path(artifacts_dir))


def _rendered_miss(task, root):
    """``(local store, entry)``: the entry ``task`` (a planned store entry) of the local store
    ``root``, produced there first by :func:`hybridocc.sweep.execute_entry` (what a sweep worker
    runs on the same planned entry) unless the store holds it valid already."""
    local = Store(root, create=True)
    if local.check(task["key"])[0] != "valid":  # missing, or damaged: write_entry replaces a damaged one
        local.append_index([execute_entry(task, local.root)])
    return local, local.entry(task["key"])


def verify_store_entry(store, entry):
    """Render ``store``'s entry ``entry`` again (:func:`hybridocc.sweep.recompute_digests`) and
    raise InputFileError unless, as for ``hybridocc sweep --verify``, every buffer (and export
    array) has the same digest in ``entry.json``, in the stored file and in the fresh render, and
    the stored ``final.png`` holds the fresh preview's pixels: the check against a store
    rewritten whole (files and ``entry.json`` together)."""
    meta = entry.meta
    stored, problems = stored_entry_digests(store, entry.key, meta)
    fresh = recompute_digests({name: meta[name] for name in ("key", "inputs", "parameters", "task")})
    status, detail = compare_entry(meta["digests"], stored, problems, fresh)
    if status != "match":
        raise InputFileError(f"store entry {entry.key[:16]} of {store.url}: not the bits a fresh render gives: "
                             f"{detail} (the store was changed, or written by a hybridocc that renders other bits)")


def reference_from_store(store, key=None, *, store_cache=None, verify=False, artifacts_dir=None, **parameters):
    """The :class:`Reference` of a store entry (docs/sweep.md), by ``key`` (or a unique prefix)
    or by ``parameters`` (``scene="default", lights=64``; exactly one entry must match: the
    error of several lists them and how to name one, the error of none says how to produce it).

    ``store`` is a store directory, an fsspec URL (``s3://bucket/refs``) or an open Store;
    ``store_cache`` the read-through cache of an object store (default
    ``$HYBRIDOCC_STORE_CACHE``, else ``$XDG_CACHE_HOME/hybridocc/stores``, by default
    ``~/.cache/hybridocc/stores``).  Every read checks the entry (every file against the
    SHA-256 of its ``entry.json``, what the files say against the key's inputs, the entry's own
    parameters against the selector); nothing is rendered, unless
    ``verify``: then the entry is rendered again and must hold the same bits
    (:func:`verify_store_entry`).  An ``export`` entry gives the Export as ``ref.inputs``; a
    ``render`` or ``truth`` entry gives the :class:`hybridocc.formats.store.StoreEntry`
    (``ref.path``, ``ref.settings``, the layers).
    """
    opened = open_reference_store(store, cache_dir=store_cache)
    entry = opened.lookup(key, **parameters)
    if verify:
        verify_store_entry(opened, entry)
    return Reference(None, entry.export if entry.method == "export" else entry,
                     None if artifacts_dir is None else Path(artifacts_dir))
