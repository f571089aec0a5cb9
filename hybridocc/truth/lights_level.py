"""Level "lights": the same N lights as the render, with exact visibility."""
import numpy as np

from .._validate import check_int
from ..colour import luminance
from ..errors import ParameterError
from ..model.lights import Lights
from ..stages.shading import face_camera, reconstruct_positions
from . import _kernels as _k
from .raycast import RayCaster, below_surface, surface_points

DEFAULT_RAY_BATCH = 1 << 20


def _light_weights(irradiance):
    return luminance(irradiance)


def finish_images(points, shape, acc_rgb, acc_weight, acc_visible, acc_unshadowed):
    """Scatter per-pixel sums into images exactly as :func:`hybridocc.shade_global` finishes."""
    h, w = shape
    albedo = points.albedo.astype(np.float64)
    image = np.zeros((h * w, 3), np.float32)
    unshadowed = np.zeros((h * w, 3), np.float32)
    image[points.index] = (albedo * acc_rgb / np.pi).astype(np.float32)
    unshadowed[points.index] = (albedo * acc_unshadowed / np.pi).astype(np.float32)
    vis = np.ones(len(points.index), np.float64)
    np.divide(acc_visible, acc_weight, out=vis, where=acc_weight > 0)
    visibility = np.ones(h * w, np.float32)
    visibility[points.index] = vis.astype(np.float32)
    return image.reshape(h, w, 3), visibility.reshape(h, w), unshadowed.reshape(h, w, 3)


def check_ray_batch(ray_batch):
    """Rays held in memory at once, an int in [1024, 2^26]."""
    return check_int("ray_batch", ray_batch, 1024, 1 << 26)


def shade_lights_exact(scene, gbuffer, camera, lights, *, ray_offset=None, ray_batch=DEFAULT_RAY_BATCH, caster=None,
                       points=None, progress=None):
    """Level "lights": the global pass with exact visibility of the same lights.

    Parameters
    ----------
    scene : Scene
    gbuffer : GBuffer from ``rasterize(scene, camera)``
    camera : Camera
    lights : Lights (N directions towards the lights, (N, 3) float64 irradiance)
    ray_offset : float, optional (see :func:`surface_points`)
    ray_batch : int, most rays held in memory at once (changes no bit)
    caster : RayCaster, optional, reused across calls on the same scene
    points : SurfacePoints, optional, reused across calls
    progress : callable(done: int, total: int), optional, after each batch of pixels

    Returns
    -------
    dict
        ``global`` (H, W, 3) float32, ``visibility`` (H, W) float32, ``unshadowed`` (H, W, 3)
        float32 (V = 1), ``rays`` int.
    """
    if not isinstance(lights, Lights):
        raise ParameterError(f"lights must be a hybridocc.Lights, got {type(lights).__name__}")
    ray_batch = check_ray_batch(ray_batch)
    caster = caster or RayCaster(scene)
    points = points or surface_points(scene, gbuffer, camera, ray_offset=ray_offset)
    directions = np.ascontiguousarray(lights.directions, np.float64)
    irradiance = np.ascontiguousarray(lights.irradiance, np.float64)
    weight = _light_weights(irradiance)
    n_pix, n_lights = len(points.index), len(directions)
    acc_rgb, acc_unsh = np.zeros((n_pix, 3)), np.zeros((n_pix, 3))
    acc_weight, acc_visible = np.zeros(n_pix), np.zeros(n_pix)
    chunk = max(1, ray_batch // n_lights)  # pixels per batch; one pixel's rays always fit
    out_o = np.empty((chunk * n_lights, 3), np.float32)
    out_d = np.empty_like(out_o)
    rays = 0
    for start in range(0, n_pix, chunk):
        sl = slice(start, min(n_pix, start + chunk))
        offsets = np.zeros(sl.stop - sl.start + 1, np.int64)
        _k.ray_offsets(points.normal[sl], directions, offsets)
        count = int(offsets[-1])
        _k.emit_light_rays(points.origin[sl], points.normal[sl], directions, offsets, out_o, out_d)
        occluded = caster.occluded(out_o[:count], out_d[:count]) | below_surface(points, sl.start, offsets,
                                                                                  out_d[:count])
        _k.accumulate_lights(points.normal[sl], directions, irradiance, weight, occluded, offsets, acc_rgb[sl],
                           acc_weight[sl], acc_visible[sl], acc_unsh[sl])
        rays += count
        if progress is not None:
            progress(sl.stop, n_pix)
    image, visibility, unshadowed = finish_images(points, camera.shape, acc_rgb, acc_weight, acc_visible, acc_unsh)
    return {"global": image, "visibility": visibility, "unshadowed": unshadowed, "rays": rays}


def unshadowed_global(gbuffer, camera, lights):
    """The global pass without shadows (every light visible): ``albedo / pi sum_l E_l max(0, n.d_l)``.

    Needs no ray casting (and no embreex).  Equal, bit for bit, to :func:`hybridocc.shade_global`
    wherever the latter finds every light visible.

    Parameters
    ----------
    gbuffer : GBuffer
    camera : Camera
    lights : Lights

    Returns
    -------
    (H, W, 3) float32 linear RGB, 0 on background
    """
    covered = gbuffer.covered.ravel()
    index = np.flatnonzero(covered)
    faced = face_camera(gbuffer.normal, reconstruct_positions(gbuffer.depth, camera), camera.eye)
    normal = np.ascontiguousarray(faced.reshape(-1, 3)[index])
    acc = np.zeros((len(index), 3))
    _k.unshadowed(normal, np.ascontiguousarray(lights.directions), np.ascontiguousarray(lights.irradiance), acc)
    h, w = camera.shape
    out = np.zeros((h * w, 3), np.float32)
    out[index] = (gbuffer.albedo.reshape(-1, 3)[index].astype(np.float64) * acc / np.pi).astype(np.float32)
    return out.reshape(h, w, 3)
