"""The directory of a render: ``buffers.exr`` (every layer), ``final.png`` and ``manifest.json``
(docs/output_format.md), published whole (:func:`hybridocc.formats.manifest.run_folder`)."""
import os
from pathlib import Path

from ..io import (DEFAULT_EXPOSURE_EV, preview_description, preview_srgb, read_exr, read_json, write_exr,
                  write_json, write_png)
from ..errors import ParameterError
from ..pipeline import LAYERS, OPTIONAL_LAYERS, OUTPUT_FORMAT_VERSION, RenderResult
from .manifest import EXR_NAME, MANIFEST_NAME, PNG_NAME, build_manifest, run_folder

__all__ = ["write_render", "read_render", "render_manifest", "stage_render"]


def render_manifest(result):
    """The manifest of a :class:`~hybridocc.pipeline.RenderResult` as a JSON-ready dict."""
    return build_manifest(result, format="hybridocc-render", layers=result_layers(result))


def result_layers(result):
    """:data:`LAYERS` and the optional layers (``background``) the result holds, in order."""
    return LAYERS + tuple(name for name in OPTIONAL_LAYERS if name in result.buffers)


def preview_radiance(result):
    """What a result's preview shows, (H, W, 3) float32: ``final``, plus the ``background``
    layer where the result has one (0 wherever a triangle is seen)."""
    final = result.buffers["final"]
    if "background" in result.buffers:
        final = final + result.buffers["background"]
    return final


def preview_image(result, exposure=DEFAULT_EXPOSURE_EV):
    """The uint8 preview of a result: :func:`~hybridocc.io.preview_srgb` of
    :func:`preview_radiance`."""
    return preview_srgb(preview_radiance(result), exposure)


def write_render(result, out_dir, *, png=True, exposure=DEFAULT_EXPOSURE_EV):
    """Write ``buffers.exr`` (every layer), ``final.png`` and ``manifest.json`` into ``out_dir``.

    ``exposure``: EV of the preview (:func:`~hybridocc.io.preview_srgb`; None = automatic).
    Returns the manifest dict.  The folder is published whole: a reader (or a kill at any
    moment) finds the old folder or the new one, never a mixture; a user's own files in it stay
    (:func:`hybridocc.formats.manifest.run_folder`).
    """
    if not isinstance(result, RenderResult):
        raise ParameterError(f"write_render needs a hybridocc.RenderResult, got {type(result).__name__}")
    with run_folder(out_dir) as staging:
        return stage_render(staging, result, png=png, exposure=exposure)


def stage_render(staging, result, *, png=True, exposure=DEFAULT_EXPOSURE_EV):
    """Write a render's three files into a :class:`~hybridocc.io.run_folder.RunStaging` (or an
    :class:`~hybridocc.io.OutputStaging`); returns the manifest."""
    manifest = render_manifest(result)
    manifest["preview"] = preview_description(exposure)
    manifest["inputs"] = {key: dict(value) if isinstance(value, dict) else value for key, value in manifest["inputs"].items()}
    for info in manifest["inputs"].values():  # where verify finds the input files again
        if isinstance(info, dict) and "absolute_path" in info:
            info["relative_to_manifest"] = os.path.relpath(info["absolute_path"], os.path.abspath(staging.out_dir))
    write_exr(staging.path(EXR_NAME), {name: result.buffers[name] for name in result_layers(result)},
              metadata={"hybridocc.output_format_version": str(OUTPUT_FORMAT_VERSION)})
    if png:
        write_png(staging.path(PNG_NAME), preview_image(result, exposure))
    write_json(staging.path(MANIFEST_NAME), manifest)
    return manifest


def read_render(out_dir):
    """``(buffers, manifest)`` read back from a directory written by :func:`write_render`."""
    out_dir = Path(out_dir)
    return read_exr(out_dir / EXR_NAME), read_json(out_dir / MANIFEST_NAME)
