"""The global part: deferred Lambertian shading by N shadow-mapped directional lights.

Contract (docs/spec.md, "Global pass"), per covered pixel:

1. The world position p is reconstructed from the depth buffer and the camera (paper, Fig. 5):
   :func:`reconstruct_positions`.
2. The interpolated normal n is turned towards the camera (triangles are double-sided).
3. For each light l (direction d_l towards the light, RGB irradiance E_l) with c = n.d_l > 0,
   p goes through the light's map matrix to (x, y, z); the lookup position gets a noise offset
   ``noise_radius x noise[(row + sr_l) mod S, (col + sc_l) mod S]`` (in texels) from the small
   tiled noise texture, repeated over the screen with a per-light tile offset (sr_l, sc_l);
   texel (floor(y'), floor(x')) is read (nearest, no filtering; outside the map = lit) and the
   pixel is lit unless z - b_l > map value, with the bias (in depth units)
   ``b_l = texel_size_l (shadow_bias + (sqrt(2)/2 + noise_radius) tan_l) / depth_range_l``,
   ``tan_l = sqrt(1 - c^2) / c``, that moves the test behind the occluder (paper, Fig. 1; the
   price is light bleeding): the slope term is the most a plane's depth changes between the
   lookup point and the texel centre it reads, so a plane never shadows itself.
4. global = albedo / pi x sum_l E_l c_l v_l, and the scalar visibility (shadow mask)
   ``sum_l Y(E_l) c_l v_l / sum_l Y(E_l) c_l`` with Y the Rec. 709 luminance (1 where no light
   reaches the pixel).  Background pixels: global 0, visibility 1.

Accumulation: float64 per pixel, lights added in index order, whatever the batch size.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from .._jit import hash64, worker_count
from .._validate import check_int, check_real, check_seed, float_array
from ..colour import luminance
from ..errors import ParameterError
from ..model.camera import Camera
from ..model.lights import Lights
from ..model.scene import Scene
from . import _shading_kernels as K
from .raster import GBuffer
from .shadow import default_batch_size, fit_light_frames, iter_shadow_batches

NOISE_SHIFT_STREAM = 0x53484946  # "SHIF": the hash counter that picks per-light tile offsets


def noise_texture(*, size=16, seed=0):
    """The tiled lookup-noise texture: (S, S, 2) float32 offsets uniform in the unit disk."""
    size = check_int("noise texture size", size, 1, 256)
    out = np.empty((size, size, 2), np.float32)
    K.fill_noise_texture(check_seed(seed), out)
    return out


def noise_shifts(n_lights, *, size=16, seed=0):
    """(N, 2) int64 per-light offsets (row, col) into the noise tile: hash64(seed, l, SHIF, k) mod S."""
    seed = check_seed(seed)
    return np.array([[hash64(seed, light, NOISE_SHIFT_STREAM, k) % size for k in (0, 1)]
                     for light in range(n_lights)], np.int64).reshape(n_lights, 2)


def reconstruct_positions(depth, camera):
    """World positions (H, W, 3) float32 of the pixel centres, from NDC depth and the camera.

    The same view-space reconstruction as the local pass (:func:`hybridocc.stages.ssao.view_positions`),
    then the camera-to-world transform; background pixels land on the far plane.
    """
    depth = np.ascontiguousarray(depth, np.float32)
    if depth.shape != camera.shape:
        raise ParameterError(f"depth shape {depth.shape} does not match the camera's {camera.shape}")
    proj = camera.projection_matrix
    view_to_world = np.ascontiguousarray(camera.view_to_world)
    out = np.empty(depth.shape + (3,), np.float32)
    K.reconstruct_world(depth, camera.near, camera.far, proj[0, 0], proj[1, 1], view_to_world, out)
    return out


def face_camera(normal, position, eye):
    """Normals (H, W, 3) float32 flipped where they point away from the camera at ``eye``:
    where ``(n_x t_x + n_y t_y) + n_z t_z < 0`` with ``t = eye - position``, all in float64."""
    n, p = float_array(normal), float_array(position)
    e = np.asarray(eye, np.float64)
    if n.shape[-1:] != (3,) or p.shape != n.shape or e.shape != (3,):
        raise ParameterError(f"face_camera needs normals and positions of one shape (..., 3) and a 3-vector eye, "
                             f"got {n.shape}, {p.shape} and {e.shape}")
    out = np.empty(n.shape, np.float32)
    K.flip_towards(n.reshape(-1, 3), p.reshape(-1, 3), e[0], e[1], e[2], out.reshape(-1, 3))
    return out


@dataclass(frozen=True, eq=False)
class GlobalPass:
    """Output of :func:`shade_global`: image (H, W, 3) float32 linear RGB, visibility (H, W)
    float32 in [0, 1], position (H, W, 3) float32 reconstructed world positions, and
    timings (seconds spent rasterizing shadow maps and shading)."""

    image: np.ndarray
    visibility: np.ndarray
    position: np.ndarray
    timings: dict = field(default_factory=dict)


def _check_inputs(scene, gbuffer, camera, lights):
    """The types of shade_global's inputs, and the G-buffer layers the kernel indexes by pixel
    (depth, triangle_id, normal: their shapes are the camera's; albedo is checked where it is
    read): a layer smaller than the image would be read out of bounds."""
    for name, value, kind in (("scene", scene, Scene), ("camera", camera, Camera), ("lights", lights, Lights),
                              ("gbuffer", gbuffer, GBuffer)):
        if not isinstance(value, kind):
            raise ParameterError(f"{name} must be a hybridocc {kind.__name__}, got {type(value).__name__}")
    h, w = camera.shape
    for name, want in (("depth", (h, w)), ("triangle_id", (h, w)), ("normal", (h, w, 3))):
        got = np.shape(getattr(gbuffer, name))
        if got != want:
            raise ParameterError(f"G-buffer {name} {got} does not match the camera's {want}")
    depth = np.asarray(gbuffer.depth)
    if depth.size and not (depth.min() >= 0.0 and depth.max() <= 1.0):  # NaN fails both
        raise ParameterError("G-buffer depth must be NDC depth in [0, 1] (finite)")


def shade_global(scene, gbuffer, camera, lights, *, shadow_resolution=512, shadow_bias=1.0, noise_radius=1.5,
                 noise_size=16, seed=0, batch_size=None, fill_rule="top-left", progress=None):
    """Run the global pass (see the module docstring).

    Parameters
    ----------
    scene : Scene, the shadow casters
    gbuffer : GBuffer, from :func:`hybridocc.stages.raster.rasterize` with ``camera``
    camera : Camera
    lights : Lights (``directions`` (N, 3), ``irradiance`` (N, 3) float64)
    shadow_resolution : int, shadow-map side R
    shadow_bias : float >= 0, constant bias in texels
    noise_radius : float >= 0, lookup-noise radius in texels (0 = plain shadow mapping)
    noise_size : int, side S of the tiled noise texture
    seed : int, seeds the noise texture and tile offsets
    batch_size : int or None, shadow maps held at once (default: up to 32, within 256 MiB); changes no bit
    progress : callable(int) or None, called with the number of lights done after each batch

    Returns
    -------
    GlobalPass
    """
    shadow_bias = check_real("shadow_bias", shadow_bias, 0.0)
    noise_radius = check_real("noise_radius", noise_radius, 0.0)
    _check_inputs(scene, gbuffer, camera, lights)
    directions = np.ascontiguousarray(lights.directions, np.float64)
    irradiance = np.ascontiguousarray(lights.irradiance, np.float64)
    n = len(directions)
    frames = fit_light_frames(directions, scene.bounds, shadow_resolution)
    batch_size = default_batch_size(frames.resolution, n) if batch_size is None else batch_size
    weight = luminance(irradiance)
    noise = noise_texture(size=noise_size, seed=seed)
    shifts = noise_shifts(n, size=noise_size, seed=seed)

    position = reconstruct_positions(gbuffer.depth, camera)
    covered = np.ascontiguousarray(gbuffer.covered)
    normal = face_camera(gbuffer.normal, position, camera.eye)
    h, w = camera.shape
    albedo = float_array(gbuffer.albedo)
    if albedo.shape != (h, w, 3):
        raise ParameterError(f"G-buffer albedo {albedo.shape} does not match the camera's {(h, w)} x 3")
    acc_rgb = np.zeros((h, w, 3))
    acc_weight = np.zeros((h, w))
    acc_visible = np.zeros((h, w))
    timings = {"shadow_maps": 0.0, "shadow_lookup": 0.0}
    clock = time.perf_counter()
    for start, maps in iter_shadow_batches(scene, frames, batch_size, fill_rule=fill_rule, reuse=True):
        now = time.perf_counter()
        timings["shadow_maps"] += now - clock
        sl = slice(start, start + len(maps))
        K.accumulate_lights(position, normal, covered, directions[sl], irradiance[sl], weight[sl],
                            frames.matrices[sl], maps, noise, shifts[sl], float(noise_radius), float(shadow_bias),
                            frames.texel_size[sl], frames.depth_range[sl], worker_count(h), acc_rgb, acc_weight,
                            acc_visible)
        clock = time.perf_counter()
        timings["shadow_lookup"] += clock - now
        if progress is not None:
            progress(len(maps))
    image = np.empty((h, w, 3), np.float32)
    visibility = np.empty((h, w), np.float32)
    K.finish_global(albedo, acc_rgb, acc_weight, acc_visible, image, visibility)
    return GlobalPass(image, visibility, position, timings)
