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
:func:`hybridocc.formats.render.write_render` and reports, buffer by buffer, whether three
things agree bit for bit: the digest the manifest records, the layer stored in ``buffers.exr``
beside it (read and hashed: a missing, unreadable or changed file is a failure) and the fresh
render; and whether the stored ``final.png`` holds the fresh render's preview pixels.
:func:`stored_digests` and :func:`png_pixels` are what it (and ``hybridocc sweep --verify``)
reads the stored files with.  The guarantee and what can break it: docs/reproducibility.md.
"""
import hashlib
import json
import os
import re
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from PIL import Image  # Pillow: the PNG writer's (hybridocc.io.write_png) and reader's

from ..animation.render import frame_from_inputs
from .._validate import check_path
from ..errors import HybridoccError, InputFileError, ParameterError
from ..formats.export import load_export
from ..formats.manifest import EXR_NAME, PNG_NAME, TRUTH_EXTRA_NAME
from ..formats.render import preview_image
from ..io import buffer_digest, check_input_file, file_digest, read_exr, read_json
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


#: the prefix of an export's array digests (``array:NAME``) in a store entry's digests
ARRAY_PREFIX = "array:"


def stored_digests(folder, names):
    """Read the stored files of an output ``folder`` and hash what they hold, buffer by buffer.

    ``names`` are the buffers to look for: layers of ``buffers.exr`` (or, for a truth, of
    ``truth_extra.exr``), and ``array:NAME`` for an export's array ``NAME`` (its ``NAME.npy``
    and ``NAME.bin``, found through ``oracle.json``, must hold the same bits).

    Returns
    -------
    digests : dict of str to str
        ``name -> SHA-256`` (:func:`hybridocc.io.buffer_digest`) of each buffer that could be read.
    problems : dict of str to str
        ``name -> why it could not be read`` (a missing, unreadable, truncated or foreign file, a
        layer the file does not hold), naming the file; every name is in one of the two.
    """
    folder = Path(folder)
    digests, problems = {}, {}
    layers, unread = {}, []
    for file in (EXR_NAME, TRUTH_EXTRA_NAME):
        if file == TRUTH_EXTRA_NAME and not (folder / file).exists():
            continue  # only a truth has one; a missing buffers.exr is reported below
        try:
            for name, array in read_exr(folder / file).items():
                layers.setdefault(name, array)
        except HybridoccError as exc:
            unread.append(str(exc))
    export = None
    for name in names:
        if name.startswith(ARRAY_PREFIX):
            try:
                export = export if export is not None else load_export(folder)
                array_name = name[len(ARRAY_PREFIX):]
                npy, raw = (buffer_digest(export.array(array_name, source=s)) for s in ("npy", "bin"))
            except (HybridoccError, KeyError, TypeError, AttributeError) as exc:
                problems[name] = f"{folder}: array {name[len(ARRAY_PREFIX):]!r} unreadable ({exc})"
                continue
            if npy != raw:
                problems[name] = f"{folder}: {array_name}.bin holds other bits than {array_name}.npy"
            else:
                digests[name] = npy
        elif name in layers:
            digests[name] = buffer_digest(layers[name])
        else:
            problems[name] = "; ".join(unread) or f"{folder / EXR_NAME}: holds no layer {name!r}"
    return digests, problems


def png_pixels(path, shape):
    """The uint8 pixels of the PNG at ``path``, which must be an RGB image of ``shape`` (H, W, 3).

    The size is checked before the pixels are decoded (a hostile file cannot make it decode a
    huge image).  Raises InputFileError naming the path for a missing, foreign, truncated or
    differently sized file.
    """
    path = check_input_file(path, "preview")
    try:
        with Image.open(path) as image:
            if image.format != "PNG" or image.mode != "RGB" or image.size != (shape[1], shape[0]):
                raise InputFileError(f"{path}: not the {shape[1]} x {shape[0]} RGB PNG of the render (a "
                                     f"{image.format} {image.mode} image of {image.size[0]} x {image.size[1]})")
            image.load()
            return np.asarray(image, dtype=np.uint8)
    except InputFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - Pillow raises many kinds for a corrupt or truncated file
        raise InputFileError(f"{path}: cannot read as PNG ({exc})") from None


@dataclass(frozen=True)
class VerifyRow:
    """One compared buffer: the manifest's ``recorded`` SHA-256 (None for ``final.png``, whose
    digest no manifest records), the ``stored`` one (what the file holds; None when it could not
    be read, ``problem`` saying why) and the ``fresh`` one (the new render's)."""

    name: str
    recorded: str | None
    stored: str | None
    fresh: str | None
    problem: str = ""

    @property
    def ok(self):
        want = self.recorded if self.recorded is not None else self.fresh
        return want is not None and self.stored == want and self.fresh == want


def _status(have, want, absent="UNREAD"):
    """``match``, ``MISMATCH`` or ``absent`` (a file that could not be read, a layer not rendered)."""
    return "match" if have is not None and have == want else (absent if have is None else "MISMATCH")


@dataclass(frozen=True)
class VerifyReport:
    """Result of :func:`verify_manifest`: ``rows`` (:class:`VerifyRow`: each layer the manifest
    records, then ``final.png``) and notes (e.g. a changed input file or output-format version).

    ``ok`` when, for every layer, the manifest's digest, the stored file's and the fresh render's
    are the same, and ``final.png`` holds the fresh render's preview pixels."""

    rows: tuple
    notes: tuple = ()

    @property
    def ok(self):
        return all(row.ok for row in self.rows)

    def format(self):
        lines = [f"{'buffer':<12} {'stored':<9} {'render':<9} manifest sha256 (first 16)"]
        for row in self.rows:
            if row.recorded is None:  # final.png: its pixels against the fresh render's preview
                line = (f"{row.name:<12} {_status(row.stored, row.fresh):<9} {'-':<9} "
                        "(no digest recorded) pixels vs the fresh render's preview")
            else:
                line = (f"{row.name:<12} {_status(row.stored, row.recorded):<9} {_status(row.fresh, row.recorded, 'ABSENT'):<9} "
                        f"{row.recorded[:16]}")
                if row.stored is not None and row.stored != row.recorded:
                    line += f" file holds {row.stored[:16]}"
                if row.fresh != row.recorded:
                    line += f" render gives {(row.fresh or 'nothing')[:16]}"
            shared = sum(other.problem == row.problem for other in self.rows) > 1
            if row.problem and not shared:
                line += f": {row.problem}"
            lines.append(line)
        # a problem of several rows (an unreadable buffers.exr) is said once, with the rows it fails
        problems = {}
        for row in self.rows:
            if row.problem:
                problems.setdefault(row.problem, []).append(row.name)
        lines += [f"UNREAD {', '.join(names)}: {problem}" for problem, names in problems.items() if len(names) > 1]
        lines += [f"note: {note}" for note in self.notes]
        layers = [row for row in self.rows if row.recorded is not None]
        matched = sum(row.ok for row in layers)
        lines.append(f"{matched} of {len(layers)} buffers match bit for bit (manifest.json, the stored "
                     f"{EXR_NAME} and a fresh render)")
        for row in self.rows:
            if row.recorded is None:
                lines.append(f"{row.name}: " + ("holds the fresh render's preview" if row.ok else
                                                "does NOT hold the fresh render's preview"))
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
    """Re-render the configuration recorded in ``manifest.json`` and compare every buffer's bits
    three ways: the digest the manifest records, the layer the stored ``buffers.exr`` beside it
    holds (read and hashed) and the fresh render's; and the stored ``final.png``'s pixels with
    the fresh render's preview (at the exposure the manifest records).  A stored file that is
    missing, unreadable, truncated or foreign fails its rows (they say why); it does not raise.

    The scene and probe are taken from their recorded sources: built-in names, or files found,
    in this order, at ``relative_to_manifest`` (resolved against the manifest's folder, so a
    folder moved together with its inputs still verifies), at ``absolute_path``, at ``source``
    (relative to the current directory) or at ``source`` relative to the manifest's folder;
    the file's SHA-256 must equal the recorded one.  The camera and
    settings are the recorded ones.  Every layer a render writes (:data:`LAYERS`) must have a
    recorded SHA-256.  Layers the fresh render makes but the manifest does not record are rows
    that fail.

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
    manifest_path = Path(check_input_file(check_path("manifest", path), "manifest"))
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
    old_textures, new_textures = inputs["scene"].get("textures_sha256"), result.inputs["scene"].get("textures_sha256")
    if old_textures != new_textures and (old_textures is not None or new_textures is not None):
        # the geometry digest covers the textures too: name the textures, not the geometry
        notes.append("the scene's textures differ from the ones recorded (a texture file changed?)")
    for what, key in (("scene", "geometry_sha256"), ("probe", "radiance_sha256")):
        if what == "scene" and old_textures != new_textures:
            continue
        old, new = inputs[what].get(key), result.inputs[what].get(key)
        if old is not None and old != new:
            notes.append(f"the {what}'s {key.replace('_sha256', '')} differs from the one recorded")
    # every layer the manifest records or the fresh render makes (an optional layer on one side only fails)
    names = LAYERS + tuple(n for n in OPTIONAL_LAYERS if n in buffers or n in result.buffers)
    stored, problems = stored_digests(manifest_path.parent, names)
    rows = []
    for name in names:
        recorded = buffers[name]["sha256"] if isinstance(buffers.get(name), dict) else ""
        fresh = buffer_digest(result.buffers[name]) if name in result.buffers else None
        problem = problems.get(name, "" if recorded else "the manifest records no SHA-256 for it")
        rows.append(VerifyRow(name, recorded, stored.get(name), fresh, problem))
    rows.append(_preview_row(manifest, manifest_path, result))
    return VerifyReport(tuple(rows), tuple(notes))


def _preview_row(manifest, manifest_path, result):
    """The row of ``final.png``: its decoded pixels against the fresh render's preview at the
    exposure the manifest's ``preview`` block records (the PNG's bytes depend on the zlib build)."""
    preview = manifest.get("preview")
    if not isinstance(preview, dict) or preview.get("operator") not in ("clamp-srgb", "auto-reinhard"):
        return VerifyRow(PNG_NAME, None, None, None, "the manifest records no preview operator and exposure")
    exposure = preview.get("exposure_ev") if preview["operator"] == "clamp-srgb" else None
    try:
        fresh = preview_image(result, exposure)
    except ParameterError as exc:  # an exposure out of range
        return VerifyRow(PNG_NAME, None, None, None, f"the manifest's preview block is malformed ({exc})")
    try:
        stored = buffer_digest(png_pixels(manifest_path.parent / PNG_NAME, fresh.shape))
        problem = ""
    except InputFileError as exc:
        stored, problem = None, str(exc)
    return VerifyRow(PNG_NAME, None, stored, buffer_digest(fresh), problem)


def digests_json(digests):
    """Canonical JSON text of a digest table (sorted keys, trailing newline)."""
    return json.dumps(digests, indent=2, sort_keys=True) + "\n"
