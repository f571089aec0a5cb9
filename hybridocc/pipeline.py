"""The deferred pipeline of the paper (Fig. 10), composed from the public stages.

::

    probe --sample_probe--> lights                       (once per probe)
    scene --rasterize--> G-buffer (depth, normal, albedo, triangle id)
    G-buffer + lights + shadow maps --shade_global--> global, visibility
    depth --compute_ssao--> ao_raw --filter_ao--> ao
    final = global x ao                                   (paper, "Combination")

:func:`render` returns a :class:`RenderResult` holding every buffer, so each stage can be
exported and compared on its own.  The library prints nothing; pass ``progress`` to hear
about the long stages.
"""
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from ._validate import (check_bool, check_choice, check_image_size, check_int, check_optional_int, check_optional_real, check_real,
                        check_seed)
from ._version import __version__
from .errors import HybridoccWarning, ParameterError, ResourceError
from .inputs import (apply_overrides, available_memory, describe_bytes, resolve_lights, resolve_view, result_repr,
                     stopwatch)
from .model.background import probe_background
from .model.camera import Camera
from .model.lights import MAX_LIGHTS, Lights
from .model.scene import DEFAULT_CREASE_ANGLE, Scene
from .stages.raster import FILL_RULES, rasterize
from .stages.shading import shade_global
from .stages.shadow import MAX_SHADOW_RESOLUTION, default_batch_size
from .stages.ssao import MAX_SAMPLES, MAX_TILE, compute_ssao, filter_ao
from .stages.supersample import reduce_buffers, supersample_camera, supersample_value
from .stages.texture import textured_gbuffer

#: bumped whenever any output bit of a given configuration changes (see CHANGELOG.md)
OUTPUT_FORMAT_VERSION = 7

#: the buffers of a render, in the order they are written
LAYERS = ("final", "global", "visibility", "ao", "ao_raw", "depth", "normal", "albedo", "position", "triangle_id")
#: layers written after LAYERS when the settings ask for them (``background``) or the scene has
#: textures (``uv``, docs/spec.md "Textures")
OPTIONAL_LAYERS = ("background", "uv")


@dataclass(frozen=True)
class RenderSettings:
    """Every parameter that defines a render (all keyword arguments of :func:`render`).

    width, height : image size in pixels
    lights : number N of directional lights sampled from the probe, 1 .. 4096
    shadow_resolution : side R of each orthographic shadow map
    shadow_bias : constant shadow bias, in shadow-map texels
    noise_radius : radius of the shadow lookup noise, in texels (0 = plain shadow mapping)
    noise_size : side of the tiled noise texture, in pixels
    ssao_samples : SSAO samples per pixel K (even)
    ssao_radius : SSAO sphere radius in world units; None = 3% of the scene's bounding-box diagonal
    ssao_tile : side of the dither tile of per-pixel sample-set rotations
    ssao_depth_tolerance : relative depth difference beyond which the AO filter treats a
        neighbour as across an edge
    seed : seeds the noise texture, per-light noise offsets, SSAO kernel and dither rotations
    fill_rule : rasterization fill rule
    shadow_batch_size : shadow maps held in memory at once; None = up to 32, within 256 MiB.
        A performance knob only: it changes no output bit.
    crease_angle : degrees; how a mesh file without normals is shaded
        (:func:`~hybridocc.model.scene.load_scene`): 0 flat, 180 smooth; unused by built-in scenes
    background : also make the ``background`` layer, the probe seen behind the scene
        (:func:`~hybridocc.model.background.probe_background`); the other layers keep their bits
    probe_rotation : degrees the probe is turned about +Y before sampling (Mitsuba's envmap
        ``to_world`` sense, :class:`~hybridocc.model.probe.Probe`); 0 leaves every bit as before
    supersample : K; every stage runs at K width x K height through the same frustum and each
        layer is reduced to width x height (:mod:`hybridocc.stages.supersample`: float layers by
        a float64 box filter, ``triangle_id`` from one sample); 1 leaves every bit as before
    """

    width: int = 640
    height: int = 480
    lights: int = 128
    shadow_resolution: int = 512
    shadow_bias: float = 1.0
    noise_radius: float = 1.5
    noise_size: int = 16
    ssao_samples: int = 16
    ssao_radius: float | None = None
    ssao_tile: int = 4
    ssao_depth_tolerance: float = 0.05
    seed: int = 0
    fill_rule: str = "top-left"
    shadow_batch_size: int | None = None
    probe_rotation: float = 0.0
    crease_angle: float = DEFAULT_CREASE_ANGLE
    background: bool = False
    supersample: int = 1

    def __post_init__(self):
        check_image_size(self.width, self.height)
        check_int("lights", self.lights, 1, MAX_LIGHTS)
        check_int("shadow_resolution", self.shadow_resolution, 1, MAX_SHADOW_RESOLUTION)
        check_int("ssao_samples", self.ssao_samples, 2, MAX_SAMPLES)
        if self.ssao_samples % 2:
            raise ParameterError(f"ssao_samples must be even (the kernel is point-symmetric), got {self.ssao_samples}")
        check_int("ssao_tile", self.ssao_tile, 1, MAX_TILE)
        check_int("noise_size", self.noise_size, 1, 256)
        for name in ("shadow_bias", "noise_radius", "ssao_depth_tolerance"):
            check_real(name, getattr(self, name), 0.0)
        check_optional_real("ssao_radius", self.ssao_radius, 0.0, lo_open=True)
        check_seed(self.seed)
        check_choice("fill_rule", self.fill_rule, tuple(FILL_RULES))
        check_optional_int("shadow_batch_size", self.shadow_batch_size, 1, MAX_LIGHTS)
        check_real("probe_rotation", self.probe_rotation)
        check_real("crease_angle", self.crease_angle, 0.0, 180.0)
        check_bool("background", self.background)
        supersample_value(self.supersample)

    def global_pass_options(self):
        """The keyword arguments of :func:`~hybridocc.stages.shading.shade_global` these settings define."""
        return dict(shadow_resolution=self.shadow_resolution, shadow_bias=self.shadow_bias,
                    noise_radius=self.noise_radius, noise_size=self.noise_size, seed=self.seed,
                    batch_size=self.shadow_batch_size, fill_rule=self.fill_rule)

    def ssao_radius_for(self, scene):
        """The SSAO radius used for ``scene`` (the explicit one, else 3% of its diagonal)."""
        if self.ssao_radius is not None:
            return float(self.ssao_radius)
        bounds = scene.bounds
        d = bounds[1] - bounds[0]
        return float(0.03 * np.sqrt((d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]))


@dataclass(eq=False)
class RenderResult:
    """Everything a render made: ``buffers`` (name -> array, see :data:`LAYERS`), the
    ``lights``, ``camera`` and ``settings`` used, per-stage ``timings`` in seconds,
    ``inputs``, a description (sources and digests) of the scene and probe, and the ``scene``."""

    buffers: dict
    lights: Lights
    camera: Camera
    settings: RenderSettings
    timings: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    scene: Scene | None = None

    def __getitem__(self, name):
        return self.buffers[name]

    def __repr__(self):
        return result_repr(self)


def estimate_memory(settings, scene, camera=None):
    """Bytes a render with these sizes needs at its peak (an upper estimate)."""
    w, h = (camera.width, camera.height) if camera is not None else (settings.width, settings.height)
    pixels = w * h
    per_pixel = 4 + 4 + 8 + 1 + 12 * 5 + 40 + 12 + 4 + 8 + 12 + 96  # buffers + float64 accumulators + temporaries
    batch = settings.shadow_batch_size or default_batch_size(settings.shadow_resolution, settings.lights)
    maps = batch * 4 * settings.shadow_resolution**2
    per_thread_scene = 40 * len(scene.vertices) * 2  # transformed + snapped vertices, one per thread
    return pixels * per_pixel + maps + per_thread_scene + 64 * 2**20


def render(scene="default", probe=None, *, settings=None, camera=None, light_list=None, probe_layout="auto",
           progress=None, **overrides):
    """Render ``scene`` lit by ``probe`` with hybrid self shadowing.

    Parameters
    ----------
    scene : Scene or str
        A :class:`Scene`, a built-in scene name (``default``, ``sphere``, ``plane``) or a mesh file.
    probe : Probe, str or None
        The light probe, an EXR, RGBE (.hdr, .pic) or PFM path, or None for the built-in default
        probe, turned by ``settings.probe_rotation``.  When ``light_list`` is given it is not
        sampled, only shown by a ``background`` layer (which then needs it).
    settings : RenderSettings, optional; keyword ``overrides`` replace its fields.
    camera : Camera or CameraSpec, optional; default frames the scene's bounding box at the
        settings' size.  A Camera's size must match width/height unless those are left at
        their defaults (:func:`resolve_camera`).
    light_list : Lights, optional; default samples ``settings.lights`` lights from the probe.
    probe_layout : {"auto", "latlong", "angular"}, layout of a probe given as a path.
    progress : callable(stage: str, done: int, total: int), optional

    Returns
    -------
    RenderResult
    """
    settings = apply_overrides(settings, RenderSettings, overrides)
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be a callable(stage, done, total) or None, got {type(progress).__name__}")
    timings = {}
    lap = stopwatch(timings)
    scene, inputs, camera, settings = resolve_view(scene, camera, settings)
    view = supersample_camera(camera, settings.supersample)  # the sample grid; camera when K = 1
    need, have = estimate_memory(settings, scene, view), available_memory()
    if need > 0.8 * have:
        raise ResourceError(f"this render needs about {describe_bytes(need)} but only {describe_bytes(have)} "
                            "are available; lower the image size, shadow resolution or shadow batch size")
    lap("load")
    probe, lights, inputs["probe"] = resolve_lights(probe, light_list, settings.lights, probe_layout,
                                                    rotation=settings.probe_rotation, background=settings.background)
    lap("lights")

    gbuffer = rasterize(scene, view, fill_rule=settings.fill_rule)
    gbuffer, uv = textured_gbuffer(scene, gbuffer)
    lap("gbuffer")
    warn_if_empty(scene, gbuffer, lights)
    done = [0]

    def on_batch(count):
        done[0] += count
        if progress is not None:
            progress("shadow maps + global pass", done[0], len(lights))

    global_pass = shade_global(scene, gbuffer, view, lights, progress=on_batch, **settings.global_pass_options())
    lap("global")
    timings.update({f"global.{k}": v for k, v in global_pass.timings.items()})
    ssao_radius = settings.ssao_radius_for(scene)
    ao_raw = compute_ssao(gbuffer.depth, view, samples=settings.ssao_samples, radius=ssao_radius,
                          tile=settings.ssao_tile, seed=settings.seed)
    ao = filter_ao(ao_raw, gbuffer.depth, view, tile=settings.ssao_tile,
                   depth_tolerance=settings.ssao_depth_tolerance)
    lap("local")
    final = combine(global_pass.image, ao)
    lap("combine")
    buffers = {
        "final": final, "global": global_pass.image, "visibility": global_pass.visibility, "ao": ao,
        "ao_raw": ao_raw, "depth": gbuffer.depth, "normal": gbuffer.normal, "albedo": gbuffer.albedo,
        "position": global_pass.position, "triangle_id": gbuffer.triangle_id,
    }
    if settings.background:
        buffers["background"] = probe_background(probe, view, gbuffer.triangle_id)
    if uv is not None:
        buffers["uv"] = uv
    if view is not camera:
        buffers = reduce_buffers(buffers, settings.supersample)
        lap("supersample")
    inputs["ssao_radius"] = ssao_radius
    return RenderResult(buffers, lights, camera, settings, timings, inputs, scene)


def warn_if_empty(scene, gbuffer, lights):
    """One :class:`HybridoccWarning` when the image will be empty: no pixel covered (the scene is
    outside the view or its triangles are smaller than the pixel grid resolves), or every light
    black (an all-zero probe)."""
    if not gbuffer.covered.any():
        warnings.warn(f"scene {scene.name!r} covers no pixel (outside the view, or triangles too small for the "
                      "pixel grid): the image is background only", HybridoccWarning, stacklevel=3)
    elif not np.any(np.asarray(lights.irradiance) > 0):
        warnings.warn("every light has zero irradiance (an all-zero probe?): the image is black",
                      HybridoccWarning, stacklevel=3)


def combine(global_image, ao):
    """The paper's combination by modulation: final (H, W, 3) float32 = global x ao[..., None]."""
    global_image = np.asarray(global_image, np.float32)
    ao = np.asarray(ao, np.float32)
    if global_image.shape[:2] != ao.shape or global_image.ndim != 3:
        raise ParameterError(f"cannot combine global {global_image.shape} with local {ao.shape}")
    return global_image * ao[..., None]


def settings_dict(settings):
    """The settings as a plain JSON-ready dict."""
    return asdict(settings)


__all__ = ["RenderSettings", "RenderResult", "render", "combine", "estimate_memory", "LAYERS",
           "OUTPUT_FORMAT_VERSION", "__version__"]
