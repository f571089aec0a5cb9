"""Bit-reproducibility: the digests of everything that defines a render, and verification.

:func:`render_digests` names and hashes (SHA-256 of the raw little-endian C-order bytes,
:func:`hybridocc.io.buffer_digest`) every buffer a render defines:

* each layer of ``buffers.exr`` (:data:`hybridocc.pipeline.LAYERS`) and the tone-mapped preview
  array (the uint8 pixels, not the PNG file, whose bytes depend on the zlib build);
* the light list (``lights.directions``, ``lights.irradiance``, float64);
* the static tables: ``noise_texture``, ``noise_shifts``, ``ssao_kernel``, ``dither_rotations``;
* ``shadow_maps``: one SHA-256 over all N maps' bytes in light order (rendered again, in
  batches, so it costs one more shadow pass).

:func:`verify_manifest` re-renders from a ``manifest.json`` written by
:func:`hybridocc.formats.render.write_render` and reports, buffer by buffer, whether the bits match.
The guarantee and what can break it: docs/reproducibility.md.
"""
import hashlib
import json
import os
import re
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..animation.render import frame_from_inputs
from .._validate import check_path
from ..errors import InputFileError, ParameterError
from ..formats.render import preview_image
from ..io import buffer_digest, file_digest, read_json
from ..model.camera import Camera
from ..pipeline import LAYERS, OPTIONAL_LAYERS, OUTPUT_FORMAT_VERSION, RenderSettings, render
from ..stages.shading import noise_shifts, noise_texture
from ..stages.shadow import default_batch_size, fit_light_frames, iter_shadow_batches
from ..stages.ssao import dither_rotations, ssao_kernel


def static_tables(settings, n_lights):
    """The tables a render uses that depend only on the settings: name -> array."""
    return {
        "noise_texture": noise_texture(size=settings.noise_size, seed=settings.seed),
        "noise_shifts": noise_shifts(n_lights, size=settings.noise_size, seed=settings.seed),
        "ssao_kernel": ssao_kernel(settings.ssao_samples, seed=settings.seed),
        "dither_rotations": dither_rotations(tile=settings.ssao_tile, seed=settings.seed),
    }


def shadow_maps_digest(scene, lights, settings, *, batch_size=None):
    """SHA-256 over every shadow map of a render, maps in light order (batch size changes nothing)."""
    frames = fit_light_frames(lights.directions, scene.bounds, settings.shadow_resolution)
    batch_size = batch_size or default_batch_size(frames.resolution, len(frames))
    h = hashlib.sha256()
    for _, maps in iter_shadow_batches(scene, frames, batch_size, fill_rule=settings.fill_rule):
        h.update(np.ascontiguousarray(maps).astype("<f4").tobytes())
    return h.hexdigest()


def render_digests(result, *, shadow_maps=True):
    """Digests (name -> SHA-256 hex) of every buffer that defines ``result`` (module docstring)."""
    digests = {name: buffer_digest(result.buffers[name]) for name in LAYERS}
    digests["preview"] = buffer_digest(preview_image(result))
    if "background" in result.buffers:
        digests["background"] = buffer_digest(result.buffers["background"])
    digests["lights.directions"] = buffer_digest(np.ascontiguousarray(result.lights.directions))
    digests["lights.irradiance"] = buffer_digest(np.ascontiguousarray(result.lights.irradiance))
    for name, table in static_tables(result.settings, len(result.lights)).items():
        digests[name] = buffer_digest(table)
    if shadow_maps:
        digests["shadow_maps"] = shadow_maps_digest(result.scene, result.lights, result.settings)
    return digests


def settings_from_manifest(entry):
    """The :class:`RenderSettings` recorded in a manifest (unknown keys are an error)."""
    known = {f.name for f in fields(RenderSettings)}
    unknown = sorted(set(entry) - known)
    if unknown:
        raise InputFileError(f"manifest settings hold unknown parameters {unknown}; written by another version?")
    return RenderSettings(**entry)


@dataclass(frozen=True)
class VerifyReport:
    """Result of :func:`verify_manifest`: ``rows`` of (buffer, recorded sha256, new sha256),
    and notes (e.g. a changed input file or output-format version)."""

    rows: tuple
    notes: tuple = ()

    @property
    def ok(self):
        return all(recorded == new for _, recorded, new in self.rows)

    def format(self):
        lines = [f"{'buffer':<12} {'result':<9} recorded sha256 (first 16)"]
        for name, recorded, new in self.rows:
            status = "match" if recorded == new else "MISMATCH"
            lines.append(f"{name:<12} {status:<9} {recorded[:16]}" + ("" if recorded == new else f" -> {new[:16]}"))
        lines += [f"note: {note}" for note in self.notes]
        matched = sum(recorded == new for _, recorded, new in self.rows)
        lines.append(f"{matched} of {len(self.rows)} buffers match bit for bit")
        return "\n".join(lines)


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _entry(manifest, path, *keys, kind=dict):
    """``manifest[keys[0]][keys[1]]...``, of type ``kind``, else InputFileError naming the key."""
    value = manifest
    for depth, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            raise InputFileError(f"{path}: malformed manifest, no {'.'.join(keys[:depth + 1])!r}")
        value = value[key]
    if not isinstance(value, kind):
        raise InputFileError(f"{path}: malformed manifest, {'.'.join(keys)!r} must be a "
                             f"{getattr(kind, '__name__', 'value')}, got {type(value).__name__}")
    return value


def _input_file(manifest_path, what, info):
    """The file an input was read from: its recorded path, relative to the manifest's folder
    (else the recorded absolute path), checked against the recorded SHA-256."""
    source = info["source"]
    folder = os.path.dirname(os.path.abspath(manifest_path))
    candidates = [os.path.join(folder, info["relative_to_manifest"])] if isinstance(info.get("relative_to_manifest"), str) else []
    if isinstance(info.get("absolute_path"), str):
        candidates.append(info["absolute_path"])
    candidates += [source, os.path.join(folder, source)]
    found = next((c for c in candidates if os.path.isfile(c)), None)
    if found is None:
        raise InputFileError(f"{manifest_path}: the {what} file {source!r} is missing (looked for "
                             f"{' and '.join(repr(c) for c in dict.fromkeys(candidates))})")
    recorded = info.get("file_sha256")
    if not isinstance(recorded, str) or not _SHA256.fullmatch(recorded):
        raise InputFileError(f"{manifest_path}: malformed manifest, inputs.{what}.file_sha256 must be a SHA-256")
    if file_digest(found) != recorded:
        raise InputFileError(f"{manifest_path}: the {what} file {found!r} changed since the manifest was written "
                             f"(its SHA-256 is not the recorded {recorded[:16]}...)")
    return found


def verify_manifest(path, *, progress=None):
    """Re-render the configuration recorded in ``manifest.json`` and compare every buffer's bits.

    The scene and probe are taken from their recorded sources: built-in names, or files found,
    in this order, at ``relative_to_manifest`` (resolved against the manifest's folder, so a
    folder moved together with its inputs still verifies), at ``absolute_path``, at ``source``
    (relative to the current directory) or at ``source`` relative to the manifest's folder;
    the file's SHA-256 must equal the recorded one.  The camera and
    settings are the recorded ones.  Every layer a render writes (:data:`LAYERS`) must have a
    recorded SHA-256.

    Returns
    -------
    VerifyReport

    Raises
    ------
    InputFileError
        A manifest that is not a render manifest or lacks an entry, a layer without a digest,
        an input file that is missing or changed, or a render made from in-memory arrays or an
        explicit light list (which cannot be re-rendered).
    """
    manifest_path = Path(check_path("manifest", path))
    manifest = read_json(manifest_path)
    if not isinstance(manifest, dict) or manifest.get("format") != "hybridocc-render":
        raise InputFileError(f"{manifest_path}: not a hybridocc render manifest")
    inputs = _entry(manifest, manifest_path, "inputs")
    scene_info = _entry(manifest, manifest_path, "inputs", "scene")
    scene_source = _entry(manifest, manifest_path, "inputs", "scene", "source", kind=str)
    probe_info = _entry(manifest, manifest_path, "inputs", "probe")
    probe_source = _entry(manifest, manifest_path, "inputs", "probe", "source", kind=str)
    settings_entry = _entry(manifest, manifest_path, "settings")
    camera_entry = _entry(manifest, manifest_path, "camera")
    buffers = _entry(manifest, manifest_path, "buffers")
    missing = [name for name in LAYERS if not isinstance(buffers.get(name), dict)
               or not isinstance(buffers[name].get("sha256"), str) or not _SHA256.fullmatch(buffers[name]["sha256"])]
    if missing:
        raise InputFileError(f"{manifest_path}: malformed manifest, no SHA-256 recorded for layer(s) "
                             f"{', '.join(missing)} (a render records all {len(LAYERS)})")
    for what, source in (("scene", "" if "animation" in inputs else scene_source), ("probe", probe_source)):
        if source in ("array", "explicit light list"):
            raise InputFileError(f"{manifest_path}: the {what} was given in memory ({source}); it cannot be re-rendered")
    if scene_source == "array" and "animation" in inputs:  # a frame of `hybridocc animate`
        scene = frame_from_inputs(inputs)
    elif scene_source.startswith("builtin:"):
        scene = scene_source.removeprefix("builtin:")
    else:
        scene = _input_file(manifest_path, "scene", scene_info)
    if probe_source == "builtin:default":
        probe = None
    elif probe_source.startswith("builtin:"):
        raise InputFileError(f"{manifest_path}: unknown built-in probe {probe_source!r}")
    else:
        probe = _input_file(manifest_path, "probe", probe_info)
    notes = []
    if manifest.get("output_format_version") != OUTPUT_FORMAT_VERSION:
        notes.append(f"manifest has output format {manifest.get('output_format_version')}, "
                     f"this hybridocc writes {OUTPUT_FORMAT_VERSION}: differences are expected (CHANGELOG.md)")
    try:
        camera = Camera.from_dict(camera_entry)
    except (KeyError, TypeError, ParameterError) as exc:
        raise InputFileError(f"{manifest_path}: malformed manifest, camera entry incomplete ({exc})") from None
    try:
        settings = settings_from_manifest(settings_entry)
    except TypeError as exc:
        raise InputFileError(f"{manifest_path}: malformed manifest, settings ({exc})") from None
    result = render(scene, probe, settings=settings, camera=camera, probe_layout=probe_info.get("layout", "auto"),
                    progress=progress)
    for what in ("scene", "probe"):
        for key in ("geometry_sha256", "radiance_sha256"):
            old, new = inputs[what].get(key), result.inputs[what].get(key)
            if old is not None and old != new:
                notes.append(f"the {what}'s {key.replace('_sha256', '')} differs from the one recorded")
    rows = tuple((name, buffers[name]["sha256"], buffer_digest(result.buffers[name]))
                 for name in LAYERS + tuple(n for n in OPTIONAL_LAYERS if n in buffers))
    return VerifyReport(rows, tuple(notes))


def digests_json(digests):
    """Canonical JSON text of a digest table (sorted keys, trailing newline)."""
    return json.dumps(digests, indent=2, sort_keys=True) + "\n"
