"""The probe seen behind the scene: the ``background`` layer (docs/spec.md, "Background").

For pixel (row, col) the camera ray through its centre has the view-space direction
``(x a t, y t, -1)`` with ``x = 2 (col + 0.5) / W - 1``, ``y = 1 - 2 (row + 0.5) / H``,
``a = W / H``, ``t = tan(fov_y / 2)``; it is turned into world space by the camera's rotation
(``view_to_world``, products summed left to right) and looked up in the probe
(:func:`~hybridocc.model.probe.lookup`: nearest texel, the probe's rotation applied).  Pixels
that see a triangle (``triangle_id >= 0``) get 0, so ``final + background`` is the picture with
the probe behind the scene; ``final`` itself keeps its bits.
"""
import numpy as np

from .. import _setup_math as smath
from ..errors import ParameterError
from .camera import Camera
from .probe import check_probe, lookup

__all__ = ["camera_ray_directions", "probe_background"]


def camera_ray_directions(camera):
    """World-space directions (not normalised) of the rays through the pixel centres, (H, W, 3) float64."""
    if not isinstance(camera, Camera):
        raise ParameterError(f"camera must be a hybridocc.Camera, got {type(camera).__name__}")
    h, w = camera.shape
    t = float(smath.tan(smath.radians(camera.fov_y) / 2.0))
    a = w / h
    x = (2.0 * (np.arange(w, dtype=np.float64) + 0.5) / w - 1.0) * (a * t)
    y = (1.0 - 2.0 * (np.arange(h, dtype=np.float64) + 0.5) / h) * t
    r = camera.view_to_world[:, :3]
    d = np.empty((h, w, 3), np.float64)
    for k in range(3):
        d[..., k] = (r[k, 0] * x[None, :] + r[k, 1] * y[:, None]) - r[k, 2]
    return d


def probe_background(probe, camera, triangle_id):
    """The ``background`` layer, (H, W, 3) float32: the probe along each pixel's camera ray where
    ``triangle_id < 0``, else 0."""
    check_probe(probe)
    ids = np.asarray(triangle_id)
    if ids.shape != camera.shape:
        raise ParameterError(f"triangle_id must have shape {camera.shape}, got {ids.shape}")
    out = np.zeros(camera.shape + (3,), np.float32)
    empty = ids < 0
    if empty.any():
        out[empty] = lookup(probe, camera_ray_directions(camera)[empty])
    return out
