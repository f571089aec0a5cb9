"""Test helpers for projects that check their implementation against hybridocc.

Contract (docs/oracle.md, "Testing"):

* :func:`assert_matches_reference(candidate, reference, *, layer, ...) <assert_matches_reference>`
  compares with :func:`hybridocc.oracle.compare.compare` (the layer's default tolerance unless
  overridden; NaN or Inf in the candidate fail, they do not raise) and returns the
  :class:`~hybridocc.oracle.compare.Comparison` when it passes.  When it fails it writes
  ``<name>.result.png``, ``<name>.reference.png``, ``<name>.diff.png`` (previews and heat map)
  and ``<name>.exr`` (the lossless ``result``, ``reference`` and ``error`` layers; ``.npz``
  for dtypes EXR cannot hold) into ``artifacts_dir`` and raises :class:`ReferenceMismatch`, an
  AssertionError whose message holds the figures and those paths.  ``fed=True`` compares with
  the fed-stage tolerance instead (:func:`hybridocc.oracle.fed.fed_tolerance`: the stage was fed
  with the reference's own inputs), ``depth`` is compared in view depth with the reference
  camera's near and far planes, and a reference layer that cannot tell a right candidate from a
  wrong one (``Comparison.uninformative``) gives an
  :class:`~hybridocc.errors.UninformativeReferenceWarning` that names the layer and why (and,
  for a layer trivial by design in a named configuration, the configuration's reason).
* Named configurations (:data:`CONFIGURATIONS`, each with a ``description`` and, where a layer
  is trivial by design, a ``trivial`` entry saying why) and :func:`reference`: the export
  (:func:`hybridocc.formats.export.export`) of a configuration, rendered on demand and cached under
  ``cache_dir/v<OUTPUT_FORMAT_VERSION>/<name>-<key>``, where the key is the SHA-256 of the
  configuration (scene, probe -- by content for files and arrays --, settings except the
  performance-only ``shadow_batch_size``, exported shadow maps) and the output-format version.
  A cached export is used only if its ``oracle.json`` records that key, that configuration and
  those settings, its content is the one the cache's own index (``cache_dir/v<N>/index/<key>.json``,
  outside the export's folder) recorded when it was rendered, and every array matches its
  SHA-256; otherwise it is rendered again, with a :class:`~hybridocc.errors.HybridoccWarning`
  saying why.  ``verify=True`` renders it again in any case and warns if the cache held other
  bits (a cache rewritten whole, index included, is only caught that way: docs/oracle.md).
  A :class:`Reference` gives the stage outputs (``ref["ao"]``), the exported inputs
  (``ref.inputs["ssao_kernel"]``, ``ref.path`` for foreign loaders) and
  :meth:`Reference.assert_matches`.  :mod:`hybridocc.testing` adds references read from a sweep
  store (never rendered), and the pytest plugin (:mod:`hybridocc.oracle.pytest_plugin`) wraps
  both in fixtures.
"""
import hashlib
import json
import os
import re
import tempfile
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import pipeline
from ..errors import HybridoccError, HybridoccWarning, ParameterError, UninformativeReferenceWarning
from ..formats.export import Export, export, load_export
from ..formats.store import canonical_json
from ..io import atomic_output_dir, buffer_digest, file_digest, read_json, write_exr, write_json, write_png
from ..model.probe import Probe
from ..model.scene import Scene
from ..pipeline import RenderSettings
from ..scenes import BUILTIN_SCENES
from .compare import compare
from .fed import fed_tolerance_of
from .pictures import layer_preview

__all__ = ["CONFIGURATIONS", "Configuration", "configuration", "Reference", "reference", "ReferenceMismatch",
           "assert_matches_reference", "write_artifacts", "cached_reference_problem",
           "reference_digest", "CACHE_INDEX_DIR"]

SMALL = dict(width=64, height=48, lights=8, shadow_resolution=64, ssao_samples=8)

#: named configurations: scene, probe (None = built-in), RenderSettings overrides, a description
#: and, for a layer that is trivial by design, why (the warning of an uninformative comparison
#: quotes it).  The SSAO radius of the small ones is 1.0 (the default, 3 % of the scene's
#: diagonal, is about a pixel at 64 x 48, where ao is exactly 1 everywhere and tests nothing).
CONFIGURATIONS = {
    "default-small": {"scene": "default", "settings": dict(SMALL, ssao_radius=1.0),
                      "description": "the default scene at 64 x 48: shadows, AO in its creases, pits and contacts"},
    # the default scene with a large SSAO radius, so that ao_raw and ao are far from all ones
    "default-ao": {"scene": "default", "settings": dict(SMALL, width=96, height=72, ssao_samples=16,
                                                        ssao_radius=1.0),
                   "description": "the default scene at 96 x 72, K = 16: non-trivial AO at a small size"},
    # enough lights and shadow-map texels for shadow edges to matter
    "default-shadows": {"scene": "default", "settings": dict(width=160, height=120, lights=32,
                                                             shadow_resolution=256, ssao_samples=16, ssao_radius=1.0),
                        "description": "the default scene at 160 x 120, 32 lights, 256² maps: shadow edges"},
    # the sphere floats 0.5 above the ground: a sample reaches it from the ground only if it is
    # longer than that gap, and the samples' mean length is 0.4 radius (docs/ssao.md, section 3)
    "sphere-small": {"scene": "sphere", "settings": dict(SMALL, ssao_radius=1.25),
                     "description": "a sphere above the ground: its shadow, and AO in a patch of ground below it",
                     "trivial": {"ao_raw": "sphere-small is the shadow scene by design: a convex sphere above a plane "
                                           "leaves ao_raw at 1 except a patch under the sphere (docs/ssao.md, "
                                           "section 6); test ao_raw on default-ao or default-small"}},
    "plane-small": {"scene": "plane", "settings": SMALL,
                    "description": "an unoccluded plane: no shadow and no occlusion, by design",
                    "trivial": {layer: "plane-small is an unoccluded plane by design (nothing shadows or occludes "
                                       "it); test this layer on default-ao or default-small"
                                for layer in ("ao", "ao_raw", "visibility")}},
    "default": {"scene": "default", "settings": {},
                "description": "the default scene at the RenderSettings defaults (640 x 480, 128 lights)",
                "trivial": {"ao_raw": "default keeps the RenderSettings defaults, whose SSAO radius (3 % of the "
                                      "scene's diagonal) leaves ao_raw at 1 on all but about 0.6 % of the pixels; "
                                      "test ao_raw on default-ao or default-shadows"}},
}


class ReferenceMismatch(AssertionError):
    """A candidate does not match the reference; ``comparison`` and ``artifacts`` (paths) say how."""

    def __init__(self, message, *, comparison, artifacts):
        super().__init__(message)
        self.comparison = comparison
        self.artifacts = artifacts


# --------------------------------------------------------------------------------------------
# Configurations and the on-disk cache
# --------------------------------------------------------------------------------------------


def _describe_scene(scene):
    if isinstance(scene, Scene):
        return {"array": scene.digest()}
    if isinstance(scene, str) and scene in BUILTIN_SCENES:
        return {"builtin": scene}
    path = os.fspath(scene)
    if not os.path.isfile(path):
        raise ParameterError(f"scene must be a built-in name ({', '.join(BUILTIN_SCENES)}), a Scene or a mesh "
                             f"file; {path!r} is none of these")
    return {"file": os.path.abspath(path), "sha256": file_digest(path)}


def _describe_probe(probe, layout):
    if probe is None:
        return {"builtin": "default"}
    if isinstance(probe, Probe):
        return {"array": buffer_digest(probe.radiance), "layout": probe.layout}
    path = os.fspath(probe)
    if not os.path.isfile(path):
        raise ParameterError(f"probe must be None, a Probe or an EXR file; {path!r} is none of these")
    return {"file": os.path.abspath(path), "sha256": file_digest(path), "layout": layout}


@dataclass(frozen=True, eq=False)
class Configuration:
    """What a reference is rendered from: ``scene``, ``probe``, ``probe_layout``, ``settings``
    (RenderSettings), ``shadow_maps`` (export selection) and a ``name`` for its cache directory."""

    name: str
    scene: object
    probe: object
    settings: object
    probe_layout: str = "auto"
    shadow_maps: object = None

    def description(self):
        """JSON-ready description that defines the cache key."""
        settings = asdict(self.settings)
        settings.pop("shadow_batch_size", None)  # changes no output bit
        maps = self.shadow_maps
        if maps is not None and not isinstance(maps, str):
            maps = [int(i) for i in maps]
        # the version is read at call time, so a bumped OUTPUT_FORMAT_VERSION changes every key
        return {"output_format_version": pipeline.OUTPUT_FORMAT_VERSION, "scene": _describe_scene(self.scene),
                "probe": _describe_probe(self.probe, self.probe_layout), "settings": settings,
                "shadow_maps": maps}

    def key(self):
        """SHA-256 (hex) of :meth:`description`."""
        text = json.dumps(self.description(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def directory_name(self):
        return f"{self.name}-{self.key()[:16]}"


_NAME = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def configuration(name=None, *, scene=None, probe=None, probe_layout="auto", settings=None, shadow_maps=None,
                  **overrides):
    """A :class:`Configuration` from a name of :data:`CONFIGURATIONS` and/or explicit parts.

    Parameters
    ----------
    name : str or RenderSettings, optional
        A named configuration (its scene and settings are the starting point), or settings.
    scene, probe, probe_layout : optional
        As for :func:`hybridocc.render`; replace the named configuration's.
    settings : RenderSettings, optional
        Replaces the named configuration's settings; ``overrides`` then replace single fields.
    shadow_maps : optional
        Shadow maps to export (see :func:`hybridocc.formats.export.export`).
    """
    if isinstance(name, RenderSettings):
        name, settings = None, name
    base = {"scene": "default", "settings": {}}
    if name is not None:
        if name not in CONFIGURATIONS:
            raise ParameterError(f"unknown hybridocc configuration {name!r}; named ones: {', '.join(CONFIGURATIONS)}")
        base = CONFIGURATIONS[name]
    try:
        resolved = replace(settings if settings is not None else RenderSettings(**base["settings"]), **overrides)
    except TypeError as exc:
        raise ParameterError(f"bad configuration: {exc}") from None
    customised = scene is not None or probe is not None or settings is not None or bool(overrides)
    label = "custom" if name is None else (f"{name}-custom" if customised else name)
    return Configuration(label, base["scene"] if scene is None else scene, base.get("probe") if probe is None
                         else probe, resolved, probe_layout, shadow_maps)


#: the cache's own index, beside the exports: ``cache_dir/v<N>/index/<key>.json``
CACHE_INDEX_DIR = "index"


def reference_digest(meta):
    """SHA-256 of the canonical JSON of an export's whole ``oracle.json`` (settings, parameters,
    inputs, every array's SHA-256, metadata): what the cache's index records of a reference."""
    return hashlib.sha256(canonical_json(meta).encode("ascii")).hexdigest()


def _setting_differences(recorded, wanted):
    """``"lights 16 (asked 8), ..."``: settings of ``oracle.json`` that differ from the request."""
    names = sorted(n for n in set(recorded) | set(wanted) if n != "shadow_batch_size" and recorded.get(n) != wanted.get(n))
    return ", ".join(f"{n} {recorded.get(n)!r} (asked {wanted.get(n)!r})" for n in names[:4])


def cached_reference_problem(path, index_file, config, key):
    """``(Export or None, reason)``: the cached export at ``path`` if it is the one ``config``
    asks for, else None and why not ("" when there is none).

    Checked, cheapest first: ``oracle.json`` reads and records ``key`` and ``config``'s
    description in its metadata; its settings are the requested ones; the cache's index file
    ``index_file`` (outside the export's folder) records ``key`` and this ``oracle.json``'s
    :func:`reference_digest`; every array and the buffers.exr / manifest.json beside them match
    the SHA-256s of ``oracle.json`` (:meth:`~hybridocc.formats.export.Export.verify`).
    """
    if not os.path.lexists(path):
        return None, ""
    try:
        loaded = load_export(path)
    except Exception as exc:  # noqa: BLE001 - missing, partial or foreign: render it again
        return None, f"its oracle.json is unreadable ({exc})"
    meta = loaded.meta
    description = json.loads(json.dumps(config.description()))  # as it reads back from oracle.json
    metadata = meta.get("metadata") if isinstance(meta.get("metadata"), dict) else {}
    if metadata.get("cache_key") != key or metadata.get("configuration") != description:
        return None, "its oracle.json records another configuration or cache key"
    settings = meta.get("settings")
    if not isinstance(settings, dict) or _setting_differences(settings, description["settings"]):
        return None, (f"its oracle.json records other settings than asked: "
                      f"{_setting_differences(settings if isinstance(settings, dict) else {}, description['settings'])}")
    try:
        index = read_json(index_file)
    except HybridoccError:
        return None, f"the cache's index has no record of it ({index_file})"
    if not isinstance(index, dict) or index.get("cache_key") != key or index.get("reference_sha256") != reference_digest(meta):
        return None, f"its oracle.json is not the one the cache's index ({index_file}) recorded when it was rendered"
    try:
        loaded.verify()  # every array against its SHA-256: a damaged cache is rendered again
    except Exception as exc:  # noqa: BLE001 - damaged, truncated or missing arrays
        return None, f"a file differs from oracle.json ({exc})"
    return loaded, ""


def _render_reference(config, key, path, index_file):
    """Export ``config`` into ``path`` and record it in the cache's index; returns the Export."""
    export(path, config.scene, config.probe, settings=config.settings, probe_layout=config.probe_layout,
           shadow_maps=config.shadow_maps, metadata={"cache_key": key, "configuration": config.description()})
    loaded = load_export(path)
    index_file.parent.mkdir(parents=True, exist_ok=True)
    write_json(index_file, {"cache_key": key, "directory": path.name, "reference_sha256": reference_digest(loaded.meta)})
    return loaded


def reference(config=None, *, cache_dir, update=False, verify=False, artifacts_dir=None, **kwargs):
    """The :class:`Reference` of a configuration, from the cache or rendered and exported now.

    Parameters
    ----------
    config : str, RenderSettings, Configuration or None
        A named configuration, settings, or a ready :class:`Configuration`; ``kwargs`` go to
        :func:`configuration`.
    cache_dir : str or os.PathLike, keyword-only
        Root of the cache; created if missing.
    update : bool
        Render and export again even if cached.  A cached export that is not the one asked for
        (:func:`cached_reference_problem`: its ``oracle.json`` missing, foreign, of another key,
        configuration or settings, not the one the cache's index recorded, or an array that does
        not match its SHA-256) is rendered and exported again, with a HybridoccWarning that says why.
    verify : bool
        Render and export again, and warn (HybridoccWarning) if the cached export held other bits
        than the fresh render: the check against a cache rewritten whole, its index included.
    artifacts_dir : str or os.PathLike, optional
        Where :meth:`Reference.assert_matches` writes images on failure.
    """
    config = config if isinstance(config, Configuration) else configuration(config, **kwargs)

    key = config.key()
    root = Path(cache_dir) / f"v{pipeline.OUTPUT_FORMAT_VERSION}"
    path, index_file = root / config.directory_name(), root / CACHE_INDEX_DIR / f"{key}.json"
    loaded, reason = cached_reference_problem(path, index_file, config, key)
    if loaded is None and reason and not update:
        warnings.warn(f"hybridocc reference cache {path}: rendered again, {reason}", HybridoccWarning, stacklevel=2)
    if loaded is None or update or verify:
        cached = loaded
        loaded = _render_reference(config, key, path, index_file)
        if verify and cached is not None:
            before = {n: e.get("sha256") for n, e in cached.meta["arrays"].items()}
            differ = sorted(n for n, e in loaded.meta["arrays"].items() if before.get(n) != e["sha256"])
            if differ or set(before) != set(loaded.meta["arrays"]):
                warnings.warn(f"hybridocc reference cache {path}: held other bits than a fresh render "
                              f"({', '.join(differ[:4]) or 'other arrays'}); replaced by the fresh render",
                              HybridoccWarning, stacklevel=2)
    return Reference(config, loaded, None if artifacts_dir is None else Path(artifacts_dir))


@dataclass(eq=False)
class Reference:
    """Reference buffers of one configuration (an export directory in the cache).

    ``ref[layer]`` / ``ref.buffers`` -- stage outputs; ``ref.inputs`` -- the :class:`Export`
    (``ref.inputs["ssao_kernel"]``, ``ref.inputs.camera``, ...); ``ref.path`` -- the export
    directory, for loaders written in another language; ``ref.settings``.
    """

    configuration: Configuration
    inputs: object
    artifacts_dir: Path | None = None
    _buffers: dict = field(default=None, repr=False)

    @property
    def path(self):
        return self.inputs.path

    @property
    def settings(self):
        return self.inputs.settings

    @property
    def buffers(self):
        if self._buffers is None:
            self._buffers = self.inputs.outputs
        return self._buffers

    def __getitem__(self, layer):
        try:
            return self.buffers[layer]
        except KeyError:
            raise ParameterError(f"the reference has no layer {layer!r} (it has: {', '.join(self.buffers)})") from None

    def assert_matches(self, candidate, *, layer, name=None, fed=False, **tolerance):
        """:func:`assert_matches_reference` of ``candidate`` against this reference's ``layer``
        (``fed=True``: the stage was fed with this reference's inputs, :mod:`hybridocc.oracle.fed`)."""
        return _matches(candidate, self, layer, self.artifacts_dir, name, tolerance.pop("tolerance", None), fed,
                        tolerance, stacklevel=4)


# --------------------------------------------------------------------------------------------
# The assertion
# --------------------------------------------------------------------------------------------


def _layer_of(source, layer, what):
    """An array from an array, a mapping of layers, a RenderResult, Reference or Export."""
    if isinstance(source, Export):
        source = source.outputs
    if isinstance(source, np.ndarray):
        return source
    if hasattr(source, "buffers") and not isinstance(source, dict):
        source = source.buffers
    if isinstance(source, dict):
        if layer not in source:
            raise ParameterError(f"the {what} has no layer {layer!r} (it has: {', '.join(map(str, source))})")
        return np.asarray(source[layer])
    return np.asarray(source)


def _ssao_samples(source):
    settings = getattr(source, "settings", None)
    return getattr(settings, "ssao_samples", None)


def _near_far(source):
    """The reference camera's (near, far), for the view-depth test of ``depth``; None if unknown."""
    for holder in (getattr(source, "inputs", None), source):
        camera = getattr(holder, "camera", None) if holder is not None and not isinstance(holder, dict) else None
        if camera is not None and hasattr(camera, "near"):
            return float(camera.near), float(camera.far)
    return None


def _why_trivial(source, layer):
    """A named configuration's reason why ``layer`` is trivial by design, or None."""
    config = getattr(source, "configuration", None)
    entry = CONFIGURATIONS.get(getattr(config, "name", None), {})
    return entry.get("trivial", {}).get(layer)


def _warn_uninformative(comparison, source, layer, stacklevel):
    why = getattr(comparison, "uninformative", None)
    if not why:
        return
    text = f"hybridocc reference layer {layer!r} is uninformative: {why}; this comparison cannot tell a right " \
           f"implementation from a wrong one"
    design = _why_trivial(source, layer)
    if design:
        text += f" ({design})"
    warnings.warn(text, UninformativeReferenceWarning, stacklevel=stacklevel)


def default_artifacts_dir():
    """``$HYBRIDOCC_ARTIFACTS`` if set, else a new temporary directory."""
    env = os.environ.get("HYBRIDOCC_ARTIFACTS")
    return Path(env) if env else Path(tempfile.mkdtemp(prefix="hybridocc-artifacts-"))


def write_artifacts(comparison, candidate, reference, directory, name):
    """Write previews, the heat map and the lossless arrays of a comparison; returns their paths."""
    directory = Path(directory)
    layer = comparison.layer
    files = {}
    with atomic_output_dir(directory) as staging:
        for kind, image in (("result", layer_preview(candidate, reference=reference, layer=layer)),
                            ("reference", layer_preview(reference, reference=reference, layer=layer)),
                            ("diff", comparison.diff_image())):
            file = f"{name}.{kind}.png"
            write_png(staging.path(file), image)
            files[kind] = directory / file
        error = (candidate.astype(np.float64) - reference.astype(np.float64))
        if candidate.dtype == np.float32:
            file = f"{name}.exr"
            write_exr(staging.path(file), {"result": candidate, "reference": reference,
                                           "error": error.astype(np.float32)})
        else:
            file = f"{name}.npz"
            with open(staging.path(file), "xb") as handle:
                np.savez(handle, result=candidate, reference=reference, error=error)
        files["arrays"] = directory / file
    return files


def assert_matches_reference(candidate, reference, *, layer, artifacts_dir=None, name=None, tolerance=None, fed=False,
                             **tolerance_overrides):
    """Assert that ``candidate`` matches ``reference`` on ``layer``; write images if it does not.

    Parameters
    ----------
    candidate : numpy.ndarray (H, W) or (H, W, C), or a mapping / RenderResult holding ``layer``
        The implementation under test's buffer.
    reference : numpy.ndarray, mapping, RenderResult, :class:`Reference` or Export
        hybridocc's buffer; a Reference, Export or RenderResult also supplies K for the
        ``ao_raw`` tolerance, the camera's near and far planes for the view-depth test of
        ``depth``, and the parameters of the fed tolerances.
    layer : str, keyword-only
        Layer name (picks the default tolerance, labels the files).
    artifacts_dir : str or os.PathLike, optional
        Where to write the images on failure; default ``$HYBRIDOCC_ARTIFACTS`` or a new
        temporary directory.
    name : str, optional
        File name stem; default the layer name.
    tolerance : Tolerance, optional; ``tolerance_overrides`` (max_abs=..., position_tolerance=...,
        ...) override single fields, as for :func:`hybridocc.oracle.compare.compare`.
    fed : bool, keyword-only
        The candidate's stage was fed with the reference's own inputs (docs/oracle.md,
        "Fed stages"): compare with :func:`hybridocc.oracle.fed.fed_tolerance` of the layer
        (exact for ``final``, ``ao`` and the values of ``ao_raw``; a float32 bound for the light
        loop and ``position``) instead of the whole-frame default.  Not with ``tolerance``.

    Returns
    -------
    Comparison
        When the candidate passes.  A reference layer that cannot tell right from wrong
        (``Comparison.uninformative``) gives an UninformativeReferenceWarning, pass or fail.

    Raises
    ------
    ReferenceMismatch (AssertionError)
        When it fails: the message gives the figures and the paths written.
    ParameterError
        Bad input: shapes or dtypes that differ, a missing layer, a non-finite reference,
        ``fed=True`` with ``tolerance`` or with a reference that has no camera and lights.
    """
    return _matches(candidate, reference, layer, artifacts_dir, name, tolerance, fed, tolerance_overrides,
                    stacklevel=4)


def _matches(candidate, reference, layer, artifacts_dir, name, tolerance, fed, tolerance_overrides, *, stacklevel):
    """:func:`assert_matches_reference`; ``stacklevel`` points the warning at the user's call."""
    cand = _layer_of(candidate, layer, "candidate")
    ref = _layer_of(reference, layer, "reference")
    if not isinstance(fed, bool):
        raise ParameterError(f"fed must be True or False, got {fed!r}")
    if fed:
        if tolerance is not None:
            raise ParameterError("give fed=True or a tolerance, not both (keywords such as max_abs= adjust either)")
        tolerance = fed_tolerance_of(reference, layer)
    else:
        tolerance_overrides.setdefault("ssao_samples", _ssao_samples(reference))
    if layer == "depth":
        tolerance_overrides.setdefault("near_far", _near_far(reference))
        if fed and tolerance_overrides["near_far"] is None:
            raise ParameterError("fed=True compares 'depth' in view depth, which needs the reference camera's "
                                 "planes: give a Reference, Export or RenderResult, or near_far=(near, far)")
    comparison = compare(ref, cand, layer=layer, tolerance=tolerance, nonfinite="fail", **tolerance_overrides)
    _warn_uninformative(comparison, reference, layer, stacklevel)
    if comparison:
        return comparison
    directory = Path(artifacts_dir) if artifacts_dir is not None else default_artifacts_dir()
    stem = name or layer
    if not _NAME.fullmatch(stem):
        raise ParameterError(f"artifact name must match [A-Za-z0-9_.-]{{1,64}}, got {stem!r}")
    files = write_artifacts(comparison, cand, ref, directory, stem)
    label = "the fed-stage tolerance of " if fed else ""
    message = (f"candidate does not match {label}the hybridocc reference\n{comparison.summary()}\n"
               f"  artifacts in {directory}: " + ", ".join(p.name for p in files.values()))
    raise ReferenceMismatch(message, comparison=comparison, artifacts=files)
