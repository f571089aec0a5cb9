"""Supersampling (``--supersample K``; contract: docs/spec.md, "Supersampling").

A render with ``supersample = K`` runs every stage unchanged at K W x K H pixels through the
same frustum (:func:`supersample_camera`: the same eye, target, up, fov_y, near and far), so the
samples of output pixel (row, col) are the high-resolution pixels (K row + i, K col + j),
0 <= i, j < K, centred at (col + (j + 0.5) / K, row + (i + 0.5) / K) in output pixels.
:func:`reduce_buffers` then makes each output layer:

* float32 layers (``final``, ``global``, ``visibility``, ``ao``, ``ao_raw``, ``depth``,
  ``normal``, ``albedo``, ``position``, ``background``, ``uv``): the box filter -- the K^2
  samples summed in float64, i then j ascending, times 1 / K^2, rounded to float32 (kernel
  ``_supersample_kernels.box_reduce``).  Background samples count with the value their layer
  holds there (e.g. 0 for ``albedo``, 1 for ``depth``), so ``albedo`` at an edge is
  coverage-weighted, and ``normal`` is an average, not renormalised;
* ``triangle_id`` (int32): the sample (i, j) = (K // 2, K // 2) -- for odd K the one at the
  pixel centre, for even K the one right of and below it, at (+1/(2K), +1/(2K)).

K = 1 runs no code of this module: every bit is that of a render without the option.
"""
import numpy as np

from .._validate import check_int
from ..errors import ParameterError
from . import _supersample_kernels as K

#: the largest K accepted
MAX_SUPERSAMPLE = 16


def supersample_value(k):
    """Validate K: an integer in [1, MAX_SUPERSAMPLE]."""
    return check_int("supersample", k, 1, MAX_SUPERSAMPLE)


def supersample_camera(camera, k):
    """The camera of the K x K samples: ``camera`` at K times its width and height."""
    k = supersample_value(k)
    return camera if k == 1 else camera.with_size(k * camera.width, k * camera.height)


def box_filter(array, k):
    """The K x K box filter of one float32 layer (kH, kW) or (kH, kW, C) -> (H, W[, C]) float32."""
    k = supersample_value(k)
    a = np.ascontiguousarray(array, np.float32)
    if a.ndim not in (2, 3) or a.shape[0] % k or a.shape[1] % k:
        raise ParameterError(f"cannot box-filter an array of shape {a.shape} by {k}")
    src = a if a.ndim == 3 else a[..., None]
    out = np.zeros((a.shape[0] // k, a.shape[1] // k, src.shape[2]), np.float32)
    K.box_reduce(np.ascontiguousarray(src), k, out)
    return out if a.ndim == 3 else out[..., 0]


def reduce_buffers(buffers, k):
    """``{name: layer}`` at K W x K H -> the same names at W x H (see the module docstring)."""
    k = supersample_value(k)
    out = {}
    for name, layer in buffers.items():
        if layer.dtype == np.int32:
            out[name] = np.ascontiguousarray(layer[k // 2::k, k // 2::k])
        elif layer.dtype == np.float32:
            out[name] = box_filter(layer, k)
        else:
            raise ParameterError(f"layer {name!r} of dtype {layer.dtype} cannot be supersampled")
    return out
