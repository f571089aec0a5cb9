"""Radiance RGBE (``.hdr``, ``.pic``) and Portable Float Map (``.pfm``) images, read with OpenCV.

Decoding is OpenCV's (``opencv-python-headless``, ``cv2.imread`` with ``IMREAD_UNCHANGED``):
it reads both formats, flat and run-length-encoded RGBE scanlines, colour (``PF``) and grey
(``Pf``) PFM of either byte order, and returns the rows top first (it flips PFM's bottom-up
rows).  This module only sniffs the file's first bytes, so that a file that is neither gets a
message naming what was expected, and turns OpenCV's BGR into RGB.

* RGBE: a texel (r, g, b, e) with e > 0 decodes to ``(r, g, b) * 2^(e - 136)`` (OpenCV's rule;
  Radiance's own library adds 0.5 to each mantissa), e = 0 is black.  Encoding rounds each
  channel down to a multiple of ``2^(E - 8)``, where ``2^E`` is the smallest power of two
  above the texel's largest channel, so a channel's quantisation error is below
  ``2^(E - 8) <= max(r, g, b) / 128``.
* PFM: float32 values, exact; a grey map is copied into R, G and B.

Before OpenCV decodes anything, :func:`read_hdr_size` reads the image size from the header
(RGBE: the resolution line after the blank line, ``-Y H +X W``; PFM: the second and third
tokens), and a size beyond :data:`MAX_HDR_SIDE` per side or :data:`MAX_HDR_PIXELS` in all (a
16384 x 8192 lat-long probe, the largest a probe may be, as for EXR) is refused: a few bytes
of header could otherwise ask for gigabytes.  A PFM whose file is shorter than its header's
size needs is refused as truncated.
"""
import os
import re

import numpy as np

from ..errors import InputFileError

__all__ = ["HDR_SUFFIXES", "MAX_HDR_SIDE", "MAX_HDR_PIXELS", "sniff_image_kind", "read_hdr_size", "read_hdr_rgb"]

#: file name suffixes of the formats :func:`read_hdr_rgb` reads
HDR_SUFFIXES = (".hdr", ".pic", ".pfm")
#: largest side read: a probe's largest (model.probe.MAX_PROBE_SIDE)
MAX_HDR_SIDE = 16384
#: largest pixel count read: a 16384 x 8192 lat-long probe (io.exr.MAX_EXR_PIXELS)
MAX_HDR_PIXELS = 16384 * 8192
_HEADER_BYTES = 1 << 16  # a Radiance header longer than this is not one
_RGBE_RESOLUTION = re.compile(rb"([-+])([XY]) +(\d+) +([-+])([XY]) +(\d+)")

_EXR_MAGIC = b"\x76\x2f\x31\x01"


def _cv2():
    try:
        import cv2  # imported lazily: only .hdr / .pfm probes need it
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise InputFileError("reading .hdr / .pfm probes needs opencv-python-headless "
                             "(pip install opencv-python-headless)") from exc
    # silent: a bad file is reported by our one-line error, not by OpenCV's log.  opencv 5 has
    # cv2.utils.logging (and no cv2.setLogLevel); 4.x has only cv2.setLogLevel (0 = silent)
    logging = getattr(cv2.utils, "logging", None)
    if logging is not None:
        logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    else:
        cv2.setLogLevel(0)
    return cv2


def sniff_image_kind(path):
    """``"exr"``, ``"rgbe"``, ``"pfm"`` or None, from the first bytes of the file at ``path``.

    Radiance files start with ``#?`` (``#?RADIANCE``, ``#?RGBE``), PFM with ``PF`` or ``Pf``
    and a line break, OpenEXR with the bytes 76 2f 31 01.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise InputFileError(f"cannot read {os.fspath(path)!r}: {exc.strerror}") from None
    if head == _EXR_MAGIC:
        return "exr"
    if head[:2] == b"#?":
        return "rgbe"
    if head[:2] in (b"PF", b"Pf") and head[2:3] in (b"\n", b"\r", b" "):
        return "pfm"
    return None


def read_hdr_size(path, kind):
    """``(width, height)`` of a Radiance RGBE (``kind`` "rgbe") or PFM ("pfm") file from its
    header alone; InputFileError for a header that does not give one, a size beyond
    MAX_HDR_SIDE / MAX_HDR_PIXELS, or a PFM shorter than its size needs."""
    name = "Radiance RGBE" if kind == "rgbe" else "PFM"
    with open(path, "rb") as f:
        head = f.read(_HEADER_BYTES)
    if kind == "rgbe":
        end = head.find(b"\n\n")  # the header ends with a blank line; the resolution line follows
        match = _RGBE_RESOLUTION.match(head, end + 2) if end >= 0 else None
        if match is None or match.group(2) == match.group(5):
            raise InputFileError(f"{path!r}: bad or truncated {name} file (no resolution line such as '-Y 512 +X 1024' "
                                 "after the header)")
        sizes = {match.group(2): int(match.group(3)), match.group(5): int(match.group(6))}
        width, height = sizes[b"X"], sizes[b"Y"]
    else:
        tokens = head[:256].split()
        try:
            width, height = int(tokens[1]), int(tokens[2])
            float(tokens[3])
        except (IndexError, ValueError):
            raise InputFileError(f"{path!r}: bad or truncated {name} file (its header gives no width, height and "
                                 "scale)") from None
    if not (1 <= width <= MAX_HDR_SIDE and 1 <= height <= MAX_HDR_SIDE) or width * height > MAX_HDR_PIXELS:
        raise InputFileError(f"{path!r}: {name} header says {width} x {height} pixels, beyond the {MAX_HDR_SIDE} per "
                             f"side / {MAX_HDR_PIXELS} pixels a probe may have (corrupt, or too large); "
                             "refused before decoding")
    if kind == "pfm":
        need = width * height * (3 if head[:2] == b"PF" else 1) * 4
        if os.path.getsize(path) < need:
            raise InputFileError(f"{path!r}: bad or truncated PFM file (its header says {width} x {height}, "
                                 f"{need} bytes of pixels, but the file holds {os.path.getsize(path)} bytes)")
    return width, height


def read_hdr_rgb(path):
    """The linear RGB pixels of a Radiance RGBE or PFM file, (H, W, 3) float32, row 0 at the top.

    Raises
    ------
    InputFileError
        Missing file, neither format, a header or body OpenCV cannot decode.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputFileError(f"image file not found: {path!r}")
    kind = sniff_image_kind(path)
    if kind not in ("rgbe", "pfm"):
        raise InputFileError(f"{path!r} is not a Radiance RGBE (.hdr, .pic: starts with '#?') or PFM "
                             "(starts with 'PF' / 'Pf') file")
    read_hdr_size(path, kind)  # refuses a huge or corrupt size before anything is decoded
    cv2 = _cv2()
    try:
        image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    name = "Radiance RGBE" if kind == "rgbe" else "PFM"
    if image is None or image.dtype != np.float32 or image.ndim not in (2, 3):
        raise InputFileError(f"{path!r}: bad or truncated {name} file (header or pixels cannot be decoded)")
    if image.ndim == 2:
        return np.ascontiguousarray(np.repeat(image[:, :, None], 3, axis=2))
    if image.shape[2] != 3:
        raise InputFileError(f"{path!r}: {name} file has {image.shape[2]} channels, expected 1 or 3")
    return np.ascontiguousarray(image[:, :, ::-1])
