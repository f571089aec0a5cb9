"""The depth layer in view depth, for :func:`hybridocc.oracle.compare.compare`.

NDC depth d (docs/spec.md: the Direct3D/Vulkan range, 0 at the near plane n, 1 at the far plane
f and for the background) is turned into view depth ``z = n f / (f - d (f - n))``
(:mod:`hybridocc.model.camera`), so that a relative threshold on z means the same thing at
every distance, where one in NDC grows with the square of the distance.  d is taken as at most 1
(z <= f), and a second channel says what the pixel is -- 0 scene, 1 background (d == 1),
2 beyond the far plane (d > 1) -- compared exactly, so background never matches scene (its ULP
keys are set so that no ULP tolerance matches two kinds).  A non-finite candidate is NaN in
both channels: it fails, and stays out of the figures.

The threshold is ``max_abs + max_rel z + NDC_STEPS dz``, with ``dz = 2**-24 z**2 (f - n) / (n f)``
the view-depth change of one NDC step of 2**-24 (the step of a 24-bit depth buffer, and the
float32 ULP of d in [0.5, 1)): a depth stored in NDC cannot resolve less, and at large f / n one
step is more than 1e-3 of z far from the camera (docs/oracle.md, "Comparing").
"""
import math

import numpy as np

from .._validate import check_real
from ..errors import ParameterError

__all__ = ["NDC_STEPS", "NDC_STEP", "check_near_far", "view_depth", "depth_test_arrays"]

#: the resolution term of the view-depth threshold, in NDC steps of :data:`NDC_STEP`
NDC_STEPS = 16
#: one NDC step: the ULP of a float32 d in [0.5, 1), and the step of a 24-bit depth buffer
NDC_STEP = 2.0**-24
#: ULP key of each pixel kind: 2**61 apart, so that no ULP tolerance matches two kinds
_KIND_KEY = 2**61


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


def depth_test_arrays(a3, b3, max_abs, max_rel, near, far, keys=None):
    """(fa, fb, threshold, keys) of the (H, W, 1) NDC reference and candidate: (H, W, 2) float64
    -- view depth and the exact pixel kind --, the threshold ``max_abs + max_rel z +
    NDC_STEPS dz`` and 0, and the ULP keys (H, W, 2) of the NDC values and of the kinds."""
    if a3.shape[2] != 1:
        raise ParameterError(f"depth compared in view depth must be (H, W) or (H, W, 1), got shape {a3.shape}")
    sides, kinds = [], []
    for image in (a3, b3):
        d = image.astype(np.float64)
        finite = np.isfinite(d)
        with np.errstate(invalid="ignore"):
            kind = np.where(d > 1.0, 2.0, np.where(d == 1.0, 1.0, 0.0))
        kinds.append(kind)
        sides.append(np.where(finite, np.concatenate([view_depth(d, near, far), kind], axis=2), np.nan))
    fa, fb = sides
    z = np.abs(fa[..., :1])
    resolution = NDC_STEPS * NDC_STEP * z * z * (far - near) / (near * far)
    threshold = np.concatenate([max_abs + max_rel * z + resolution, np.zeros_like(z)], axis=2)
    if keys is not None:
        keys = tuple(np.concatenate([k, (kind * _KIND_KEY).astype(np.int64)], axis=2) for k, kind in zip(keys, kinds))
    return fa, fb, threshold, keys
