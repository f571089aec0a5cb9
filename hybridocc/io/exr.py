"""Multi-layer OpenEXR files, lossless and bit-exact (docs/output_format.md).

:func:`write_exr` stores every layer of a render in ONE single-part scanline OpenEXR file,
losslessly: float32 as EXR ``FLOAT`` (never ``HALF``), integer and boolean layers as EXR
``UINT``.  Channels follow the ``layer.channel`` convention that tev, Nuke and OpenEXR's own
layer API group into layers: a 3-channel layer ``name`` becomes ``name.R``, ``name.G``,
``name.B``; a 2-channel layer ``name.U``, ``name.V``; a 1-channel (H, W) layer ``name.Y``.
The header attribute ``hybridocc.layers`` (JSON) records each layer's name, dtype and channel
order, so that :func:`read_exr` returns the very arrays that were written, bit for bit (-0.0,
denormals and NaN payloads included).  int32 layers (e.g. ``triangle_id`` with background -1)
are stored as the same 32 bits read as uint32, so -1 is 0xFFFFFFFF in the file.  Every
missing, unwritable, corrupt or truncated file raises InputFileError naming the path.
"""
import contextlib
import json
import os
import re

import numpy as np

from ..errors import InputFileError, ParameterError
from .atomic import atomic_path

#: Channel suffixes of a layer, by its number of channels, in array order.
CHANNEL_SUFFIXES = {1: ("Y",), 2: ("U", "V"), 3: ("R", "G", "B")}

#: Header attribute holding the JSON layer manifest written by :func:`write_exr`.
LAYERS_ATTRIBUTE = "hybridocc.layers"

#: Accepted ``compression`` names; all lossless.
LOSSLESS_COMPRESSIONS = ("none", "rle", "zips", "zip", "piz")
_LOSSY_COMPRESSIONS = ("pxr24", "b44", "b44a", "dwaa", "dwab")

_LAYER_FORMAT_VERSION = 1
_LAYER_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_\-]{0,199}")
_EXR_MAGIC = b"\x76\x2f\x31\x01"
# Attributes with a fixed meaning and type in OpenEXR: never overwritten by metadata.
_RESERVED_ATTRIBUTES = frozenset({
    "channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
    "screenWindowCenter", "screenWindowWidth", "type", "tiles", "name", "view", "multiView",
    "chunkCount", "version", LAYERS_ATTRIBUTE,
})
# dtype name -> (largest value allowed in the uint32 channel, or None when all are)
_UINT_STORED = {"int32": None, "uint32": None, "uint16": 0xFFFF, "uint8": 0xFF, "bool": 1}


#: most threads OpenEXR's own pool compresses a file with (its default count, 0, means no pool)
EXR_MAX_THREADS = 8
_EXR_THREADS_SET = False  # whether _openexr has looked at the pool yet (once per process)


def _openexr():
    """The OpenEXR module, imported lazily (the rest of hybridocc does not need it).  On first
    use, once per process, its global thread pool is set to the usable CPUs (at most
    EXR_MAX_THREADS) if its count is 0 (the default, no pool; a caller's explicit 0 looks the
    same, so set 0 again after this to keep no pool): a render's EXR compresses 1.6x faster on
    two cores.  Scanline chunks are still written in order, so a file's bytes do not depend on
    the thread count (docs/output_format.md)."""
    import OpenEXR

    global _EXR_THREADS_SET
    if not _EXR_THREADS_SET:
        _EXR_THREADS_SET = True
        if OpenEXR.global_thread_count() == 0:
            cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
            OpenEXR.set_global_thread_count(min(cpus, EXR_MAX_THREADS))
    return OpenEXR


def _compression_enum(OpenEXR, compression):
    if compression in _LOSSY_COMPRESSIONS:
        raise ParameterError(
            f"EXR compression {compression!r} is lossy; use one of {LOSSLESS_COMPRESSIONS}")
    if compression not in LOSSLESS_COMPRESSIONS:
        raise ParameterError(
            f"unknown EXR compression {compression!r}; use one of {LOSSLESS_COMPRESSIONS}")
    return {
        "none": OpenEXR.NO_COMPRESSION, "rle": OpenEXR.RLE_COMPRESSION,
        "zips": OpenEXR.ZIPS_COMPRESSION, "zip": OpenEXR.ZIP_COMPRESSION,
        "piz": OpenEXR.PIZ_COMPRESSION,
    }[compression]


def _layer_channels(name, array):
    """Validate one layer; return (dtype name, suffixes, list of (H, W) arrays to store)."""
    if not isinstance(name, str) or not _LAYER_NAME.fullmatch(name):
        raise ParameterError(
            f"layer name must match [A-Za-z0-9_][A-Za-z0-9_-]* (at most 200 characters), "
            f"got {name!r}")
    if not isinstance(array, np.ndarray):
        raise ParameterError(f"layer {name!r} must be a numpy array, got {type(array).__name__}")
    if array.ndim == 2:
        planes = [array]
    elif array.ndim == 3 and array.shape[2] in (2, 3):
        planes = [array[:, :, c] for c in range(array.shape[2])]
    else:
        raise ParameterError(
            f"layer {name!r} must have shape (H, W) or (H, W, C) with C in {{2, 3}}, "
            f"got {array.shape}")
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise ParameterError(f"layer {name!r} is empty, shape {array.shape}")
    dtype = array.dtype.newbyteorder("=") if array.dtype.byteorder != "|" else array.dtype
    if dtype == np.float32:
        stored = [np.ascontiguousarray(p, dtype=np.float32) for p in planes]
    elif dtype.name in _UINT_STORED:
        if dtype == np.int32:
            stored = [np.ascontiguousarray(p, dtype=np.int32).view(np.uint32) for p in planes]
        else:
            stored = [np.ascontiguousarray(p, dtype=np.uint32) for p in planes]
    else:
        raise ParameterError(
            f"layer {name!r} has dtype {array.dtype}; EXR layers must be float32, int32, "
            f"uint32, uint16, uint8 or bool (convert explicitly)")
    return dtype.name, CHANNEL_SUFFIXES[len(planes)], stored


def _validate_metadata(metadata):
    if metadata is None:
        return {}
    if not isinstance(metadata, dict):
        raise ParameterError(
            f"EXR metadata must be a dict of str to str, got {type(metadata).__name__}")
    for key, value in metadata.items():
        if not isinstance(key, str) or not key or "\x00" in key or len(key) > 255:
            raise ParameterError(f"EXR metadata key must be a non-empty str of at most 255 "
                                 f"characters without NUL, got {key!r}")
        if key in _RESERVED_ATTRIBUTES:
            raise ParameterError(f"EXR metadata key {key!r} is a reserved header attribute")
        if not isinstance(value, str):
            raise ParameterError(
                f"EXR metadata value for {key!r} must be a str, got {type(value).__name__}")
    return dict(metadata)


def write_exr(path, layers, *, compression="zip", metadata=None):
    """Write all layers of a render into one lossless multi-channel scanline OpenEXR file.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; written atomically (temporary sibling, fsync, rename).  Its directory
        must exist.
    layers : dict of str to numpy.ndarray
        ``{name: array}``, at least one layer; all arrays share the same (H, W), H, W >= 1.
        Each array is (H, W) or (H, W, C) with C in {2, 3}, of dtype float32 (stored as EXR
        FLOAT), or int32, uint32, uint16, uint8, bool (stored as EXR UINT; int32 keeps its
        two's-complement bits, so -1 is stored as 0xFFFFFFFF).  Names match
        ``[A-Za-z0-9_][A-Za-z0-9_-]*`` (no dot).  Channels are named ``name.Y`` (1 channel),
        ``name.U``, ``name.V`` (2), ``name.R``, ``name.G``, ``name.B`` (3).
    compression : {"zip", "none", "rle", "zips", "piz"}, keyword-only
        Lossless EXR compression; lossy ones (pxr24, b44, b44a, dwaa, dwab) raise
        ParameterError.
    metadata : dict of str to str, optional, keyword-only
        Stored as string header attributes (read back with :func:`read_exr_metadata`).  The
        standard attribute names and ``hybridocc.layers`` are reserved.
    """
    _compression_enum(_openexr(), compression)  # refuse lossy compression before any work
    metadata = _validate_metadata(metadata)
    if not isinstance(layers, dict) or not layers:
        raise ParameterError("write_exr needs a non-empty dict of layers")
    channels, manifest, size = {}, [], None
    for name, array in layers.items():
        dtype_name, suffixes, stored = _layer_channels(name, array)
        if size is None:
            size = array.shape[:2]
        elif array.shape[:2] != size:
            raise ParameterError(
                f"layer {name!r} is {array.shape[0]}x{array.shape[1]} but the first layer is "
                f"{size[0]}x{size[1]}; all layers of one EXR must have the same size")
        for suffix, plane in zip(suffixes, stored):
            channels[f"{name}.{suffix}"] = plane
        manifest.append({"name": name, "dtype": dtype_name, "channels": list(suffixes)})
    header = dict(metadata)
    header[LAYERS_ATTRIBUTE] = json.dumps(
        {"version": _LAYER_FORMAT_VERSION, "layers": manifest}, sort_keys=True,
        separators=(",", ":"))
    write_exr_channels(path, channels, compression=compression, header=header)


def write_exr_channels(path, channels, *, compression="zip", header=None):
    """Write plain named channels, e.g. ``{"R": r, "G": g, "B": b}``, as one scanline EXR.

    The building block of :func:`write_exr`: atomic (temporary sibling, fsync, rename),
    lossless ``compression`` only.  Each channel is an (H, W) float16, float32 or uint32 array;
    contiguous copies are passed to OpenEXR, whose Python binding ignores strides.
    ``header`` holds extra attributes.
    """
    OpenEXR = _openexr()
    full_header = dict(header or {})
    full_header["compression"] = _compression_enum(OpenEXR, compression)
    full_header["type"] = OpenEXR.scanlineimage
    exr = OpenEXR.File(full_header, {name: np.ascontiguousarray(plane) for name, plane in channels.items()})
    with atomic_path(path) as tmp:
        exr.write(tmp)


def read_exr_channels(path):
    """The channels of any single-part scanline EXR as ``{name: (H, W) array}`` (half, float
    or uint32, as stored).  Missing, non-EXR, corrupt and truncated files raise InputFileError."""
    _, _, channels = _open_exr(path, header_only=False)
    return {name: np.asarray(channel.pixels) for name, channel in channels.items()}


def _open_exr(path, *, header_only):
    """Open an EXR for reading; InputFileError for every reason it cannot be read."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputFileError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise InputFileError(f"{path}: not a regular file")
    try:
        with open(path, "rb") as handle:
            magic = handle.read(4)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read ({exc.strerror})") from exc
    if magic != _EXR_MAGIC:
        raise InputFileError(f"{path}: not an OpenEXR file")
    OpenEXR = _openexr()
    try:
        with _quiet_stderr():  # the C library prints its own complaints; ours is the one line
            exr = OpenEXR.File(os.fsdecode(path), separate_channels=True, header_only=True)
            if len(exr.parts) == 0:
                raise InputFileError(f"{path}: corrupt or truncated OpenEXR file (no readable part)")
            if len(exr.parts) != 1:
                raise InputFileError(f"{path}: multi-part EXR files are not supported")
            header = exr.header()
            _check_data_window(path, header)
            channels = None
            if not header_only:
                exr = OpenEXR.File(os.fsdecode(path), separate_channels=True, header_only=False)
                if len(exr.parts) != 1:
                    raise InputFileError(f"{path}: corrupt or truncated OpenEXR file (no readable part)")
                header = exr.header()
                # On a truncated or corrupt file the constructor only prints a warning; the
                # error surfaces here.
                channels = exr.channels()
    except InputFileError:
        raise
    except Exception as exc:
        raise InputFileError(f"{path}: corrupt or truncated OpenEXR file ({exc})") from exc
    return OpenEXR, header, channels


#: largest EXR side read: twice the largest image or probe side (probes are 2:1)
MAX_EXR_SIDE = 32768
#: largest pixel count read (a 16384 x 8192 probe)
MAX_EXR_PIXELS = 16384 * 8192


def _check_data_window(path, header):
    """Refuse a data window no hybridocc file can have before anything is allocated for it."""
    try:
        (x0, y0), (x1, y1) = (tuple(int(v) for v in corner) for corner in header["dataWindow"])
    except (KeyError, TypeError, ValueError):
        raise InputFileError(f"{path}: corrupt OpenEXR header (no valid dataWindow)") from None
    width, height = x1 - x0 + 1, y1 - y0 + 1
    if not (1 <= width <= MAX_EXR_SIDE and 1 <= height <= MAX_EXR_SIDE) or width * height > MAX_EXR_PIXELS:
        raise InputFileError(f"{path}: OpenEXR data window {width} x {height} is corrupt or larger than "
                             f"{MAX_EXR_SIDE} per side / {MAX_EXR_PIXELS} pixels")


@contextlib.contextmanager
def _quiet_stderr():
    """Silence file descriptor 2 (C libraries' messages) for the block, where it can be done."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def read_exr_metadata(path):
    """String header attributes of an EXR file, without the layer manifest.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict of str to str
        Every string-valued attribute except ``hybridocc.layers`` -- for a file written by
        :func:`write_exr`, exactly its ``metadata``.
    """
    _, header, _ = _open_exr(path, header_only=True)
    return {k: v for k, v in header.items() if isinstance(v, str) and k != LAYERS_ATTRIBUTE}


def _pixels(path, OpenEXR, channel, want_type):
    if channel.xSampling != 1 or channel.ySampling != 1:
        raise InputFileError(f"{path}: channel {channel.name!r} is subsampled")
    if channel.type() != want_type:
        raise InputFileError(
            f"{path}: channel {channel.name!r} has pixel type {channel.type()}, "
            f"expected {want_type}")
    return np.ascontiguousarray(channel.pixels)


def _layer_from_manifest(path, OpenEXR, channels, entry):
    name, dtype_name, suffixes = entry["name"], entry["dtype"], entry["channels"]
    want = OpenEXR.FLOAT if dtype_name == "float32" else OpenEXR.UINT
    planes = []
    for suffix in suffixes:
        channel = channels.get(f"{name}.{suffix}")
        if channel is None:
            raise InputFileError(
                f"{path}: channel {name}.{suffix} listed in the manifest is missing")
        plane = _pixels(path, OpenEXR, channel, want)
        if dtype_name == "int32":
            plane = plane.view(np.int32)
        elif dtype_name != "float32" and dtype_name != "uint32":
            limit = _UINT_STORED[dtype_name]
            if plane.size and int(plane.max()) > limit:
                raise InputFileError(
                    f"{path}: channel {name}.{suffix} holds values above {limit} for a "
                    f"{dtype_name} layer")
            plane = plane.astype(dtype_name)
        planes.append(plane)
    return planes[0] if len(planes) == 1 else np.stack(planes, axis=-1)


def _parse_manifest(path, text):
    try:
        manifest = json.loads(text)
        entries = manifest["layers"]
        ok = manifest["version"] == _LAYER_FORMAT_VERSION and isinstance(entries, list)
        for entry in entries:
            ok = ok and isinstance(entry["name"], str) and (
                entry["dtype"] == "float32" or entry["dtype"] in _UINT_STORED) and (
                tuple(entry["channels"]) in CHANNEL_SUFFIXES.values())
    except (ValueError, TypeError, KeyError) as exc:
        raise InputFileError(f"{path}: malformed {LAYERS_ATTRIBUTE} attribute ({exc})") from exc
    if not ok:
        raise InputFileError(f"{path}: unsupported {LAYERS_ATTRIBUTE} attribute {text!r}")
    return entries


def read_exr(path):
    """Read an EXR written by :func:`write_exr` back into its layers.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict of str to numpy.ndarray
        ``{name: array}`` in the order written, each C-contiguous (H, W) or (H, W, C) with
        the dtype it was written with (float32, int32, uint32, uint16, uint8 or bool), bit
        for bit.  A file without the ``hybridocc.layers`` attribute (written by another tool)
        is read by convention: channels ``x.R/x.G/x.B``, ``x.U/x.V`` and ``x.Y`` form layer
        ``x``; every other channel is a (H, W) layer under its full name; FLOAT, HALF and
        UINT give float32, float16 and uint32.

    Raises
    ------
    InputFileError
        Missing file, not an OpenEXR file, truncated or corrupt file, or channels that do not
        match the manifest.
    """
    path = os.fspath(path)
    OpenEXR, header, channels = _open_exr(path, header_only=False)
    manifest_text = header.get(LAYERS_ATTRIBUTE)
    layers = {}
    if manifest_text is not None:
        used = set()
        for entry in _parse_manifest(path, manifest_text):
            layers[entry["name"]] = _layer_from_manifest(path, OpenEXR, channels, entry)
            used.update(f"{entry['name']}.{s}" for s in entry["channels"])
        extra = sorted(set(channels) - used)
        if extra:
            raise InputFileError(f"{path}: channels {extra} are not in the layer manifest")
        return layers
    groups = {}
    for channel_name in sorted(channels):
        prefix, dot, suffix = channel_name.rpartition(".")
        groups.setdefault(prefix if dot else None, {})[suffix] = channel_name
    for prefix, members in groups.items():
        suffixes = next((s for s in CHANNEL_SUFFIXES.values() if set(s) == set(members)), None)
        if prefix is not None and suffixes is not None and prefix not in layers:
            planes = [np.ascontiguousarray(channels[members[s]].pixels) for s in suffixes]
            layers[prefix] = planes[0] if len(planes) == 1 else np.stack(planes, axis=-1)
        else:
            for channel_name in members.values():
                layers[channel_name] = np.ascontiguousarray(channels[channel_name].pixels)
    return layers
