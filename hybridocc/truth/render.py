"""The truth "render": settings, result and :func:`render_truth` (contract: :mod:`hybridocc.truth`)."""
from dataclasses import dataclass, field

import numpy as np

from .._validate import check_choice, check_image_size, check_int, check_optional_real, check_real, check_seed
from ..model.camera import Camera
from ..model.lights import MAX_LIGHTS, Lights
from ..model.scene import DEFAULT_CREASE_ANGLE
from ..inputs import apply_overrides, resolve_lights, resolve_view, result_repr, stopwatch
from ..stages.raster import FILL_RULES, rasterize
from ..stages.shading import reconstruct_positions
from ..stages.texture import textured_gbuffer
from .lights_level import DEFAULT_RAY_BATCH, shade_lights_exact
from .probe_level import STRATA_CELLS, shade_probe_exact
from .raycast import RayCaster, surface_points

#: the two levels of the ground truth
LEVELS = ("lights", "probe")


#: layers written beside LAYERS, in truth_extra.exr
EXTRA_LAYERS = ("unshadowed", "stderr")


@dataclass(frozen=True)
class TruthSettings:
    """Every parameter of a ground-truth image (all keyword arguments of :func:`render_truth`).

    width, height : image size in pixels
    level : "lights" (the same N lights, exact visibility) or "probe" (the probe, converged)
    lights : N, for level "lights"
    samples : M stratified probe samples per pixel and repeat, for level "probe"
    repeats : independent stratifications averaged, for level "probe" (>= 2)
    tolerance : None, or the relative standard error at which doubling M stops (level "probe")
    max_samples : cap of M under ``tolerance``
    ray_offset : ray-origin offset along the geometric normal; None = 1e-4 x bounding-box diagonal
    seed : seeds the probe strata jitter
    fill_rule : rasterization fill rule of the G-buffer
    ray_batch : rays held in memory at once; a performance knob that changes no bit
    probe_rotation : degrees the probe is turned about +Y (as ``RenderSettings.probe_rotation``)
    crease_angle : shading of mesh files without normals (as ``RenderSettings.crease_angle``)
    """

    width: int = 640
    height: int = 480
    level: str = "probe"
    lights: int = 128
    samples: int = 4096
    repeats: int = 2
    tolerance: float | None = None
    max_samples: int = 65536
    ray_offset: float | None = None
    seed: int = 0
    fill_rule: str = "top-left"
    ray_batch: int = DEFAULT_RAY_BATCH
    probe_rotation: float = 0.0
    crease_angle: float = DEFAULT_CREASE_ANGLE

    def __post_init__(self):
        check_image_size(self.width, self.height)
        check_choice("level", self.level, LEVELS)
        check_int("lights", self.lights, 1, MAX_LIGHTS)
        check_int("samples", self.samples, 1, 1 << 20)
        check_int("max_samples", self.max_samples, 1, 1 << 20)
        check_int("repeats", self.repeats, 2, 64)
        check_optional_real("tolerance", self.tolerance, 0, lo_open=True)
        check_optional_real("ray_offset", self.ray_offset, 0, lo_open=True)
        check_seed(self.seed)
        check_choice("fill_rule", self.fill_rule, tuple(FILL_RULES))
        check_int("ray_batch", self.ray_batch, 1024, 1 << 26)
        check_real("probe_rotation", self.probe_rotation)
        check_real("crease_angle", self.crease_angle, 0.0, 180.0)


@dataclass(eq=False)
class TruthResult:
    """A ground-truth image: ``buffers`` (LAYERS + EXTRA_LAYERS), the ``lights`` (level
    "lights"; None for "probe"), ``camera``, ``settings``, ``timings`` (s), ``inputs``
    (scene and probe descriptions), ``stats`` (rays, samples, error estimates, ray offset) and
    the ``scene``."""

    buffers: dict
    lights: Lights | None
    camera: Camera
    settings: TruthSettings
    timings: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    scene: object = None

    def __getitem__(self, name):
        return self.buffers[name]

    def __repr__(self):
        return result_repr(self)


def render_truth(scene="default", probe=None, *, settings=None, camera=None, light_list=None, probe_layout="auto",
                 gbuffer=None, caster=None, progress=None, **overrides):
    """The ground truth of ``scene`` lit by ``probe`` (see the module docstring).

    Parameters
    ----------
    scene : Scene or str
        A Scene, a built-in scene name, a study scene name (:mod:`hybridocc.scenes.study`) or a mesh file.
    probe : Probe, str or None (the built-in default probe)
    settings : TruthSettings, optional; keyword ``overrides`` replace its fields
    camera : Camera, optional; default frames the scene's bounding box like :func:`hybridocc.render`
    light_list : Lights, optional, level "lights" only; default ``sample_probe(probe, settings.lights)``
    probe_layout : {"auto", "latlong", "angular"}
    gbuffer : GBuffer, optional, already rasterized with ``camera``
    caster : RayCaster, optional, reused for the same scene
    progress : callable(stage: str, done: int, total: int), optional

    Returns
    -------
    TruthResult
    """
    settings = apply_overrides(settings, TruthSettings, overrides)
    timings = {}
    lap = stopwatch(timings)
    scene, inputs, camera, settings = resolve_view(scene, camera, settings)
    probe, lights, inputs["probe"] = resolve_lights(probe, light_list, settings.lights, probe_layout,
                                                    sample=settings.level == "lights", rotation=settings.probe_rotation)
    caster = caster or RayCaster(scene)
    lap("load")
    if gbuffer is None:
        gbuffer = textured_gbuffer(scene, rasterize(scene, camera, fill_rule=settings.fill_rule))[0]
    points = surface_points(scene, gbuffer, camera, ray_offset=settings.ray_offset)
    lap("gbuffer")

    def on_progress(done, total):
        if progress is not None:
            progress(f"truth ({settings.level})", done, total)

    common = dict(ray_batch=settings.ray_batch, caster=caster, points=points, progress=on_progress)
    stats = {"ray_offset": points.ray_offset, "covered_pixels": int(len(points.index)),
             "embree_threads": caster.threads}
    if settings.level == "lights":
        out = shade_lights_exact(scene, gbuffer, camera, lights, **common)
        stderr = np.zeros(camera.shape + (3,), np.float32)
        stats.update(rays=int(out["rays"]), lights=len(lights))
    else:
        out = shade_probe_exact(scene, gbuffer, camera, probe, samples=settings.samples, repeats=settings.repeats,
                                tolerance=settings.tolerance, max_samples=settings.max_samples, seed=settings.seed,
                                **common)
        stderr = out["stderr"]
        stats.update(rays=int(out["rays"]), samples=int(out["samples"]), repeats=settings.repeats,
                     samples_per_pixel=int(out["samples"]) * settings.repeats,
                     relative_stderr=out["relative_stderr"], relative_stderr_max=out["relative_stderr_max"],
                     history=[[int(m), float(e)] for m, e in out["history"]], strata_cells=STRATA_CELLS)
    lap("rays")
    shape = camera.shape
    buffers = {
        "final": out["global"], "global": out["global"], "visibility": out["visibility"],
        "ao": np.ones(shape, np.float32), "ao_raw": np.ones(shape, np.float32), "depth": gbuffer.depth,
        "normal": gbuffer.normal, "albedo": gbuffer.albedo, "position": reconstruct_positions(gbuffer.depth, camera),
        "triangle_id": gbuffer.triangle_id, "unshadowed": out["unshadowed"], "stderr": stderr,
    }
    stats["rays_per_second"] = stats["rays"] / max(timings["rays"], 1e-9)
    return TruthResult(buffers, lights, camera, settings, timings, inputs, stats, scene)
