"""Checks of a mesh file made before trimesh reads it, so that a broken file is refused with a
message naming its real problem (and without the memory a corrupt size field would ask for).

:func:`check_scene_file` looks at what trimesh's own errors would hide:

* an empty file;
* OBJ: binary data (NUL bytes or bytes that are not UTF-8 text); a face index 0 (OBJ counts
  from 1), or one beyond the file's vertices, named with its line;
* PLY: no ``ply`` magic line, or a header whose element counts need more bytes than the file
  holds;
* GLB: no ``glTF`` magic, or a length field that disagrees with the file's size;
* glTF and GLB: a JSON document whose structure is not glTF 2.0's where trimesh or hybridocc
  read it (:func:`check_gltf_document`): an object or an array where the other is due, an
  index that is not an integer or points past its array, a node matrix without 16 numbers, an
  accessor or buffer view larger than what holds it -- named with its JSON path
  (``materials[0].pbrMetallicRoughness.baseColorTexture``) instead of the Python message
  trimesh would raise ("'str' object has no attribute 'copy'").

Other formats go to trimesh unchecked.  Every refusal is an
:class:`~hybridocc.errors.InputFileError` naming the path.
"""
import json
import numbers
import os
import re
import struct

from ..errors import InputFileError

__all__ = ["check_scene_file", "gltf_document", "check_gltf_document"]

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
    if suffix in (".gltf", ".glb"):
        check_gltf_document(path, *gltf_document(path))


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


# --------------------------------------------------------------------------- glTF structure

_GLB_JSON, _GLB_BIN = 0x4E4F534A, 0x004E4942  # the chunk types "JSON" and "BIN\0"


def gltf_document(path):
    """``(document, binary chunk or None)`` of a .gltf or .glb file: the parsed JSON object and,
    for a GLB, the bytes of its BIN chunk.  A GLB whose first chunk is not JSON, or JSON that
    does not parse, is an InputFileError."""
    with open(path, "rb") as handle:
        data = handle.read()
    binary = None
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise InputFileError(f"cannot read scene file {path}: the GLB file ends inside its header")
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != _GLB_JSON:
            raise InputFileError(f"cannot read scene file {path}: the first GLB chunk is not JSON")
        rest = data[20 + length:]
        if 20 + length > len(data):
            raise InputFileError(f"cannot read scene file {path}: the GLB JSON chunk of {length} bytes runs past the "
                                 f"end of the file (truncated or corrupt)")
        if len(rest) >= 8:  # the BIN chunk (trimesh reads every chunk in turn: each must fit)
            size, kind = struct.unpack_from("<II", rest, 0)
            if 8 + size > len(rest):
                raise InputFileError(f"cannot read scene file {path}: a GLB chunk of {size} bytes runs past the end "
                                     f"of the file (truncated or corrupt)")
            binary = rest[8:8 + size] if kind == _GLB_BIN else None
        data = data[20:20 + length]
    try:
        return json.loads(data.decode("utf-8")), binary
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputFileError(f"cannot read scene file {path}: not valid glTF JSON ({exc})") from None


#: bytes of one accessor component and components of one element, by glTF's codes
_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_ELEMENT_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_TEXTURE_INFOS = ("normalTexture", "occlusionTexture", "emissiveTexture")
_ARRAYS = ("accessors", "animations", "bufferViews", "buffers", "cameras", "images", "materials", "meshes",
           "nodes", "samplers", "scenes", "skins", "textures")


class _Document:
    """The JSON of one glTF file and the checks of its parts; every refusal names the JSON path."""

    def __init__(self, path, doc):
        self.path, self.doc = path, doc

    def fail(self, where, what, value):
        shown = json.dumps(value)
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        raise InputFileError(f"scene file {self.path}: glTF {where} must be {what}, got {shown}")

    def get(self, parent, key, where, kind, default=None):
        """``parent[key]`` checked to be of ``kind`` ("object", "array", "string", "integer",
        "number", "boolean"), or ``default`` when absent."""
        if key not in parent:
            return default
        value, here = parent[key], f"{where}.{key}" if where else key
        ok = {"object": lambda v: isinstance(v, dict), "array": lambda v: isinstance(v, list),
              "string": lambda v: isinstance(v, str), "boolean": lambda v: isinstance(v, bool),
              "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
              "number": lambda v: isinstance(v, numbers.Real) and not isinstance(v, bool)}[kind]
        if not ok(value):
            self.fail(here, f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}", value)
        return value

    def index(self, parent, key, where, target):
        """``parent[key]``, an index into the top-level array ``target``, or None when absent."""
        value = self.get(parent, key, where, "integer")
        if value is not None:
            self.in_range(value, f"{where}.{key}" if where else key, target)
        return value

    def in_range(self, value, where, target):
        """``value`` (at ``where``) is an integer index into the top-level array ``target``."""
        size = len(self.doc.get(target, []))
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < size:
            self.fail(where, f"an index into {target} (0..{size - 1})" if size else f"an index, but {target} is empty",
                      value)

    def numbers(self, parent, key, where, count):
        value = self.get(parent, key, where, "array")
        if value is not None and (len(value) != count or not all(
                isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value)):
            self.fail(f"{where}.{key}", f"an array of {count} numbers", value)
        return value

    def texture_info(self, parent, key, where):
        info = self.get(parent, key, where, "object")
        if info is not None:
            here = f"{where}.{key}"
            self.index(info, "index", here, "textures")
            texcoord = self.get(info, "texCoord", here, "integer", 0)
            if texcoord < 0:
                self.fail(f"{here}.texCoord", "a non-negative integer", texcoord)
            self.get(info, "extensions", here, "object")

    def size(self, parent, key, where, minimum):
        value = self.get(parent, key, where, "integer")
        if value is not None and value < minimum:
            self.fail(f"{where}.{key}", f"an integer >= {minimum}", value)
        return value


def check_gltf_document(path, doc, binary=None):
    """Refuse a glTF document whose structure trimesh would fail on with a Python message, or
    read wrongly: every part trimesh or :mod:`~hybridocc.model.texture_files` reads is checked
    for its JSON type, its indices for their range, accessors and buffer views for fitting in
    what holds them.  ``binary``: a GLB's BIN chunk (the size of a buffer without a uri)."""
    if not isinstance(doc, dict):
        raise InputFileError(f"scene file {path}: a glTF document must be a JSON object, got "
                             f"{type(doc).__name__}")
    d = _Document(path, doc)
    for name in _ARRAYS:
        for i, item in enumerate(d.get(doc, name, "", "array", [])):
            if not isinstance(item, dict):
                d.fail(f"{name}[{i}]", "an object", item)
    for name in ("extensionsUsed", "extensionsRequired"):
        for i, item in enumerate(d.get(doc, name, "", "array", [])):
            if not isinstance(item, str):
                d.fail(f"{name}[{i}]", "a string", item)
    d.index(doc, "scene", "", "scenes")
    for i, scene in enumerate(doc.get("scenes", [])):
        for k, node in enumerate(d.get(scene, "nodes", f"scenes[{i}]", "array", [])):
            d.in_range(node, f"scenes[{i}].nodes[{k}]", "nodes")
    for i, node in enumerate(doc.get("nodes", [])):
        where = f"nodes[{i}]"
        for k, child in enumerate(d.get(node, "children", where, "array", [])):
            d.in_range(child, f"{where}.children[{k}]", "nodes")
        d.index(node, "mesh", where, "meshes")
        d.index(node, "camera", where, "cameras")
        for key, count in (("matrix", 16), ("translation", 3), ("rotation", 4), ("scale", 3)):
            d.numbers(node, key, where, count)
        d.get(node, "name", where, "string")
    for i, mesh in enumerate(doc.get("meshes", [])):
        primitives = d.get(mesh, "primitives", f"meshes[{i}]", "array", [])
        for k, primitive in enumerate(primitives):
            where = f"meshes[{i}].primitives[{k}]"
            if not isinstance(primitive, dict):
                d.fail(where, "an object", primitive)
            attributes = d.get(primitive, "attributes", where, "object", {})
            for name in attributes:
                d.index(attributes, name, f"{where}.attributes", "accessors")
            d.index(primitive, "indices", where, "accessors")
            d.index(primitive, "material", where, "materials")
            d.get(primitive, "mode", where, "integer")
    _check_data(d, doc, binary)
    for i, image in enumerate(doc.get("images", [])):
        d.get(image, "uri", f"images[{i}]", "string")
        d.index(image, "bufferView", f"images[{i}]", "bufferViews")
        d.get(image, "mimeType", f"images[{i}]", "string")
    for i, texture in enumerate(doc.get("textures", [])):
        d.index(texture, "source", f"textures[{i}]", "images")
        d.index(texture, "sampler", f"textures[{i}]", "samplers")
    for i, sampler in enumerate(doc.get("samplers", [])):
        for key in ("wrapS", "wrapT", "magFilter", "minFilter"):
            d.get(sampler, key, f"samplers[{i}]", "integer")
    for i, material in enumerate(doc.get("materials", [])):
        where = f"materials[{i}]"
        d.get(material, "name", where, "string")
        pbr = d.get(material, "pbrMetallicRoughness", where, "object", {})
        factor = d.numbers(pbr, "baseColorFactor", f"{where}.pbrMetallicRoughness", 4)
        if factor is not None and not all(0 <= v <= 1 for v in factor):
            d.fail(f"{where}.pbrMetallicRoughness.baseColorFactor", "4 numbers in [0, 1]", factor)
        for key in ("baseColorTexture", "metallicRoughnessTexture"):
            d.texture_info(pbr, key, f"{where}.pbrMetallicRoughness")
        for key in _TEXTURE_INFOS:
            d.texture_info(material, key, where)
        d.numbers(material, "emissiveFactor", where, 3)
        mode = d.get(material, "alphaMode", where, "string", "OPAQUE")
        if mode not in ("OPAQUE", "MASK", "BLEND"):
            d.fail(f"{where}.alphaMode", "OPAQUE, MASK or BLEND", mode)
        d.get(material, "doubleSided", where, "boolean")
        d.get(material, "extensions", where, "object")


def _check_data(d, doc, binary):
    """Buffers, buffer views and accessors: sizes and offsets that fit in what holds them (a
    corrupt count would otherwise ask NumPy for gigabytes, or fail in a reshape)."""
    buffer_sizes = []
    for i, buffer in enumerate(doc.get("buffers", [])):
        length = d.size(buffer, "byteLength", f"buffers[{i}]", 1)
        if length is None:
            d.fail(f"buffers[{i}].byteLength", "an integer >= 1", None)
        uri = d.get(buffer, "uri", f"buffers[{i}]", "string")
        if uri is None and i == 0 and binary is not None and length > len(binary):
            d.fail(f"buffers[{i}].byteLength", f"at most the {len(binary)} bytes of the GLB's BIN chunk", length)
        buffer_sizes.append(length)
    view_sizes = []
    for i, view in enumerate(doc.get("bufferViews", [])):
        where = f"bufferViews[{i}]"
        buffer = d.index(view, "buffer", where, "buffers")
        if buffer is None:
            d.fail(f"{where}.buffer", "an index into buffers", None)
        offset, length = d.size(view, "byteOffset", where, 0) or 0, d.size(view, "byteLength", where, 1)
        if length is None:
            d.fail(f"{where}.byteLength", "an integer >= 1", None)
        if offset + length > buffer_sizes[buffer]:
            d.fail(where, f"within the {buffer_sizes[buffer]} bytes of buffers[{buffer}] (byteOffset + byteLength)",
                   offset + length)
        view_sizes.append((length, d.size(view, "byteStride", where, 4)))
    for i, accessor in enumerate(doc.get("accessors", [])):
        where = f"accessors[{i}]"
        component = d.get(accessor, "componentType", where, "integer")
        if component not in _COMPONENT_BYTES:
            d.fail(f"{where}.componentType", f"one of {sorted(_COMPONENT_BYTES)}", component)
        kind = d.get(accessor, "type", where, "string")
        if kind not in _ELEMENT_COMPONENTS:
            d.fail(f"{where}.type", f"one of {', '.join(_ELEMENT_COMPONENTS)}", kind)
        count = d.size(accessor, "count", where, 1)
        if count is None:
            d.fail(f"{where}.count", "an integer >= 1", None)
        offset = d.size(accessor, "byteOffset", where, 0) or 0
        view = d.index(accessor, "bufferView", where, "bufferViews")
        if view is not None:
            element = _COMPONENT_BYTES[component] * _ELEMENT_COMPONENTS[kind]
            length, stride = view_sizes[view]
            need = offset + (count - 1) * (stride or element) + element
            if need > length:
                d.fail(where, f"within the {length} bytes of bufferViews[{view}] ({count} x {kind} needs {need})",
                       count)
