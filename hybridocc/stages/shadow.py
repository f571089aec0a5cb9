"""Orthographic shadow maps, one per directional light, generated in batches.

Light frame (docs/spec.md, "Shadow maps").  For a light direction d (unit, pointing towards
the light) the frame's axes are the branchless orthonormal basis of Duff et al. (2017)::

    s = copysign(1, d_z), a = -1 / (s + d_z), b = d_x d_y a
    e1 = (1 + s d_x^2 a, s b, -s d_x),  e2 = (b, s + d_y^2 a, -d_y)

and the light-space coordinates of a world point p are u = e1.p, v = e2.p, t = -d.p (t grows
away from the light); (e1, e2, d) is right-handed, like a camera's (right, up, back) looking
along -d.  The frame is fitted to the scene's bounding box: the eight corners'
(u, v, t) give a square window of side ``size`` = (1 + 2 margin) max(u range, v range) around
the centre of the (u, v) ranges, and a depth range [t0, t1] widened by ``margin`` of its length
on both sides.  The map matrix M (3 x 4, float64) takes p to

    x_texel = (u - u0) R / size,  y_texel = (v - v0) R / size,  depth = (t - t0) / (t1 - t0)

so texel (row, col) = (floor(y_texel), floor(x_texel)) covers R x R texels over the window; the
map stores float32 depth in [0, 1], cleared to 1.  The maps are rasterized by the same core as
the G-buffer (8 subpixel bits, top-left rule, depth LESS); no clipping is needed because the
window contains the whole scene.

Streaming: :func:`iter_shadow_batches` yields at most ``batch_size`` maps at a time, so memory
is ``batch_size x R^2 x 4`` bytes whatever the number of lights.  A map depends only on its
light, never on the batch it was drawn in.
"""
import weakref
from dataclasses import dataclass

import numpy as np

from .._validate import check_int
from ..errors import ParameterError
from ..model.lights import check_directions
from ..model.scene import Scene
from . import _shadow_kernels as K
from .raster import fill_rule_code

MAX_SHADOW_RESOLUTION = 8192
DEFAULT_BATCH_BYTES = 256 * 2**20  # shadow maps held at once
DEFAULT_BATCH_MAPS = 32  # and at most this many, so progress is reported every 32 lights
FIT_MARGIN = 0.01


@dataclass(frozen=True, eq=False)
class ShadowFrames:
    """Fitted light frames: matrices (N, 3, 4) float64, texel_size (N,) and depth_range (N,)
    float64 in world units, resolution R."""

    matrices: np.ndarray
    texel_size: np.ndarray
    depth_range: np.ndarray
    resolution: int

    def __len__(self):
        return len(self.matrices)


def light_basis(directions):
    """(N, 3, 3) float64 rows e1, e2, -d of the light frames (see the module docstring)."""
    d = np.asarray(directions, np.float64)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    s = np.copysign(1.0, z)
    a = -1.0 / (s + z)
    b = x * y * a
    e1 = np.stack([1.0 + s * x * x * a, s * b, -s * x], axis=1)
    e2 = np.stack([b, s + y * y * a, -y], axis=1)
    return np.stack([e1, e2, -d], axis=1)


def _project(basis, points):
    """(N, P, 3): each basis row dotted with each point, summed left to right (no BLAS)."""
    return ((basis[:, None, :, 0] * points[None, :, None, 0] + basis[:, None, :, 1] * points[None, :, None, 1])
            + basis[:, None, :, 2] * points[None, :, None, 2])


def fit_light_frames(directions, bounds, resolution, *, margin=FIT_MARGIN):
    """Fit one orthographic shadow frame per light direction to the box ``bounds``.

    Parameters
    ----------
    directions : (N, 3) float64 unit vectors towards the lights
    bounds : (2, 3) scene bounding box
    resolution : int, shadow-map side R in [1, 8192]

    Returns
    -------
    ShadowFrames
    """
    resolution = check_resolution(resolution)
    bounds = _check_bounds(bounds)
    basis = light_basis(check_directions(directions))
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    local = _project(basis, corners)  # (N, 8, 3)
    lo, hi = local.min(axis=1), local.max(axis=1)
    extent = max(float(np.abs(bounds).max()), 1e-12) * 1e-6  # keeps flat scenes non-degenerate
    size = (1.0 + 2.0 * margin) * np.maximum(np.maximum(hi[:, 0] - lo[:, 0], hi[:, 1] - lo[:, 1]), extent)
    u0 = 0.5 * (lo[:, 0] + hi[:, 0]) - 0.5 * size
    v0 = 0.5 * (lo[:, 1] + hi[:, 1]) - 0.5 * size
    depth_range = np.maximum(hi[:, 2] - lo[:, 2], extent) * (1.0 + 2.0 * margin)
    t0 = lo[:, 2] - margin * (depth_range / (1.0 + 2.0 * margin))
    scale = resolution / size
    m = np.zeros((len(basis), 3, 4))
    m[:, 0, :3] = basis[:, 0] * scale[:, None]
    m[:, 0, 3] = -u0 * scale
    m[:, 1, :3] = basis[:, 1] * scale[:, None]
    m[:, 1, 3] = -v0 * scale
    m[:, 2, :3] = basis[:, 2] / depth_range[:, None]
    m[:, 2, 3] = -t0 / depth_range
    return ShadowFrames(np.ascontiguousarray(m), size / resolution, depth_range, resolution)


def _check_bounds(bounds):
    """A finite (2, 3) float64 box with min <= max, else ParameterError."""
    try:
        box = np.asarray(bounds, np.float64)
    except (TypeError, ValueError):
        box = None
    if box is None or box.shape != (2, 3) or not np.isfinite(box).all() or (box[0] > box[1]).any():
        raise ParameterError(f"bounds must be a finite (2, 3) box with min <= max, got {np.shape(bounds)}")
    return box


def _check_frames(frames):
    """``frames`` if it is a ShadowFrames whose arrays match (N, 3, 4) / (N,) float64 and whose
    resolution is valid: the kernels index the maps by its resolution and the matrices by row."""
    if not isinstance(frames, ShadowFrames):
        raise ParameterError(f"frames must be a ShadowFrames (fit_light_frames), got {type(frames).__name__}")
    check_resolution(frames.resolution)
    n = len(frames.matrices)
    shapes = (np.shape(frames.matrices), np.shape(frames.texel_size), np.shape(frames.depth_range))
    if shapes != ((n, 3, 4), (n,), (n,)) or np.asarray(frames.matrices).dtype != np.float64:
        raise ParameterError(f"ShadowFrames arrays must be (N, 3, 4) float64, (N,) and (N,), got {shapes}")
    return frames


def light_view_projection(frames, directions):
    """A view and an orthographic projection per light that together give the map matrix.

    ``view`` has rows (e1, e2, d) of the light basis (a camera at the origin looking along -d,
    z_view = d.p = -t), ``projection`` maps the light's window to NDC x, y in [-1, 1] (with
    y_ndc = 1 - 2 y_texel / R, so the usual window transform ``y_win = (1 - y_ndc) R / 2`` gives
    texel rows) and t to NDC z in [0, 1].  ``viewport(projection @ view @ p)`` equals
    ``frames.matrices @ p`` up to float64 rounding; the 3 x 4 map matrices are normative.

    Returns
    -------
    views, projections : (N, 4, 4) float64
    windows : (N, 6) float64, u0, u1, v0, v1, t0, t1
    """
    basis = light_basis(directions)  # rows e1, e2, -d
    m = frames.matrices
    size = frames.texel_size * frames.resolution
    scale = frames.resolution / size
    u0, v0 = -m[:, 0, 3] / scale, -m[:, 1, 3] / scale
    t0 = -m[:, 2, 3] * frames.depth_range
    n = len(m)
    views = np.zeros((n, 4, 4))
    views[:, 0, :3], views[:, 1, :3], views[:, 2, :3] = basis[:, 0], basis[:, 1], -basis[:, 2]
    views[:, 3, 3] = 1.0
    proj = np.zeros((n, 4, 4))
    proj[:, 0, 0] = 2.0 / size
    proj[:, 0, 3] = -2.0 * u0 / size - 1.0
    proj[:, 1, 1] = -2.0 / size
    proj[:, 1, 3] = 1.0 + 2.0 * v0 / size
    proj[:, 2, 2] = -1.0 / frames.depth_range
    proj[:, 2, 3] = -t0 / frames.depth_range
    proj[:, 3, 3] = 1.0
    windows = np.stack([u0, u0 + size, v0, v0 + size, t0, t0 + frames.depth_range], axis=1)
    return views, proj, windows


def check_resolution(resolution):
    return check_int("shadow resolution", resolution, 1, MAX_SHADOW_RESOLUTION)


def default_batch_size(resolution, n_lights, *, budget_bytes=DEFAULT_BATCH_BYTES, max_maps=DEFAULT_BATCH_MAPS):
    """How many R x R float32 maps to hold at once: as many as fit in ``budget_bytes``, at
    least 1, at most ``max_maps`` and ``n_lights``."""
    return int(max(1, min(n_lights, max_maps, budget_bytes // (4 * resolution * resolution))))


def render_shadow_maps(scene, frames, indices=None, *, fill_rule="top-left"):
    """Rasterize the shadow maps of the lights ``indices`` (default: all); (B, R, R) float32."""
    _check_frames(frames)
    _check_scene(scene)
    indices = np.arange(len(frames)) if indices is None else np.asarray(indices, np.int64)
    if indices.size and (indices.min() < 0 or indices.max() >= len(frames)):
        raise ParameterError(f"shadow-map indices must lie in [0, {len(frames) - 1}]")
    return _draw(_frame_geometry(scene), frames, indices, fill_rule_code(fill_rule))


def _check_scene(scene):
    if not isinstance(scene, Scene):
        raise ParameterError(f"scene must be a hybridocc Scene, got {type(scene).__name__}")


def _frame_geometry(scene):
    """What every light of a frame shares: the corners (9, T) of its drawable triangles.  Kept
    while the scene lives (its arrays are read-only), for the next frame or batch of lights."""
    corners = _geometry_of.get(scene)
    if corners is None:
        corners = K.triangle_corners(scene.vertices, K.drawable_triangles(scene.vertices, scene.faces))
        _geometry_of[scene] = corners
    return corners


_geometry_of = weakref.WeakKeyDictionary()  # Scene -> corners (9, T) float32


def _draw(geometry, frames, indices, fill_code, maps=None):
    """The maps of lights ``indices`` from the frame's geometry (:func:`_frame_geometry`),
    drawn into ``maps`` (B, R, R) float32 (a new array when None; the kernel clears it)."""
    r = frames.resolution
    maps = np.empty((len(indices), r, r), np.float32) if maps is None else maps
    if not maps.flags.c_contiguous:  # the kernel addresses each map as R x R contiguous texels
        raise ParameterError("shadow maps must be one C-contiguous (B, R, R) float32 array")
    K.draw_depth_maps(geometry, np.ascontiguousarray(frames.matrices[indices]), np.arange(len(indices)),
                      K.worker_count(len(indices)), fill_code, K.FLOAT_EXACT_SNAP, maps)
    return maps


def iter_shadow_batches(scene, frames, batch_size, *, fill_rule="top-left", reuse=False):
    """Yield ``(start, maps)`` with maps (B, R, R) float32 for lights start .. start+B-1.

    ``reuse=True`` draws every batch into one buffer (no allocation and page faults per
    batch): each ``maps`` is then valid only until the next batch is requested."""
    _check_frames(frames)
    _check_scene(scene)
    try:
        whole = not isinstance(batch_size, (bool, np.bool_)) and int(batch_size) == batch_size and batch_size >= 1
    except (TypeError, ValueError, OverflowError):  # a string, NaN, inf
        whole = False
    if not whole:
        raise ParameterError(f"shadow batch size must be a positive integer, got {batch_size!r}")
    fill_code = fill_rule_code(fill_rule)
    geometry = _frame_geometry(scene)  # shared by every batch
    r = frames.resolution
    buffer = np.empty((min(int(batch_size), len(frames)), r, r), np.float32) if reuse else None
    for start in range(0, len(frames), int(batch_size)):
        stop = min(start + int(batch_size), len(frames))
        maps = None if buffer is None else buffer[:stop - start]
        yield start, _draw(geometry, frames, np.arange(start, stop), fill_code, maps)
