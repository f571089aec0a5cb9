"""hybridocc: a bit-reproducible CPU reference renderer for hybrid self shadowing (WSCG 2009).

Public API::

    import hybridocc as ho
    result = ho.render("default", probe=None, lights=128, width=640, height=480)
    result["final"]            # (H, W, 3) float32, = result["global"] * result["ao"][..., None]
    ho.write_render(result, "out/")   # buffers.exr, final.png, manifest.json

The stages are public too: load_scene / default_scene, load_probe / default_probe,
sample_probe, rasterize, shade_global, compute_ssao, filter_ao, combine.  For testing GPU
implementations: compare (metrics and comparators), load_export (`hybridocc export` files),
hybridocc.testing.assert_matches_reference and the pytest plugin (docs/oracle.md).
The specification is docs/spec.md; the package's layers are docs/architecture.md.

The names are re-exported lazily (PEP 562): ``import hybridocc`` loads nothing heavy, and
each name imports its module on first use, so the command line starts fast.
"""
import importlib

from ._version import __version__

#: public name -> the module (relative to this package) that defines it
_EXPORTS = {
    **dict.fromkeys(["AnimatedObject", "Animation", "MeshSequence", "ObjectAnimation", "get_animation",
                     "iter_render_animation", "load_mesh_sequence", "render_animation"], "animation"),
    **dict.fromkeys(["HybridoccError", "InputFileError", "ParameterError", "ProbeError", "ResourceError",
                     "SceneError", "NonFiniteError", "TruthDependencyError", "DistDependencyError",
                     "StoreDependencyError", "StoreAccessError",
                     "HybridoccWarning", "UninformativeReferenceWarning"], "errors"),
    "write_animation": "formats.animation", "load_export": "formats.export", "read_render": "formats.render",
    "write_render": "formats.render", "write_truth": "formats.truth",
    "Camera": "model.camera", "frame_bounds": "model.camera",
    "Lights": "model.lights",
    **dict.fromkeys(["Probe", "default_probe", "load_probe", "uniform_probe"], "model.probe"),
    "Scene": "model.scene", "load_scene": "model.scene",
    **dict.fromkeys(["Comparison", "Tolerance", "compare"], "oracle.compare"),
    **dict.fromkeys(["LAYERS", "OUTPUT_FORMAT_VERSION", "RenderResult", "RenderSettings", "combine", "render"],
                    "pipeline"),
    "default_scene": "scenes", "get_scene": "scenes", "GBuffer": "stages.raster", "rasterize": "stages.raster",
    "shade_global": "stages.shading", "fit_light_frames": "stages.shadow", "render_shadow_maps": "stages.shadow",
    "compute_ssao": "stages.ssao", "filter_ao": "stages.ssao",
    **dict.fromkeys(["fibonacci_directions", "probe_integral", "sample_probe"], "stages.sampling"),
    **dict.fromkeys(["TruthResult", "TruthSettings", "render_truth"], "truth"),
}
#: public submodules reachable as attributes
_MODULES = ("testing", "errors")

__all__ = sorted(_EXPORTS) + ["testing", "__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'hybridocc' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_MODULES))
