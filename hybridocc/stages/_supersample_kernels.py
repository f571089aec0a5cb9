"""Numba kernel of the supersampling box filter (contract: docs/spec.md, "Supersampling").

Private: call it through :mod:`hybridocc.stages.supersample`.  One output pixel per iteration,
its K x K samples summed in a fixed order, so the result does not depend on the thread count.
"""
from numba import prange

from .._jit import ngjit_parallel


@ngjit_parallel
def box_reduce(src, k, out):
    """``out[r, c, ch]`` = f32(sum of ``src[k r + i, k c + j, ch]`` in float64, i then j
    ascending (row-major), divided by k*k).  ``src`` (k H, k W, C) float32, ``out`` (H, W, C) float32."""
    h, w, channels = out.shape
    scale = 1.0 / (k * k)
    for r in prange(h):
        for c in range(w):
            for ch in range(channels):
                acc = 0.0
                for i in range(k):
                    for j in range(k):
                        acc += src[k * r + i, k * c + j, ch]
                out[r, c, ch] = acc * scale
