"""Colour conventions shared by every layer: Rec. 709 luminance and the sRGB decoding curve.

:func:`luminance` defines the bits of the ``visibility`` layer (docs/spec.md, "Global part"),
of the light weights of the truth and of the preview's auto exposure, so it is written once:
``(R w_R + G w_G) + B w_B`` in float64 with ``w = (0.2126, 0.7152, 0.0722)``, summed left to
right.
"""
from functools import lru_cache

import numpy as np

from . import _setup_math as smath
from .errors import ParameterError

__all__ = ["LUMINANCE", "luminance", "srgb_to_linear", "srgb8_to_linear", "decode_srgb_codes"]

#: Rec. 709 / sRGB luminance weights (float64).
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def luminance(rgb):
    """Rec. 709 luminance of (..., 3) linear RGB: ``(R w_R + G w_G) + B w_B``.

    The weights are float64 NumPy scalars, so a float32 input is promoted and the result is
    float64 whatever the input precision; the sum runs left to right.
    """
    return (rgb[..., 0] * LUMINANCE[0] + rgb[..., 1] * LUMINANCE[1]) + rgb[..., 2] * LUMINANCE[2]


def srgb_to_linear(c):
    """Exact sRGB EOTF of values in [0, 1] (float64 in, float64 out), ``c / 12.92`` up to
    0.04045, else ``((c + 0.055) / 1.055)^2.4`` through libm's ``pow`` element by element
    (NumPy's SIMD power can differ in the last bit from one CPU to another)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, smath.power((c + 0.055) / 1.055, 2.4))


@lru_cache(maxsize=1)
def _srgb8_table():
    table = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)
    table.setflags(write=False)
    return table


def srgb8_to_linear(codes):
    """8-bit sRGB codes (uint8 array) to linear float32, ``f32(srgb_to_linear(code / 255))``:
    a 256-entry table, so a texture of any size costs 256 calls of libm's ``pow``."""
    codes = np.asarray(codes)
    if codes.dtype != np.uint8:
        raise ParameterError(f"srgb8_to_linear takes uint8 codes, got {codes.dtype}")
    return _srgb8_table()[codes]


def decode_srgb_codes(codes):
    """sRGB codes in [0, 255] (vertex colours, texture pixels) to linear float32: uint8 through
    :func:`srgb8_to_linear`'s table, any other dtype as ``f32(srgb_to_linear(code / 255))``."""
    codes = np.asarray(codes)
    if codes.dtype == np.uint8:
        return srgb8_to_linear(codes)
    return srgb_to_linear(codes.astype(np.float64) / 255.0).astype(np.float32)
