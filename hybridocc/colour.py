"""Colour conventions shared by every layer: Rec. 709 luminance and the sRGB decoding curve.

:func:`luminance` defines the bits of the ``visibility`` layer (docs/spec.md, "Global part"),
of the light weights of the truth and of the preview's auto exposure, so it is written once:
``(R w_R + G w_G) + B w_B`` in float64 with ``w = (0.2126, 0.7152, 0.0722)``, summed left to
right.
"""
import numpy as np

__all__ = ["LUMINANCE", "luminance", "srgb_to_linear"]

#: Rec. 709 / sRGB luminance weights (float64).
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def luminance(rgb):
    """Rec. 709 luminance of (..., 3) linear RGB: ``(R w_R + G w_G) + B w_B``.

    The weights are float64 NumPy scalars, so a float32 input is promoted and the result is
    float64 whatever the input precision; the sum runs left to right.
    """
    return (rgb[..., 0] * LUMINANCE[0] + rgb[..., 1] * LUMINANCE[1]) + rgb[..., 2] * LUMINANCE[2]


def srgb_to_linear(c):
    """Exact sRGB EOTF of values in [0, 1] (float64 in, float64 out)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
