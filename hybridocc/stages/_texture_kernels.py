"""Numba kernel of the base-colour texture lookup (contract: docs/spec.md, "Textures").

Private: call it through :mod:`hybridocc.stages.texture`.  One pixel per iteration, no
reduction across pixels, so the result does not depend on the thread count.
"""
import math

import numpy as np
from numba import prange

from .._jit import ngjit, ngjit_parallel

WRAP_REPEAT, WRAP_CLAMP, WRAP_MIRROR = 0, 1, 2


@ngjit
def _wrap(i, n, mode):
    if mode == WRAP_CLAMP:
        return min(max(i, 0), n - 1)
    if mode == WRAP_MIRROR:
        m = i % (2 * n)  # Python semantics: non-negative
        return m if m < n else 2 * n - 1 - m
    return i % n


@ngjit_parallel
def sample_bilinear(uv, image, wrap_s, wrap_t, out):
    """``out[p]`` = the bilinear sample of ``image`` (H, W, 3) float32 at ``uv[p]`` (P, 2) float32.

    x = u W - 0.5, y = (1 - v) H - 0.5 (float64; row 0 = the image's top row); texels
    floor(x) + {0, 1} and floor(y) + {0, 1}, wrapped per axis; weights (1 - fx, fx) x (1 - fy, fy);
    the four products summed in the order (x0, y0), (x1, y0), (x0, y1), (x1, y1).  ``out`` is
    (P, 3) float64.
    """
    h, w = image.shape[0], image.shape[1]
    for p in prange(uv.shape[0]):
        x = np.float64(uv[p, 0]) * w - 0.5
        y = (1.0 - np.float64(uv[p, 1])) * h - 0.5
        xf, yf = math.floor(x), math.floor(y)
        fx, fy = x - xf, y - yf
        i0, j0 = np.int64(xf), np.int64(yf)
        c0, c1 = _wrap(i0, w, wrap_s), _wrap(i0 + 1, w, wrap_s)
        r0, r1 = _wrap(j0, h, wrap_t), _wrap(j0 + 1, h, wrap_t)
        w00, w10 = (1.0 - fx) * (1.0 - fy), fx * (1.0 - fy)
        w01, w11 = (1.0 - fx) * fy, fx * fy
        for c in range(3):
            out[p, c] = (((w00 * np.float64(image[r0, c0, c]) + w10 * np.float64(image[r0, c1, c]))
                          + w01 * np.float64(image[r1, c0, c])) + w11 * np.float64(image[r1, c1, c]))
