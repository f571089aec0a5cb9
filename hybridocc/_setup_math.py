"""Transcendental functions that define output bits, evaluated by the C library's libm.

NumPy may evaluate float64 ``sin``/``cos``/``tan``/``arctan2``/``power`` with SIMD kernels
chosen by the CPU it runs on (e.g. AVX-512 variants), whose last bit can differ from the scalar
libm's.  The values that define output bits -- the projection matrix, the automatic framing,
the Fibonacci light directions, the probe's texel directions and solid angles, the default
probe, the background layer's probe lookup and the sRGB decoding table -- are computed here
instead, element by element, so they depend only on the platform's libm
(docs/reproducibility.md).  The render's per-pixel kernels use no transcendental at all.

Small arrays go through Python's ``math``; from LARGE elements on, a Numba loop (with
:mod:`hybridocc._jit`'s flags, like every kernel) calls the same libm functions (scalar calls:
no fastmath, and LLVM has no vector library to swap them for -- unless Intel's SVML is
installed, which Numba would use for such loops, so then Python's ``math`` serves every size).
Both give libm's bits: IEEE special cases as C defines them (``pow`` of a negative base NaN,
overflow inf), never a Python exception.
"""
import math

import numba
import numpy as np

from ._jit import ngjit

#: from this many elements on, the Numba loops (their one-time compile pays off)
LARGE = 4096


def _pow(x, y):
    """``math.pow`` with C's results where Python raises: zero to a negative power is an
    infinity, a negative base to a non-integer power NaN, an overflow an infinity (negative for
    a negative base and an odd integer power, as for zero)."""
    try:
        return math.pow(x, y)
    except (ValueError, OverflowError):
        if math.isnan(x) or math.isnan(y) or (x < 0 and y != math.floor(y)):
            return math.nan
        odd = math.isfinite(y) and y == math.floor(y) and math.fmod(y, 2.0) != 0.0
        return math.copysign(math.inf, x) if odd else math.inf


@ngjit
def _unary_loop(code, x, out):
    for i in range(out.size):
        v = x[i]
        out[i] = math.sin(v) if code == 0 else (math.cos(v) if code == 1 else math.tan(v))


@ngjit
def _binary_loop(code, y, x, out):
    for i in range(out.size):
        out[i] = math.atan2(y[i], x[i]) if code == 0 else math.pow(y[i], x[i])


def _finite_only(function):
    """``function`` with C's NaN for an infinite argument (where Python's ``math`` raises)."""
    return lambda v: function(v) if not math.isinf(v) else math.nan


_PYTHON = {("unary", 0): _finite_only(math.sin), ("unary", 1): _finite_only(math.cos),
           ("unary", 2): _finite_only(math.tan), ("binary", 0): math.atan2, ("binary", 1): _pow}


def _elementwise(kind, code, *arrays):
    arrays = np.broadcast_arrays(*(np.asarray(a, np.float64) for a in arrays))
    shape = arrays[0].shape
    if arrays[0].size >= LARGE and not numba.config.USING_SVML:
        flat = [np.ascontiguousarray(a).ravel() for a in arrays]
        out = np.empty(arrays[0].size, np.float64)
        (_unary_loop if kind == "unary" else _binary_loop)(code, *flat, out)
        return out.reshape(shape)
    function = _PYTHON[kind, code]
    flat = [a.ravel().tolist() for a in arrays]
    return np.array([function(*args) for args in zip(*flat)], np.float64).reshape(shape)


def sin(x):
    """Elementwise ``math.sin`` of a float64 array (or scalar)."""
    return _elementwise("unary", 0, x)


def cos(x):
    """Elementwise ``math.cos``."""
    return _elementwise("unary", 1, x)


def tan(x):
    """Elementwise ``math.tan``."""
    return _elementwise("unary", 2, x)


def arctan2(y, x):
    """Elementwise ``math.atan2(y, x)``."""
    return _elementwise("binary", 0, y, x)


def power(x, y):
    """Elementwise ``math.pow(x, y)`` (C's NaN and inf where Python raises)."""
    return _elementwise("binary", 1, x, y)


def radians(degrees):
    """Degrees to radians, ``x * (pi / 180)`` (one rounding, as math.radians)."""
    return np.asarray(degrees, np.float64) * (math.pi / 180.0)
