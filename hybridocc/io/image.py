"""The preview: deterministic tone mapping, sRGB encoding and PNG files.

:func:`tonemap_srgb` maps linear RGB to sRGB uint8 deterministically: the curve uses only
IEEE-exact arithmetic (+, *, /) in float64 and the sRGB OETF is evaluated by comparison
against exactly computed code thresholds, so the output does not depend on the platform's
``pow``/``log`` (docs/output_format.md).
"""
import functools
import io
import math
from fractions import Fraction

import numpy as np
from PIL import Image

from .._validate import check_real
from ..colour import luminance
from ..errors import ParameterError
from .atomic import write_bytes_atomic

#: Auto exposure maps the median positive luminance to this value.
MIDDLE_GREY = 0.18
#: Linear value (after exposure) that the tone curve maps to 1.0 (display white).
WHITE_POINT = 4.0

_SRGB_LINEAR_LIMIT = 0.0031308


def srgb_oetf(linear):
    """The sRGB opto-electronic transfer function (IEC 61966-2-1), in float64.

    ``12.92 x`` for ``x <= 0.0031308``, ``1.055 x**(1/2.4) - 0.055`` above; input clipped to
    [0, 1] first.

    Parameters
    ----------
    linear : array_like of float, any shape

    Returns
    -------
    numpy.ndarray of float64, same shape, in [0, 1]
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= _SRGB_LINEAR_LIMIT, 12.92 * x,
                    1.055 * np.power(x, 1.0 / 2.4) - 0.055)


@functools.lru_cache(maxsize=1)
def _srgb8_thresholds():
    """float64 t[j-1], j = 1..255: code >= j exactly when x >= t[j-1].

    t_j is the smallest double not below the exact inverse OETF of s = (j - 1/2) / 255, so
    searching x among the t_j gives round-half-up of 255 * OETF(x) evaluated in exact
    arithmetic.  Decided in rationals: below the knee t >= s / 12.92; above it
    t >= r^2.4 with r = (s + 0.055) / 1.055, which for t >= 0 is t^5 >= r^12.  A float
    estimate is stepped to the smallest double that passes.
    """
    thresholds = np.empty(255, dtype=np.float64)
    knee = Fraction("12.92") * Fraction("0.0031308")
    for j in range(1, 256):
        s = Fraction(2 * j - 1, 510)
        if s <= knee:  # t >= s / 12.92
            power, bound = 1, s / Fraction("12.92")
            t = float(bound)
        else:  # t^5 >= r^12
            r = (s + Fraction("0.055")) / Fraction("1.055")
            power, bound = 5, r ** 12
            t = float(r) ** 2.4
        while Fraction(t) ** power < bound:
            t = math.nextafter(t, math.inf)
        while Fraction(math.nextafter(t, 0.0)) ** power >= bound:
            t = math.nextafter(t, 0.0)
        thresholds[j - 1] = t
    return thresholds


def encode_srgb8(linear):
    """Encode linear values in [0, 1] to 8-bit sRGB codes.

    ``code = floor(255 * srgb_oetf(x) + 1/2)`` (round half up) evaluated exactly: the OETF is
    never evaluated in floating point, x is compared against the 255 exact code thresholds.
    Values are clipped to [0, 1] first.

    Parameters
    ----------
    linear : numpy.ndarray of float, any shape, finite

    Returns
    -------
    numpy.ndarray of uint8, same shape
    """
    x = np.asarray(linear)
    if x.dtype.kind != "f":
        raise ParameterError(f"encode_srgb8 needs a float array, got dtype {x.dtype}")
    x = x.astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise ParameterError("encode_srgb8 input holds NaN or Inf values")
    return _encode_srgb8(np.clip(x, 0.0, 1.0))


def _encode_srgb8(y):
    """encode_srgb8 of a finite float64 array already clipped to [0, 1]."""
    return np.searchsorted(_srgb8_thresholds(), y, side="right").astype(np.uint8)


def _check_rgb(rgb, what):
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3:
        shape = getattr(rgb, "shape", None)
        raise ParameterError(f"{what} needs an (H, W, 3) array, got shape {shape}")
    if rgb.dtype.kind != "f":
        raise ParameterError(f"{what} needs a float array, got dtype {rgb.dtype}")
    x = rgb.astype(np.float64)
    if not np.isfinite(x).all():
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise ParameterError(f"{what}: image holds {bad} NaN or Inf values")
    return x


def auto_exposure(rgb):
    """The exposure :func:`tonemap_srgb` uses when none is given.

    ``exposure = 0.18 / m`` where m is the lower median (the element of rank
    ``(n - 1) // 2`` in ascending order) of the luminance ``0.2126 R + 0.7152 G + 0.0722 B``
    (float64) over the n pixels with positive luminance; 1.0 when there are none.  A median is
    an exact order statistic: robust to fireflies and to black background, and free of
    platform-dependent ``log``/``exp``.

    Parameters
    ----------
    rgb : numpy.ndarray, (H, W, 3), float, finite, linear

    Returns
    -------
    float
    """
    return _auto_exposure(_check_rgb(rgb, "auto_exposure"))


def _auto_exposure(x):
    y = luminance(x)
    positive = y[y > 0.0]
    if positive.size == 0:
        return 1.0
    k = (positive.size - 1) // 2
    return MIDDLE_GREY / float(np.partition(positive, k)[k])


def tonemap_srgb(rgb, *, exposure=None):
    """Deterministic 8-bit sRGB preview of a linear RGB image.

    Per channel, in float64: ``x = max(c, 0) * exposure``, then the extended Reinhard curve
    ``y = x (1 + x / W**2) / (1 + x)`` with white point ``W = 4`` (y(W) = 1), clipped to
    [0, 1], then :func:`encode_srgb8` (exact sRGB OETF, round half up).

    Parameters
    ----------
    rgb : numpy.ndarray, (H, W, 3), float32 (any float dtype), linear
        Must be finite: NaN or Inf raise ParameterError.  Negative values are clipped to 0.
    exposure : float, optional, keyword-only
        Positive finite scale; default :func:`auto_exposure` (median luminance -> 0.18).  An
        all-zero image gives a black preview.

    Returns
    -------
    numpy.ndarray, (H, W, 3), uint8
    """
    x = _check_rgb(rgb, "tonemap_srgb")
    if exposure is None:
        exposure = _auto_exposure(x)
    else:
        exposure = check_real("exposure (a scale)", exposure, 0.0, lo_open=True)
    with np.errstate(over="ignore", invalid="ignore"):
        np.maximum(x, 0.0, out=x)
        x *= float(exposure)
        y = x / (WHITE_POINT * WHITE_POINT)
        y += 1.0
        y *= x
        x += 1.0
        y /= x
    y[np.isnan(y)] = 1.0  # inf / inf only where exposure * c overflowed: white
    np.clip(y, 0.0, 1.0, out=y)
    return _encode_srgb8(y)


#: exposure (EV) of the default preview: 0, the radiance as it is (Mitsuba's film at its defaults)
DEFAULT_EXPOSURE_EV = 0.0


def exposure_scale(ev):
    """``2^ev`` in float64: exact (``math.ldexp``) for whole EV, ``2.0 ** ev`` (libm ``pow``)
    otherwise."""
    ev = float(ev)
    return math.ldexp(1.0, int(ev)) if ev == int(ev) else 2.0 ** ev


def preview_srgb(rgb, exposure=DEFAULT_EXPOSURE_EV):
    """The preview image: the one operator of ``final.png`` (docs/output_format.md, "PNG preview").

    ``exposure`` a number (EV, default 0): Mitsuba's film development -- per channel
    ``clip(max(c, 0) 2^EV, 0, 1)``, then :func:`encode_srgb8` (exact sRGB OETF, round half up);
    no tone curve, so what is brighter than 1 after exposure clips to white, as Mitsuba's sRGB
    output does at the same exposure.  ``exposure=None``: the automatic preview of output
    formats 1 to 3 (:func:`tonemap_srgb`: median luminance to 0.18, extended Reinhard, W = 4).

    Parameters
    ----------
    rgb : numpy.ndarray, (H, W, 3), float, finite, linear
    exposure : float or None; a finite EV in [-64, 64]

    Returns
    -------
    numpy.ndarray, (H, W, 3), uint8
    """
    if exposure is None:
        return tonemap_srgb(rgb)
    exposure = check_real("exposure (an EV, or None for auto)", exposure, -64.0, 64.0)
    x = _check_rgb(rgb, "preview_srgb")
    np.maximum(x, 0.0, out=x)
    x *= exposure_scale(exposure)
    np.clip(x, 0.0, 1.0, out=x)
    return _encode_srgb8(x)


def preview_description(exposure=DEFAULT_EXPOSURE_EV):
    """The manifest's ``preview`` block: operator and exposure."""
    if exposure is None:
        return {"operator": "auto-reinhard", "exposure_ev": None, "middle_grey": MIDDLE_GREY,
                "white_point": WHITE_POINT}
    return {"operator": "clamp-srgb", "exposure_ev": float(exposure)}


def write_png(path, image):
    """Write an 8-bit gray or RGB image as PNG (through Pillow), atomically.

    Parameters
    ----------
    path : str or os.PathLike
    image : numpy.ndarray, (H, W) or (H, W, 3), uint8
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or not (
            image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ParameterError(
            f"write_png needs a uint8 (H, W) or (H, W, 3) array, got "
            f"{getattr(image, 'dtype', type(image).__name__)} {getattr(image, 'shape', '')}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise ParameterError(f"write_png: empty image, shape {image.shape}")
    data = io.BytesIO()  # Pillow with its defaults: the bytes imageio's Pillow plugin writes
    Image.fromarray(np.ascontiguousarray(image)).save(data, format="PNG")
    write_bytes_atomic(path, data.getvalue())
