"""Reading the layers of any output by its path: a render or export directory, an EXR file, a
``.npy`` file, or a store entry (``STORE#KEY``, ``STORE#name=value,...``).

This is what ``hybridocc compare`` reads on both sides; the file names are the ones the
writers use (:mod:`hybridocc.formats.manifest`).
"""
import math
import os

import numpy as np

from ..errors import InputFileError
from ..io import check_input_file, read_exr, read_json
from .manifest import EXR_NAME, MANIFEST_NAME
from .store_location import parse_entry_reference

__all__ = ["load_layers", "read_npy"]


def load_layers(path):
    """Layers of a render output or export directory, an EXR file or a .npy file.

    Parameters
    ----------
    path : str or os.PathLike
        A directory holding ``buffers.exr`` (:data:`EXR_NAME`) (``hybridocc render`` / ``hybridocc export``
        output), an ``.exr`` file (:func:`hybridocc.io.read_exr`), a ``.npy`` file (one
        array, usable as any single layer), or a store entry ``STORE#KEY`` (a key or unique
        prefix) or ``STORE#name=value,...`` (:meth:`hybridocc.formats.store.Store.lookup`).

    Returns
    -------
    layers : dict of str to numpy.ndarray
        For a .npy file the single key is None.
    manifest : dict or None
        The directory's ``manifest.json`` (its ``settings``, ``camera``, ...), if there is one.
    """
    path = os.fspath(path)
    manifest = None
    if not os.path.exists(path):  # a store entry, STORE#KEY or STORE#name=value,... (docs/sweep.md)
        entry = parse_entry_reference(path)
        if entry is not None:
            store, key, query = entry
            path = os.fspath(store.lookup(key, **query).path)
    if os.path.isdir(path):
        exr = os.path.join(path, EXR_NAME)
        if not os.path.isfile(exr):
            raise InputFileError(f"{path}: not a render output directory (no {EXR_NAME})")
        manifest_file = os.path.join(path, MANIFEST_NAME)
        if os.path.isfile(manifest_file):
            manifest = read_json(manifest_file)
            if not isinstance(manifest, dict):
                raise InputFileError(f"{manifest_file}: not a hybridocc manifest (a JSON object), got a JSON "
                                     f"{type(manifest).__name__}")
        return read_exr(exr), manifest
    if not os.path.exists(path):
        raise InputFileError(f"{path}: no such file or directory")
    check_input_file(path, "layers file")  # a FIFO would block the read forever, /dev/zero read forever
    if path.lower().endswith(".npy"):
        return {None: read_npy(path)}, None
    return read_exr(path), None


def read_npy(path):
    """The array of a ``.npy`` file (no pickles), after checking that its header is whole and
    announces exactly the data the file holds; else InputFileError naming the path.

    An empty file, a cut header or data, and a header that announces more (or less) data than
    follows are refused before anything is allocated: ``np.load`` would raise EOFError (not a
    ValueError) for the first and allocate the announced size for the last."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size == 0:
                raise InputFileError(f"{path}: cannot read as .npy (the file is empty)")
            version = np.lib.format.read_magic(f)
            if version in ((1, 0), (2, 0)):  # the versions with a public header reader (3.0: np.load checks)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(f)
                if dtype.hasobject:
                    raise InputFileError(f"{path}: cannot read as .npy (it holds Python objects, which are "
                                         "not read)")
                need = f.tell() + math.prod(shape) * dtype.itemsize
                if need != size:
                    raise InputFileError(f"{path}: cannot read as .npy (its header announces {shape} {dtype}, "
                                         f"{need} bytes in all, but the file has {size} bytes)")
            f.seek(0)
            return np.load(f, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        if isinstance(exc, InputFileError):
            raise
        raise InputFileError(f"{path}: cannot read as .npy ({exc})") from None
