"""Digests of buffers and files, and strict JSON files.

:func:`buffer_digest` is the SHA-256 of an array's raw little-endian C-order bytes; dtype and
shape are recorded beside it by :func:`describe_buffer`.  JSON is written with sorted keys,
atomically, and NaN/Inf are refused.
"""
import hashlib
import json
import os

import numpy as np

from ..errors import InputFileError, ParameterError
from .atomic import write_bytes_atomic


def _little_endian(array, what):
    if not isinstance(array, np.ndarray):
        raise ParameterError(f"{what} needs a numpy array, got {type(array).__name__}")
    if array.dtype.kind not in "biufc":
        raise ParameterError(f"{what} needs a numeric or bool array, got dtype {array.dtype}")
    return np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))


def buffer_digest(array):
    """SHA-256 (lowercase hex, no prefix) of an array's raw bytes, little-endian, C order.

    The dtype and shape are not part of the digest (an int32 and a float32 array with the
    same bits have the same digest); :func:`describe_buffer` records them beside it.  Bits
    count, not values: -0.0 and 0.0, or two NaN payloads, give different digests.

    Parameters
    ----------
    array : numpy.ndarray of bool, integer, float or complex dtype, any shape and layout

    Returns
    -------
    str, 64 hex digits
    """
    data = _little_endian(array, "buffer_digest").reshape(-1).view(np.uint8)
    return hashlib.sha256(data).hexdigest()


def describe_buffer(array):
    """Manifest entry of a buffer: ``{"sha256": str, "dtype": str, "shape": list of int}``.

    ``dtype`` is the numpy name without byte order (``"float32"``, ``"int32"``, ``"bool"``,
    ...); ``sha256`` is :func:`buffer_digest`.
    """
    return {
        "sha256": buffer_digest(array),
        "dtype": array.dtype.name,
        "shape": [int(n) for n in array.shape],
    }


def json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"object of type {type(value).__name__} is not JSON serializable")


def write_json(path, obj, *, exclusive=False):
    """Write ``obj`` as UTF-8 JSON: sorted keys, indent 2, trailing newline, atomically.

    NumPy scalars and arrays are converted to Python numbers and lists.  NaN and Inf are
    refused (strict JSON).  Returns whether the file at ``path`` is this call's: always, unless
    ``exclusive``, which leaves a file already at ``path`` as it was (and returns False), so
    that of writers racing to create it exactly one succeeds.

    Parameters
    ----------
    path : str or os.PathLike
    obj : JSON-serialisable object
    exclusive : bool
    """
    try:
        text = json.dumps(obj, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False,
                          default=json_default)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"cannot write {os.fspath(path)} as JSON: {exc}") from exc
    return write_bytes_atomic(path, (text + "\n").encode("utf-8"), exclusive=exclusive)


def _refuse_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def read_json(path):
    """Read a UTF-8 JSON file; InputFileError naming the path if missing or invalid."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read ({exc.strerror})") from exc
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except ValueError as exc:  # includes JSONDecodeError and UnicodeDecodeError
        raise InputFileError(f"{path}: invalid JSON ({exc})") from exc


def file_digest(path):
    """SHA-256 (lowercase hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
