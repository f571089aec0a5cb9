"""The one manifest builder: what every output directory (render, truth, animation frame, export)
records about how it was made (docs/output_format.md, "manifest.json").

:func:`build_manifest` writes the common blocks -- format, output-format version, settings,
inputs, camera (:meth:`Camera.to_dict`), lights, buffers (:func:`describe_buffer`), timings,
library versions and platform -- and callers add their own keys.
"""
import os
import platform
import re
import sys
from dataclasses import asdict
from importlib import metadata as importlib_metadata

import numpy as np

from .._version import __version__
from ..errors import InputFileError
from ..io import describe_buffer, read_json
from ..pipeline import OUTPUT_FORMAT_VERSION

__all__ = ["EXR_NAME", "PNG_NAME", "MANIFEST_NAME", "TRUTH_EXTRA_NAME", "ORACLE_NAME", "ANIMATION_MANIFEST_NAME",
           "PREVIEW_NAME", "RUN_FILES", "FRAME_DIR_FORMAT", "claim_folder", "LIBRARIES", "library_versions", "lights_manifest",
           "build_manifest"]

EXR_NAME = "buffers.exr"
PNG_NAME = "final.png"
MANIFEST_NAME = "manifest.json"
#: the other files a run writes at the top of its folder: truth, export index, animation
TRUTH_EXTRA_NAME = "truth_extra.exr"
ORACLE_NAME = "oracle.json"
ANIMATION_MANIFEST_NAME = "animation.json"
PREVIEW_NAME = "preview.gif"
RUN_FILES = (EXR_NAME, PNG_NAME, MANIFEST_NAME, TRUTH_EXTRA_NAME, ORACLE_NAME, ANIMATION_MANIFEST_NAME, PREVIEW_NAME)
#: frame folders of an animation
FRAME_DIR_FORMAT = "frame_{:04d}"
_FRAME_DIR = re.compile(r"frame_[0-9]{4,}")
#: libraries whose versions can affect output bits
LIBRARIES = ("numpy", "numba", "llvmlite", "trimesh", "OpenEXR", "scikit-image", "scipy", "pillow")


def library_versions(extra=()):
    """Versions of Python, hybridocc and the libraries that can affect output bits (None: absent)."""
    versions = {"python": sys.version.split()[0], "hybridocc": __version__}
    for name in LIBRARIES + tuple(extra):
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def lights_manifest(lights):
    """The manifest entry of a light list: count, digests of directions and irradiance (float64), total."""
    return {
        "count": len(lights),
        "directions": describe_buffer(np.ascontiguousarray(lights.directions, np.float64)),
        "irradiance": describe_buffer(np.ascontiguousarray(lights.irradiance, np.float64)),
        "total_irradiance": [float(v) for v in np.asarray(lights.irradiance).sum(axis=0)],
    }


def build_manifest(result, *, format, layers, extra_versions=()):
    """The manifest of a render-like result (``buffers``, ``lights`` or None, ``camera``,
    ``settings``, ``timings``, ``inputs``) as a JSON-ready dict.

    Parameters
    ----------
    result : RenderResult or TruthResult
    format : str, e.g. ``"hybridocc-render"``
    layers : sequence of str, the buffers described (in this order)
    extra_versions : distributions whose versions are recorded beside :data:`LIBRARIES`
    """
    manifest = {
        "format": format,
        "output_format_version": OUTPUT_FORMAT_VERSION,
        "settings": asdict(result.settings),
        "inputs": result.inputs,
        "camera": result.camera.to_dict(),
        "buffers": {name: describe_buffer(result.buffers[name]) for name in layers},
        "timings_s": {k: round(float(v), 6) for k, v in result.timings.items()},
        "versions": library_versions(extra_versions),
        "platform": {"system": platform.system(), "machine": platform.machine(), "processor": platform.processor()},
    }
    if result.lights is not None:
        manifest["lights"] = lights_manifest(result.lights)
    return manifest


def claim_folder(out_dir, written):
    """A folder is one run's, whole: after a run wrote the names in ``written`` into ``out_dir``,
    remove what another kind of run left there -- any of :data:`RUN_FILES` this run did not
    write, the arrays an export's ``oracle.json`` lists when that index goes, and frame folders
    (``frame_KKKK`` holding only a render's three files) this run did not write.  Other files
    are left alone.  Called after the run's own files are in place, so an interrupted run
    leaves the old run's files, never a mixture described by the wrong manifest."""
    out_dir, written = os.fspath(out_dir), set(written)
    names = set(os.listdir(out_dir))
    if ORACLE_NAME in names and ORACLE_NAME not in written:
        index = os.path.join(out_dir, ORACLE_NAME)
        try:
            arrays = read_json(index).get("arrays", {})
            listed = {e[k] for e in arrays.values() for k in ("npy", "bin") if isinstance(e.get(k), str)}
        except (InputFileError, AttributeError, TypeError):
            listed = set()
        os.unlink(index)  # first: without it the folder no longer claims to be an export
        for name in listed & names - written:
            if os.path.basename(name) == name and os.path.isfile(os.path.join(out_dir, name)):
                os.unlink(os.path.join(out_dir, name))
    for name in sorted(names - written):
        path = os.path.join(out_dir, name)
        if name in RUN_FILES and name != ORACLE_NAME and os.path.isfile(path):
            os.unlink(path)
        elif _FRAME_DIR.fullmatch(name) and os.path.isdir(path) and set(os.listdir(path)) <= {EXR_NAME, PNG_NAME,
                                                                                               MANIFEST_NAME}:
            for file in os.listdir(path):
                os.unlink(os.path.join(path, file))
            os.rmdir(path)
