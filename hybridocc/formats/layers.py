"""Reading the layers of any output by its path: a render or export directory, an EXR file, a
``.npy`` file, or a store entry (``STORE#KEY``, ``STORE#name=value,...``).

This is what ``hybridocc compare`` reads on both sides; the file names are the ones the
writers use (:mod:`hybridocc.formats.manifest`).
"""
import os

import numpy as np

from ..errors import InputFileError
from ..io import read_exr, read_json
from .manifest import EXR_NAME, MANIFEST_NAME
from .store import parse_entry_reference

__all__ = ["load_layers"]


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
    settings : dict or None
        The ``settings`` of the directory's ``manifest.json``, if there is one.
    """
    path = os.fspath(path)
    settings = None
    if not os.path.exists(path):  # a store entry, STORE#KEY or STORE#name=value,... (docs/sweep.md)
        entry = parse_entry_reference(path)
        if entry is not None:
            store, key, query = entry
            path = os.fspath(store.lookup(key, **query).path)
    if os.path.isdir(path):
        exr = os.path.join(path, EXR_NAME)
        if not os.path.isfile(exr):
            raise InputFileError(f"{path}: not a render output directory (no {EXR_NAME})")
        manifest = os.path.join(path, MANIFEST_NAME)
        if os.path.isfile(manifest):
            settings = read_json(manifest).get("settings")
        return read_exr(exr), settings
    if not os.path.exists(path):
        raise InputFileError(f"{path}: no such file or directory")
    if path.lower().endswith(".npy"):
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputFileError(f"{path}: cannot read as .npy ({exc})") from None
        return {None: array}, None
    return read_exr(path), None
