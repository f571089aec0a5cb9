"""Checks of a mesh file made before trimesh reads it, so that a broken file is refused with a
message naming its real problem (and without the memory a corrupt size field would ask for).

:func:`check_scene_file` looks at what trimesh's own errors would hide:

* an empty file;
* OBJ: binary data (NUL bytes or bytes that are not UTF-8 text); a face index 0 (OBJ counts
  from 1), or one beyond the file's vertices, named with its line;
* PLY: no ``ply`` magic line, or a header whose element counts need more bytes than the file
  holds;
* GLB: no ``glTF`` magic, or a length field that disagrees with the file's size.

Other formats go to trimesh unchecked.  Every refusal is an
:class:`~hybridocc.errors.InputFileError` naming the path.
"""
import os
import re
import struct

from ..errors import InputFileError

__all__ = ["check_scene_file"]

_PLY_ELEMENT = re.compile(rb"element\s+(\S+)\s+(\S+)")
_PLY_SIZES = {b"char": 1, b"uchar": 1, b"int8": 1, b"uint8": 1, b"short": 2, b"ushort": 2, b"int16": 2,
              b"uint16": 2, b"int": 4, b"uint": 4, b"int32": 4, b"uint32": 4, b"float": 4, b"float32": 4,
              b"double": 8, b"float64": 8}


def check_scene_file(path):
    """Refuse a mesh file whose problem trimesh would misreport (see the module docstring)."""
    path = os.fspath(path)
    size = os.path.getsize(path)
    if size == 0:
        raise InputFileError(f"scene file {path} is empty")
    suffix = os.path.splitext(path)[1].lower()
    check = {".obj": _check_obj, ".ply": _check_ply, ".glb": _check_glb}.get(suffix)
    if check is not None:
        with open(path, "rb") as handle:
            check(path, handle, size)


def _check_obj(path, handle, size):
    data = handle.read()
    if b"\0" in data:
        raise InputFileError(f"scene file {path} is not an OBJ text file (it holds binary data)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"scene file {path} is not an OBJ text file (byte {exc.start} is not UTF-8 text)") from None
    vertices = 0
    faces = []
    for number, line in enumerate(text.splitlines(), 1):
        head = line[:2]
        if head == "v " or head == "v\t":
            vertices += 1
        elif head == "f " or head == "f\t":
            faces.append((number, line, vertices))
    for number, line, seen in faces:
        for token in line.split()[1:]:
            field = token.split("/")[0]
            try:
                index = int(field)
            except ValueError:
                raise InputFileError(f"scene file {path}, line {number}: face index {field!r} is not an integer") from None
            if index == 0:
                raise InputFileError(f"scene file {path}, line {number}: face index 0 (OBJ vertex indices start at 1)")
            if index > vertices or -index > seen:
                raise InputFileError(f"scene file {path}, line {number}: face index {index} is outside the "
                                     f"{vertices if index > 0 else seen} vertices defined")


def _check_ply(path, handle, size):
    head = handle.read(min(size, 1 << 16))
    if not (head.startswith(b"ply\n") or head.startswith(b"ply\r\n")):
        raise InputFileError(f"scene file {path} is not a PLY file (it does not start with a 'ply' line)")
    end = head.find(b"end_header")
    if end < 0:
        raise InputFileError(f"scene file {path}: PLY header has no end_header line in its first 64 KiB")
    header = head[:end]
    ascii_format = b"format ascii" in header
    need = 0
    element_bytes = None
    for line in header.splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] == b"element" and len(words) >= 3:
            if element_bytes is not None:
                need += element_bytes
            try:
                count = int(words[2])
            except ValueError:
                raise InputFileError(f"scene file {path}: PLY element count {words[2]!r} is not an integer") from None
            if count < 0:
                raise InputFileError(f"scene file {path}: PLY element count {count} is negative")
            element_bytes, current = 0, count
        elif words[0] == b"property" and element_bytes is not None:
            if words[1] == b"list" and len(words) >= 3:  # at least the count of each list
                element_bytes += current * (2 if ascii_format else _PLY_SIZES.get(words[2], 1))
            else:
                element_bytes += current * (2 if ascii_format else _PLY_SIZES.get(words[1], 1))
    if element_bytes is not None:
        need += element_bytes
    if need > size:
        raise InputFileError(f"scene file {path}: PLY header announces at least {need} bytes of data but the file "
                             f"holds {size} (truncated or corrupt)")


def _check_glb(path, handle, size):
    head = handle.read(12)
    if len(head) < 12 or head[:4] != b"glTF":
        raise InputFileError(f"scene file {path} is not a binary glTF (GLB) file (no 'glTF' magic)")
    _, length = struct.unpack("<II", head[4:12])
    if length != size:
        raise InputFileError(f"scene file {path}: GLB header says {length} bytes but the file holds {size} "
                             "(truncated or corrupt)")
