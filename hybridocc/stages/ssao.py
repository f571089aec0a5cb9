"""The local pass: screen-space ambient occlusion from the depth buffer, and its filter.

This is the "local part" of hybrid self shadowing (WSCG 2009, sections 3-4): an SSAO in the
style of [SA07] that reads only the depth component of the G-buffer, samples a sphere around
each pixel's view-space position without using the normal, gets its distance attenuation from
samples that are denser towards the centre, averages the binary test results and clamps;
per-pixel rotations of the few samples (dithering) are removed afterwards by an edge-aware
("adaptive") filter.  Stages::

    ssao_kernel      -> (K, 3) float32   sample points in the unit ball, point-symmetric
    dither_rotations -> (T, T, 3, 3)     one rotation per dither-tile cell
    view_positions   -> (H, W, 3)        depth + camera -> view-space positions
    compute_ssao     -> (H, W) "ao_raw"  occluded fraction f, ao = clamp(2 (1 - f), 0, 1)
    filter_ao        -> (H, W) "ao"      tent filter over one dither period, depth-aware

Contract
--------
* Input depth is the z-buffer: (H, W) NDC depth in [0, 1] (D3D convention, see
  :mod:`hybridocc.model.camera`), converted to C-contiguous float32; exactly 1.0 is background,
  which never occludes and gets ao = 1.
* Every kernel computes in float64 and stores float32.  Randomness comes only from
  :func:`hybridocc._jit.hash_unit`; results are bit-identical across runs, processes and
  thread counts.
* An unoccluded plane gives ao_raw = ao = 1 exactly wherever, over every pixel its sphere
  reaches, the plane's linear depth varies by less than ``bias`` (minus the float32 depth
  quantisation) between the pixel's centre and any point of the pixel; outside that condition
  a few pixels can come out below 1 -- measured in docs/ssao.md, "Known limitations".
* Bad input raises :class:`hybridocc.errors.ParameterError`.

The full specification, precise enough for a GPU implementation, is docs/ssao.md.
"""

import numpy as np

from .._validate import check_int, check_real, check_seed
from ..errors import ParameterError
from ..model.camera import Camera
from . import _ssao_kernels as _k

__all__ = ["ssao_kernel", "dither_rotations", "view_positions", "compute_ssao", "filter_ao",
           "filter_taps", "DEFAULT_BIAS_FRACTION"]

#: default ``bias`` of :func:`compute_ssao` as a fraction of ``radius``
DEFAULT_BIAS_FRACTION = 0.02
MAX_SAMPLES = 256
MAX_TILE = 16


def _check_camera(camera):
    if not isinstance(camera, Camera):
        raise ParameterError(f"camera must be a hybridocc.model.camera.Camera, got {type(camera).__name__}")


def _check_image(name, image, camera):
    """(H, W) real float array matching ``camera.shape``, finite -> C-contiguous float32."""
    array = np.asarray(image)
    if not np.issubdtype(array.dtype, np.floating):
        raise ParameterError(f"{name} must be a floating-point array, got dtype {array.dtype}")
    if array.shape != camera.shape:
        raise ParameterError(f"{name} must have shape (height, width) = {camera.shape}, "
                             f"got {array.shape}")
    array = np.ascontiguousarray(array, dtype=np.float32)
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} holds NaN or Inf values")
    return array


def _check_depth(depth, camera):
    _check_camera(camera)
    depth = _check_image("depth", depth, camera)
    if depth.size and not (depth.min() >= 0.0 and depth.max() <= 1.0):
        raise ParameterError(f"depth must be NDC depth in [0, 1], "
                             f"got values in [{depth.min()}, {depth.max()}]")
    return depth


def _projection_scalars(camera):
    """(near, far, P[0, 0], P[1, 1]) as float64 scalars for the kernels."""
    proj = camera.projection_matrix
    return float(camera.near), float(camera.far), float(proj[0, 0]), float(proj[1, 1])


def ssao_kernel(samples=16, *, seed=0):
    """Generate the SSAO sample kernel: points in the unit ball, denser towards the centre.

    Sample i < K/2 is a direction rejection-sampled from the cube [-1, 1)^3 inside the unit
    ball with counters ``(seed, KERNEL_STREAM + i, attempt, axis)``, normalised, times the
    radius ``0.1 + 0.9 u**2`` (u uniform in [0, 1) from axis 3 of the accepted attempt); sample
    ``i + K/2`` is its exact negative.  Mean radius 0.4 (a uniform ball would give 3/4).

    Parameters
    ----------
    samples : int
        K, even, in [2, 256].
    seed : int
        In [0, 2**63).

    Returns
    -------
    (K, 3) float32
        Every row has norm < 1; ``kernel[K//2:] == -kernel[:K//2]`` bitwise.
    """
    samples = check_int("samples", samples, 2, MAX_SAMPLES)
    if samples % 2:
        raise ParameterError(f"samples must be even (the kernel is point-symmetric), got {samples}")
    seed = check_seed(seed)
    out = np.empty((samples, 3), np.float32)
    _k.generate_sample_kernel(seed, out)
    return out


def dither_rotations(*, tile=4, seed=0):
    """Generate the dither pattern: one rotation matrix per cell of a ``tile`` x ``tile`` tile.

    Pixel (row, col) uses ``rotations[row % tile, col % tile]``.  Cell (r, c) holds the matrix
    of a random unit quaternion (w, x, y, z): rejection-sampled in the 4-ball with counters
    ``(seed, ROTATION_STREAM + r * tile + c, attempt, axis)`` and normalised.  ``tile=1`` is
    no dithering and gives the identity.

    Parameters
    ----------
    tile : int
        In [1, 16].
    seed : int
        In [0, 2**63).

    Returns
    -------
    (tile, tile, 3, 3) float32
        Rotation matrices (orthonormal, det +1 to float32 precision), acting on column vectors.
    """
    tile = check_int("tile", tile, 1, MAX_TILE)
    seed = check_seed(seed)
    out = np.empty((tile, tile, 3, 3), np.float32)
    _k.generate_dither_rotations(seed, out)
    return out


def view_positions(depth, camera):
    """Reconstruct view-space positions from the depth buffer.

    Pixel (r, c) lies on the ray through its centre (c + 0.5, r + 0.5) at linear depth
    ``d = near far / (far - z (far - near))``: ``(x_ndc d / P00, y_ndc d / P11, -d)``.
    Background pixels (z = 1) get the point at ``d = far``.

    Parameters
    ----------
    depth : (H, W) array of float
        NDC depth in [0, 1]; (H, W) = ``camera.shape``.
    camera : hybridocc.model.camera.Camera

    Returns
    -------
    (H, W, 3) float32
        View-space x, y, z (z = -d < 0).
    """
    depth = _check_depth(depth, camera)
    near, far, p00, p11 = _projection_scalars(camera)
    out = np.empty(depth.shape + (3,), np.float32)
    _k.reconstruct_view_positions(depth, near, far, p00, p11, out)
    return out


def compute_ssao(depth, camera, *, samples=16, radius=0.5, bias=None, tile=4, seed=0):
    """Estimate the raw (dithered) ambient occlusion of every pixel: "ao_raw".

    For a pixel at view position P (see :func:`view_positions`) with rotation R (its dither
    cell) and each kernel sample k: S = P + radius R k is projected to the window; it is
    occluded iff it lands on a non-background pixel whose linear depth d_buf satisfies
    ``bias < d_s - d_buf < radius`` (d_s = -S.z).  Samples off screen or nearer than the near
    plane are unoccluded.  The upper bound is a range check: occluders much nearer the camera
    than the sphere do not count, which avoids dark halos around silhouettes.
    With f = occluded / K, ``ao_raw = clamp(2 (1 - f), 0, 1)``: a plane occludes at most one
    sample of each symmetric pair, so f <= 1/2 and ao_raw = 1; concave regions get < 1.

    Parameters
    ----------
    depth : (H, W) array of float
        NDC depth in [0, 1], background exactly 1.0; (H, W) = ``camera.shape``.
    camera : hybridocc.model.camera.Camera
    samples : int
        Kernel size K, even, in [2, 256] (see :func:`ssao_kernel`).
    radius : float
        Sphere radius in view-space units, > 0.
    bias : float or None
        Self-occlusion threshold in view-depth units, in [0, radius); None means
        ``DEFAULT_BIAS_FRACTION * radius`` (0.02 radius).
    tile : int
        Dither tile size in [1, 16] (see :func:`dither_rotations`).
    seed : int
        Seed of both the kernel and the rotations, in [0, 2**63).

    Returns
    -------
    (H, W) float32
        ao_raw in [0, 1]; its values are ``min(1, 2 (K - hits) / K)`` rounded to float32.
    """
    depth = _check_depth(depth, camera)
    radius = check_real("radius", radius)
    if radius <= 0.0:
        raise ParameterError(f"radius must be > 0, got {radius}")
    bias = DEFAULT_BIAS_FRACTION * radius if bias is None else check_real("bias", bias)
    if not 0.0 <= bias < radius:
        raise ParameterError(f"bias must be in [0, radius) = [0, {radius}), got {bias}")
    kernel = ssao_kernel(samples, seed=seed)
    rotations = dither_rotations(tile=tile, seed=seed)
    near, far, p00, p11 = _projection_scalars(camera)
    out = np.empty(depth.shape, np.float32)
    _k.estimate_occlusion(depth, kernel, rotations, near, far, p00, p11, radius, bias, out)
    return out


def filter_taps(tile=4):
    """1-D weights of the de-dithering filter: a width-``tile`` box, area-sampled.

    Tap o (|o| <= tile // 2) weighs twice the overlap of the pixel [o - 1/2, o + 1/2] with
    [-tile/2, tile/2]: even tile -> tile + 1 taps [1, 2, ..., 2, 1]; odd tile -> tile taps
    [2, ..., 2]; tile 1 -> [2], the identity.  The sum is 2 tile and every residue mod
    tile gets weight 2, so each dither phase counts equally.

    Returns
    -------
    (2 (tile // 2) + 1,) float64
    """
    tile = check_int("tile", tile, 1, MAX_TILE)
    half = tile // 2
    taps = np.full(2 * half + 1, 2.0)
    if tile % 2 == 0:
        taps[0] = taps[-1] = 1.0
    return taps


def filter_ao(ao_raw, depth, camera, *, tile=4, depth_tolerance=0.05):
    """Remove the dither pattern with an edge-aware ("adaptive") filter: "ao".

    The 2-D window is the outer product of :func:`filter_taps`; a neighbour q of pixel p keeps
    its weight only if it is inside the image, not background, and
    ``|d_q - d_p| <= depth_tolerance * d_p`` (linear view depths); the weighted mean is
    normalised by the kept weights (the centre always counts).  Background stays 1.  On a
    constant region the output is exact; a period-``tile`` pattern on a plane becomes its tile
    mean wherever the whole window is kept; nothing leaks across a depth step larger than the
    tolerance.

    Parameters
    ----------
    ao_raw : (H, W) array of float
        Output of :func:`compute_ssao`; finite.
    depth : (H, W) array of float
        The NDC depth buffer it was computed from.
    camera : hybridocc.model.camera.Camera
    tile : int
        The dither tile size used for ao_raw, in [1, 16]; tile 1 makes the filter the identity.
    depth_tolerance : float
        Relative linear-depth tolerance, >= 0.

    Returns
    -------
    (H, W) float32
    """
    depth = _check_depth(depth, camera)
    ao_raw = _check_image("ao_raw", ao_raw, camera)
    taps = filter_taps(tile)
    tolerance = check_real("depth_tolerance", depth_tolerance)
    if tolerance < 0.0:
        raise ParameterError(f"depth_tolerance must be >= 0, got {tolerance}")
    near, far, _, _ = _projection_scalars(camera)
    out = np.empty(depth.shape, np.float32)
    _k.filter_occlusion(ao_raw, depth, taps, near, far, tolerance, out)
    return out
