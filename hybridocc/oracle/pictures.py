"""Pictures of a comparison: the heat map of a :class:`~hybridocc.oracle.compare.Comparison`
and the 8-bit preview of any layer, scaled like its reference.

These draw what a person looks at when a comparison fails (``hybridocc compare --diff``, the
images :func:`hybridocc.testing.assert_matches_reference` saves); they define no output bit of
a render.  The render's own ``final.png`` is :func:`hybridocc.formats.render.preview_image`.
"""
import numpy as np

from ..errors import ParameterError
from ..io import auto_exposure, encode_srgb8, tonemap_srgb

__all__ = ["heat_map", "layer_preview", "VIRIDIS", "TOLERATED_COLOUR", "FAILING_COLOUR", "NONFINITE_COLOUR"]

#: viridis at 0, 1/8, ..., 1 (sRGB, 8 bits), linearly interpolated in between
VIRIDIS = np.array([[68, 1, 84], [71, 44, 122], [59, 82, 139], [44, 113, 142], [33, 145, 140],
                    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], np.float64)
TOLERATED_COLOUR = (255, 160, 0)  # over the threshold, passed by the position tolerance
FAILING_COLOUR = (255, 0, 0)
NONFINITE_COLOUR = (255, 0, 255)


def _ramp(x):
    """viridis of x in [0, 1] (float64 array), uint8 (..., 3)."""
    t = np.clip(x, 0.0, 1.0) * (len(VIRIDIS) - 1)
    i = np.minimum(np.floor(t).astype(np.int64), len(VIRIDIS) - 2)
    f = (t - i)[..., None]
    return np.floor(VIRIDIS[i] * (1.0 - f) + VIRIDIS[i + 1] * f + 0.5).astype(np.uint8)


def heat_map(error_ratio, over_threshold, failing, nonfinite):
    """The comparison heat map (H, W, 3) uint8 sRGB from its (H, W) arrays.

    ``error_ratio`` (float64, the largest channel's ``|error| / threshold``) through viridis
    from 0 (dark blue, equal) to 1 (yellow, at the threshold); ``over_threshold & ~failing``
    (passed by the position tolerance) orange; ``failing`` red; ``nonfinite`` (NaN or Inf in
    the candidate) magenta.
    """
    image = _ramp(np.where(np.isfinite(error_ratio), error_ratio, 1.0))
    image[over_threshold & ~failing] = TOLERATED_COLOUR
    image[failing] = FAILING_COLOUR
    image[nonfinite] = NONFINITE_COLOUR
    return image


_UNIT_LAYERS = ("ao", "ao_raw", "visibility")
_COLOUR_LAYERS = ("albedo",)
_HDR_LAYERS = ("final", "global")


def layer_preview(image, *, reference=None, layer=None):
    """An 8-bit sRGB preview (H, W, 3) uint8 of a layer, scaled like its reference.

    ``final``/``global`` (and unknown 3-channel float layers): :func:`hybridocc.io.tonemap_srgb`
    with the reference's auto exposure, so result and reference previews are comparable;
    ``albedo``: sRGB-encoded; ``normal``: ``(n + 1) / 2``; ``ao``, ``ao_raw``, ``visibility``:
    the value as grey; anything else (depth, position, ids): the reference's [min, max]
    mapped to [0, 1] per channel.  NaN and Inf are drawn magenta.
    """
    x = np.asarray(image)
    if x.ndim not in (2, 3):
        raise ParameterError(f"layer_preview needs an (H, W) or (H, W, C) array, got shape {x.shape}")
    ref = np.asarray(reference if reference is not None else image)
    x3 = x.reshape(x.shape[0], x.shape[1], -1).astype(np.float64)
    r3 = ref.reshape(ref.shape[0], ref.shape[1], -1).astype(np.float64)
    bad = ~np.isfinite(x3).all(axis=2)
    x3 = np.where(np.isfinite(x3), x3, 0.0)
    r3 = np.where(np.isfinite(r3), r3, 0.0)
    channels = x3.shape[2]
    if channels == 3 and (layer in _HDR_LAYERS or (layer not in _COLOUR_LAYERS + ("normal", "position")
                                                    and x.dtype.kind == "f")):
        out = tonemap_srgb(x3, exposure=auto_exposure(r3))
    elif channels == 3 and layer in _COLOUR_LAYERS:
        out = encode_srgb8(x3)
    elif channels == 3 and layer == "normal":
        out = np.floor(np.clip((x3 + 1.0) * 0.5, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    else:
        if layer in _UNIT_LAYERS:
            y = x3
        else:
            lo, hi = r3.min(axis=(0, 1)), r3.max(axis=(0, 1))
            y = (x3 - lo) / np.where(hi > lo, hi - lo, 1.0)
        y = np.floor(np.clip(y, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        if channels == 1:
            out = np.repeat(y, 3, axis=2)
        elif channels == 2:
            out = np.concatenate([y, np.zeros(y.shape[:2] + (1,), np.uint8)], axis=2)
        else:
            out = y[..., :3]
    out = np.ascontiguousarray(out)
    out[bad] = NONFINITE_COLOUR
    return out
