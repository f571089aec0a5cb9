"""Ray casting against every triangle of a scene (Embree), and the surface points rays start from."""
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ParameterError, TruthDependencyError
from ..stages.shading import face_camera, reconstruct_positions

#: default ray offset as a fraction of the scene's bounding-box diagonal
RAY_OFFSET_FRACTION = 1e-4


def _embree():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:
        raise TruthDependencyError("the ground truth needs Embree: pip install 'hybridocc[truth]' "
                                   f"(the embreex package; import failed: {exc})") from None
    return rtcore_scene, TriangleMesh


class RayCaster:
    """Occlusion queries against every triangle of a scene, with Embree.

    Parameters
    ----------
    scene : Scene
    threads : int, optional
        Threads calling Embree at once (default ``numba.get_num_threads()``); changes no result.
    """

    def __init__(self, scene, *, threads=None):
        rtcore_scene, TriangleMesh = _embree()
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, np.ascontiguousarray(scene.vertices, np.float32),
                                  np.ascontiguousarray(scene.faces, np.int32))
        self.threads = max(1, int(threads or numba.get_num_threads()))
        # commit the BVH now, on one thread, before any concurrent query
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0.0, 1.0, 0.0]], np.float32), query="OCCLUDED")
        self.rays_cast = 0

    def occluded(self, origins, directions):
        """Whether each ray ``origins[i] + t directions[i]``, ``t > 0``, hits any triangle.

        Parameters
        ----------
        origins, directions : (B, 3) float32, C-contiguous (directions need not be unit)

        Returns
        -------
        (B,) bool
        """
        n = len(origins)
        if n == 0:
            return np.zeros(0, bool)
        self.rays_cast += n
        parts = min(self.threads, max(1, n // 4096))
        if parts == 1:
            return self._scene.run(origins, directions, query="OCCLUDED") != -1
        bounds = np.linspace(0, n, parts + 1).astype(np.int64)
        out = np.empty(n, bool)

        def work(k):
            a, b = bounds[k], bounds[k + 1]
            out[a:b] = self._scene.run(origins[a:b], directions[a:b], query="OCCLUDED") != -1

        with ThreadPoolExecutor(parts) as pool:
            list(pool.map(work, range(parts)))
        return out


@dataclass(frozen=True, eq=False)
class SurfacePoints:
    """The covered pixels of a G-buffer as ray-casting input (P = number of covered pixels).

    index : (P,) int64 flat pixel index ``row * W + col``, increasing
    position : (P, 3) float64 interpolated world position
    origin : (P, 3) float64 ray origin, ``position + ray_offset * geometric normal`` (camera side)
    normal : (P, 3) float32 shading normal turned towards the camera (as the global pass)
    albedo : (P, 3) float32
    ray_offset : float, the epsilon used
    geometric : (P, 3) float64 unit geometric normal of the covering triangle, camera side (or None)
    """

    index: np.ndarray
    position: np.ndarray
    origin: np.ndarray
    normal: np.ndarray
    albedo: np.ndarray
    ray_offset: float
    geometric: np.ndarray = None


def below_surface(points, first, offsets, directions):
    """(R,) bool: whether each emitted ray leaves below its own triangle's plane (``g.w <= 0``).

    Pixel p of the batch (``offsets``, (m + 1,) int64, whose first pixel is ``first``) owns rays
    ``offsets[p] .. offsets[p + 1]``; such a direction is blocked by the surface itself
    (docs/truth.md), however the offset origin lets the ray pass over a nearby edge.
    """
    if points.geometric is None or len(directions) == 0:
        return np.zeros(len(directions), bool)
    owner = first + np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
    g = points.geometric[owner]
    d = directions.astype(np.float64)
    return ((g[:, 0] * d[:, 0] + g[:, 1] * d[:, 1]) + g[:, 2] * d[:, 2]) <= 0.0


def default_ray_offset(scene):
    """``RAY_OFFSET_FRACTION`` x the scene's bounding-box diagonal."""
    d = scene.bounds[1] - scene.bounds[0]
    return float(RAY_OFFSET_FRACTION * np.sqrt((d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]))


def surface_points(scene, gbuffer, camera, *, ray_offset=None):
    """Positions, ray origins and shading normals of the covered pixels (see the module docstring).

    Parameters
    ----------
    scene : Scene, the one ``gbuffer`` was rasterized from
    gbuffer : GBuffer from ``rasterize(scene, camera)``
    camera : Camera
    ray_offset : float > 0, optional; default :func:`default_ray_offset`

    Returns
    -------
    SurfacePoints
    """
    if ray_offset is None:
        ray_offset = default_ray_offset(scene)
    if not (np.isfinite(ray_offset) and ray_offset > 0):
        raise ParameterError(f"ray_offset must be a finite number > 0, got {ray_offset!r}")
    if gbuffer.depth.shape != camera.shape:
        raise ParameterError(f"G-buffer shape {gbuffer.depth.shape} does not match the camera's {camera.shape}")
    covered = gbuffer.covered
    index = np.flatnonzero(covered.ravel()).astype(np.int64)
    tri = gbuffer.triangle_id.ravel()[index]
    corners = np.asarray(scene.vertices, np.float64)[np.asarray(scene.faces)[tri]]  # (P, 3, 3)
    bary = gbuffer.barycentrics.reshape(-1, 2)[index].astype(np.float64)
    b1, b2 = bary[:, :1], bary[:, 1:]
    b0 = 1.0 - b1 - b2
    position = (b0 * corners[:, 0] + b1 * corners[:, 1]) + b2 * corners[:, 2]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    g = np.stack([e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1], e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
                  e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]], axis=1)
    length = np.sqrt((g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1]) + g[:, 2] * g[:, 2])
    faced = face_camera(gbuffer.normal, reconstruct_positions(gbuffer.depth, camera), camera.eye)
    normal = np.ascontiguousarray(faced.reshape(-1, 3)[index])
    g = np.where((length > 0)[:, None], g / np.where(length > 0, length, 1.0)[:, None], normal.astype(np.float64))
    to_eye = np.asarray(camera.eye, np.float64) - position
    flip = ((g[:, 0] * to_eye[:, 0] + g[:, 1] * to_eye[:, 1]) + g[:, 2] * to_eye[:, 2]) < 0
    g[flip] = -g[flip]
    origin = position + float(ray_offset) * g
    albedo = np.ascontiguousarray(gbuffer.albedo.reshape(-1, 3)[index])
    return SurfacePoints(index, position, np.ascontiguousarray(origin), normal, albedo, float(ray_offset),
                         np.ascontiguousarray(g))
