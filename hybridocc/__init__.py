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
The specification is docs/spec.md.
"""
from . import testing
from ._version import __version__
from .animation import (AnimatedObject, Animation, MeshSequence, ObjectAnimation, get_animation, iter_render_animation,
                        load_mesh_sequence, render_animation)
from .errors import HybridoccError, HybridoccWarning, InputFileError, ParameterError, ProbeError, ResourceError, SceneError
from .formats.animation import write_animation
from .formats.oracle import load_export
from .formats.render import read_render, write_render
from .formats.truth import write_truth
from .model.camera import Camera, frame_bounds
from .model.lights import Lights, fibonacci_directions, sample_probe
from .model.probe import Probe, default_probe, load_probe, probe_integral, uniform_probe
from .model.scene import Scene, load_scene
from .oracle.compare import Comparison, Tolerance, compare
from .pipeline import LAYERS, OUTPUT_FORMAT_VERSION, RenderResult, RenderSettings, combine, render
from .scenes import default_scene, get_scene
from .stages.raster import GBuffer, rasterize
from .stages.shading import shade_global
from .stages.shadow import fit_light_frames, render_shadow_maps
from .stages.ssao import compute_ssao, filter_ao
from .truth import TruthResult, TruthSettings, render_truth

__all__ = [
    "Camera", "frame_bounds", "HybridoccError", "HybridoccWarning", "InputFileError", "ParameterError", "ProbeError", "ResourceError",
    "SceneError", "Lights", "fibonacci_directions", "sample_probe", "LAYERS", "OUTPUT_FORMAT_VERSION",
    "RenderResult", "RenderSettings", "combine", "render", "Probe", "default_probe", "load_probe",
    "probe_integral", "uniform_probe", "GBuffer", "rasterize", "Scene", "default_scene", "get_scene",
    "load_scene", "shade_global", "fit_light_frames", "render_shadow_maps", "compute_ssao", "filter_ao",
    "read_render", "write_render", "compare", "Comparison", "Tolerance", "load_export",
    "AnimatedObject", "Animation", "MeshSequence", "ObjectAnimation", "get_animation", "iter_render_animation",
    "load_mesh_sequence", "render_animation", "write_animation", "TruthResult", "TruthSettings", "render_truth",
    "write_truth", "testing", "__version__",
]
