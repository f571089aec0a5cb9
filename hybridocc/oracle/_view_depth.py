"""The depth layer in view depth, for :func:`hybridocc.oracle.compare.compare`.

NDC depth d (docs/spec.md: the Direct3D/Vulkan range, 0 at the near plane n, 1 at the far plane
f and for the background) is turned into view depth ``z = n f / (f - d (f - n))``
(:mod:`hybridocc.model.camera`), so that a relative threshold on z means the same thing at
every distance, where one in NDC grows with the square of the distance.  d is taken as at most 1
(z <= f), and a second channel says what the pixel is -- 0 scene, 1 background (d == 1),
2 beyond the far plane (d > 1) -- compared exactly, so background never matches scene.
"""
import math

import numpy as np

from .._validate import check_real
from ..errors import ParameterError

__all__ = ["check_near_far", "view_depth", "depth_test_arrays"]


def check_near_far(near_far):
    """(near, far) floats with 0 < near < far < inf, else ParameterError."""
    try:
        near, far = near_far
    except (TypeError, ValueError):
        raise ParameterError(f"near_far must be a pair (near, far), got {near_far!r}") from None
    near = check_real("near_far's near", near, 0.0, lo_open=True)
    far = check_real("near_far's far", far, near, lo_open=True)
    if not (math.isfinite(near) and math.isfinite(far)):
        raise ParameterError(f"near_far must be finite, got ({near!r}, {far!r})")
    return near, far


def view_depth(depth, near, far):
    """View depth of NDC depth: ``n f / (f - min(d, 1) (f - n))``, float64, the shape of
    ``depth``; every d >= 1 gives f exactly, NaN stays NaN."""
    d = np.asarray(depth, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = near * far / (far - np.minimum(d, 1.0) * (far - near))
        return np.where(d >= 1.0, far, z)


def depth_test_arrays(a3, b3, max_abs, max_rel, near, far):
    """(fa, fb, threshold): (H, W, 2) float64 -- view depth and the exact pixel kind -- of the
    (H, W, 1) NDC reference and candidate, with the threshold ``max_abs + max_rel z`` and 0."""
    sides = []
    for image in (a3, b3):
        d = image.astype(np.float64)
        with np.errstate(invalid="ignore"):
            kind = np.where(d > 1.0, 2.0, np.where(d == 1.0, 1.0, 0.0))
        sides.append(np.concatenate([view_depth(d, near, far), kind], axis=2))
    fa, fb = sides
    threshold = np.concatenate([max_abs + max_rel * np.abs(fa[..., :1]), np.zeros_like(fa[..., :1])], axis=2)
    return fa, fb, threshold
