"""One rule for every scalar parameter of a public entry point.

* **integers** (:func:`check_int`): a Python ``int`` or NumPy integer; bools and floats are
  refused, even integral ones (``2.0``), because an oracle never guesses what a value meant;
* **reals** (:func:`check_real`): an int, float or NumPy number that is finite; bools and strings
  are refused;
* **seeds** (:func:`check_seed`): integers in [0, 2**63 - 1];
* **choices** (:func:`check_choice`): one of a fixed set of strings;
* **flags** (:func:`check_bool`): True or False (a NumPy bool too), never 0 or 1;
* **names** (:func:`check_text`): a non-empty string.

Every refusal is a :class:`~hybridocc.errors.ParameterError` whose one-line message names the
parameter, the rule and the value given.  Each checker returns the value converted (``int`` or
``float``), so callers store the checked value, never the raw one.
"""
import math
import numbers
import os

import numpy as np

from .errors import ParameterError

__all__ = ["SEED_MAX", "MAX_IMAGE_SIDE", "check_vector", "check_path", "check_image_size", "check_int", "check_real",
           "check_seed", "check_choice", "check_bool", "check_text", "check_optional_int", "check_optional_real"]

#: largest seed: seeds are hashed as non-negative int64 words
SEED_MAX = 2**63 - 1
#: largest image side in pixels
MAX_IMAGE_SIDE = 16384


def _fmt(x):
    return str(x) if isinstance(x, (int, np.integer)) else f"{x:g}"


def _range_text(lo, hi, lo_open=False, hi_open=False):
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_fmt(hi)}"
    return ""


def _is_integer(value):
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_int(name, value, lo=None, hi=None):
    """``value`` as a Python int in [lo, hi] (either bound may be None), else ParameterError."""
    if not _is_integer(value) or (lo is not None and value < lo) or (hi is not None and value > hi):
        bounds = _range_text(lo, hi)
        raise ParameterError(f"{name} must be an integer{' ' + bounds if bounds else ''}, got {value!r}")
    return int(value)


def check_optional_int(name, value, lo=None, hi=None):
    """None, or :func:`check_int`."""
    return None if value is None else check_int(name, value, lo, hi)


def check_real(name, value, lo=None, hi=None, *, lo_open=False, hi_open=False):
    """``value`` as a finite Python float within the bounds (open where asked), else ParameterError."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    number = float(value) if ok else math.nan
    if ok and math.isfinite(number):
        ok = ((lo is None or (number > lo if lo_open else number >= lo))
              and (hi is None or (number < hi if hi_open else number <= hi)))
    else:
        ok = False
    if not ok:
        bounds = _range_text(lo, hi, lo_open, hi_open)
        raise ParameterError(f"{name} must be a finite number{' ' + bounds if bounds else ''}, got {value!r}")
    return number


def check_optional_real(name, value, lo=None, hi=None, *, lo_open=False, hi_open=False):
    """None, or :func:`check_real`."""
    return None if value is None else check_real(name, value, lo, hi, lo_open=lo_open, hi_open=hi_open)


def check_seed(value, name="seed"):
    """A seed: an integer in [0, 2**63 - 1]."""
    if not _is_integer(value) or not 0 <= value <= SEED_MAX:
        raise ParameterError(f"{name} must be an integer in [0, 2**63 - 1], got {value!r}")
    return int(value)


def check_choice(name, value, choices):
    """``value`` if it is one of ``choices`` (strings), else ParameterError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_bool(name, value):
    """``value`` as a Python bool (True, False or a NumPy bool; not 0 or 1), else ParameterError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_text(name, value):
    """``value`` if it is a non-empty str, else ParameterError."""
    if not isinstance(value, str) or not value:
        raise ParameterError(f"{name} must be a non-empty string, got {value!r}")
    return value


def check_path(name, value):
    """``value`` as a str path (a str or os.PathLike, not empty), else ParameterError."""
    if isinstance(value, (str, os.PathLike)):
        path = os.fspath(value)
        if isinstance(path, str) and path:
            return path
    raise ParameterError(f"{name} must be a file path (str or os.PathLike), got {type(value).__name__} {value!r}"[:200])


def check_vector(name, value, n=3):
    """``value`` as a tuple of ``n`` finite floats (a sequence or array of numbers), else ParameterError."""
    try:
        if isinstance(value, (str, bytes)):
            raise TypeError
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (n,) or not np.all(np.isfinite(array)) or np.asarray(value).dtype == bool:
        raise ParameterError(f"{name} must be {n} finite numbers, got {value!r}")
    return tuple(float(v) for v in array)


def float_array(values):
    """C-contiguous float32 or float64 array of ``values``: float32 stays float32 (no copy when
    already contiguous; kernels widen each element to float64, which is exact), anything else
    becomes float64."""
    a = np.asarray(values)
    return np.ascontiguousarray(a) if a.dtype == np.float32 else np.ascontiguousarray(a, np.float64)


def check_image_size(width, height):
    """Image ``width`` and ``height`` as ints in [1, MAX_IMAGE_SIDE]."""
    return check_int("width", width, 1, MAX_IMAGE_SIDE), check_int("height", height, 1, MAX_IMAGE_SIDE)
