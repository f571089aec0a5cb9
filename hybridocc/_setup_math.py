"""Transcendental functions for set-up code, evaluated through Python's ``math`` (the C libm).

NumPy may evaluate float64 ``sin``/``cos``/``tan``/``arctan2`` with SIMD kernels chosen by
the CPU it runs on (e.g. AVX-512 variants), whose last bit can differ from the scalar libm's.
The values that define output bits -- the projection matrix, the automatic framing, the
Fibonacci light directions, the probe's texel directions and solid angles, the default probe --
are computed here instead, element by element, so they depend only on the platform's libm
(docs/reproducibility.md).  Per-pixel kernels use no transcendental function at all.
"""
import math

import numpy as np


def _elementwise(function, *arrays):
    arrays = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in arrays))
    flat = [a.ravel().tolist() for a in arrays]
    return np.array([function(*args) for args in zip(*flat)], np.float64).reshape(arrays[0].shape)


def sin(x):
    """Elementwise ``math.sin`` of a float64 array (or scalar)."""
    return _elementwise(math.sin, x)


def cos(x):
    """Elementwise ``math.cos``."""
    return _elementwise(math.cos, x)


def tan(x):
    """Elementwise ``math.tan``."""
    return _elementwise(math.tan, x)


def arctan2(y, x):
    """Elementwise ``math.atan2(y, x)``."""
    return _elementwise(math.atan2, y, x)


def power(x, y):
    """Elementwise ``math.pow(x, y)``."""
    return _elementwise(math.pow, x, y)


def radians(degrees):
    """Degrees to radians, ``x * (pi / 180)`` (one rounding, as math.radians)."""
    return np.asarray(degrees, np.float64) * (math.pi / 180.0)
