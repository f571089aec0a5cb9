"""The one manifest builder: what every output directory (render, truth, animation frame, export)
records about how it was made (docs/output_format.md, "manifest.json").

:func:`build_manifest` writes the common blocks -- format, output-format version, settings,
inputs, camera (:meth:`Camera.to_dict`), lights, buffers (:func:`describe_buffer`), timings,
library versions and platform -- and callers add their own keys.
"""
import platform
import sys
from dataclasses import asdict
from importlib import metadata as importlib_metadata

import numpy as np

from .._version import __version__
from ..io import describe_buffer
from ..pipeline import OUTPUT_FORMAT_VERSION

__all__ = ["EXR_NAME", "PNG_NAME", "MANIFEST_NAME", "LIBRARIES", "library_versions", "lights_manifest",
           "build_manifest"]

EXR_NAME = "buffers.exr"
PNG_NAME = "final.png"
MANIFEST_NAME = "manifest.json"
#: libraries whose versions can affect output bits
LIBRARIES = ("numpy", "numba", "llvmlite", "trimesh", "OpenEXR", "scikit-image", "scipy", "imageio")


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
