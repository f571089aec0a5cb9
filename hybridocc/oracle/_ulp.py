"""ULP distances of :func:`hybridocc.oracle.compare.compare` (docs/oracle.md, "ULP distance").

The bit pattern of a float read as a signed integer is sign-magnitude; its key is the two's
complement value, so consecutive floats get consecutive keys across zero (-0.0 and +0.0 are
both 0) and the distance of two floats is the difference of their keys.
"""
import numpy as np

from ..errors import ParameterError

__all__ = ["FLOAT_SIGNED", "ordered_keys", "key_distance", "ulp_distance"]

#: the signed integer type of each float size the comparison reads (float16, 32, 64)
FLOAT_SIGNED = {2: np.int16, 4: np.int32, 8: np.int64}


def ordered_keys(values):
    """int64 keys of float16/32/64 values, ordered like the values, -0.0 and +0.0 both 0."""
    values = np.ascontiguousarray(values)
    bits = values.view(FLOAT_SIGNED[values.dtype.itemsize]).astype(np.int64)
    magnitude = bits & np.int64(2 ** (8 * values.dtype.itemsize - 1) - 1)
    return np.where(bits < 0, -magnitude, magnitude)


def key_distance(ka, kb):
    """|ka - kb| of int64 keys without overflow, as int64 (saturated at 2**63 - 1)."""
    ua, ub = ka.astype(np.uint64), kb.astype(np.uint64)  # two's complement wrap: differences stay exact
    distance = np.where(ka >= kb, ua - ub, ub - ua)
    return np.minimum(distance, np.uint64(2**63 - 1)).astype(np.int64)


def ulp_distance(image_true, image_test):
    """Elementwise ULP distance of two float arrays of the same dtype (float16, 32 or 64).

    Returns
    -------
    numpy.ndarray of int64, same shape
        -0.0 and +0.0 are 0 apart, Inf is 1 above the largest finite value; float64
        distances saturate at 2**63 - 1.  Elements where either value is NaN get -1.
    """
    a, b = np.asarray(image_true), np.asarray(image_test)
    if a.dtype != b.dtype or a.dtype.kind != "f" or a.dtype.itemsize not in FLOAT_SIGNED:
        raise ParameterError(f"ulp_distance needs two float16/32/64 arrays of one dtype, got {a.dtype} and {b.dtype}")
    if a.shape != b.shape:
        raise ParameterError(f"ulp_distance: shapes {a.shape} and {b.shape} differ")
    distance = key_distance(ordered_keys(a), ordered_keys(b))
    return np.where(np.isnan(a) | np.isnan(b), -1, distance)
