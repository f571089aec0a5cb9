"""What a mesh file says about base-colour textures, beyond what trimesh keeps.

trimesh decodes the images (glTF ``baseColorTexture``, MTL ``map_Kd``) and the UVs, but drops
the glTF sampler, the MTL ``-clamp`` option, a texture file it could not open and every map it
does not use.  :func:`file_texture_info` reads those from the file itself (the glTF JSON, the
MTL text); :func:`mesh_texture` combines them with one loaded trimesh mesh.  Rules (docs/spec.md,
"Textures"):

* glTF: albedo = ``baseColorFactor`` (linear, as glTF specifies) x the sRGB-decoded
  ``baseColorTexture`` at ``TEXCOORD_0``; the wrap modes of the texture's sampler (REPEAT when
  it has none), matched to the mesh by material name;
* OBJ/MTL: albedo = the sRGB-decoded ``map_Kd`` (``Kd`` is not multiplied in, as Blender's OBJ
  import does); wrap REPEAT, or CLAMP in both directions with ``-clamp on``;
* everything else that changes a colour (other PBR maps, other MTL maps, KHR extensions, a
  ``texCoord`` other than 0, alpha modes) is collected in ``unsupported`` for one warning line.

A declared texture that is missing or cannot be decoded is an :class:`InputFileError`.

The files a mesh file names -- glTF image and buffer ``uri``, OBJ ``mtllib``, MTL ``map_Kd`` --
must lie in the mesh file's folder (symbolic links resolved): an absolute path, a URI with a
scheme other than ``data:`` or a path that climbs out of the folder is refused before anything
opens it, unless the caller trusts the file (``allow_outside``: ``load_scene``'s
``allow_outside_assets``, :func:`hybridocc.model.scene.trusted_assets`, the command line's
``--allow-outside-assets``).  A named file that is not a regular file (a FIFO, a device) is
refused whatever the trust.  Every image is refused from its header when it declares more than
:data:`~hybridocc.model.texture.MAX_TEXTURE_PIXELS` pixels, before it is decoded.
"""
import base64
import io
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np
from PIL import Image

from ..errors import InputFileError
from ..io import check_input_file
from .scene_files import gltf_document
from .texture import GLTF_WRAP, MAX_TEXTURE_PIXELS, texture_from_srgb8

_GLTF_OTHER_MAPS = ("normalTexture", "occlusionTexture", "emissiveTexture")
_MTL_OTHER_MAPS = ("map_ka", "map_ks", "map_ns", "map_d", "map_bump", "bump", "disp", "decal", "refl", "norm",
                   "map_pr", "map_pm", "map_ke")
#: MTL texture options and how many arguments each takes (-o, -s, -t: one to three numbers)
_MTL_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1, "-imfchan": 1,
                "-mm": 2, "-texres": 1, "-type": 1, "-o": -3, "-s": -3, "-t": -3}
_URI_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")  # file:, http:, and Windows drives (C:)
_TRUST_HINT = "for a trusted file pass --allow-outside-assets, or allow_outside_assets=True"


@dataclass
class TextureInfo:
    """Per-file texture facts: glTF material name -> (wrap_s, wrap_t), MTL material name ->
    (texture file Path, clamp, the name as written), and the names of what is not honoured."""

    gltf_wraps: dict = field(default_factory=dict)
    mtl_maps: dict = field(default_factory=dict)
    unsupported: set = field(default_factory=set)
    base_dir: Path = Path(".")


@dataclass(frozen=True)
class MeshTexture:
    """One mesh's texture: ``factor`` (3,) linear RGB, ``uv`` (V, 2) float32, ``texture``."""

    factor: tuple
    uv: np.ndarray
    texture: object


def asset_file(path, reference, what, allow_outside=False):
    """The Path that ``reference`` (a name written in the mesh file ``path``, ``what`` it is for
    the messages) names, resolved against the mesh file's folder.  Without ``allow_outside`` an
    absolute path, a URI with a scheme or a path leaving the folder once symbolic links are
    resolved is an InputFileError; so is, always, an existing path that is not a regular file."""
    base = os.path.realpath(os.path.dirname(os.path.abspath(path)))
    name = reference.strip()
    if not allow_outside:
        for form in dict.fromkeys((name, unquote(name))):  # as written and percent-decoded
            if os.path.isabs(form) or _URI_SCHEME.match(form):
                raise InputFileError(f"scene file {path}: {what} is an absolute path or URI, refused: assets "
                                     f"must lie in the scene file's folder {base} ({_TRUST_HINT})")
            target = os.path.realpath(os.path.join(base, form))
            if os.path.commonpath([base, target]) != base:
                raise InputFileError(f"scene file {path}: {what} lies outside the scene file's folder {base}, "
                                     f"refused ({_TRUST_HINT})")
    target = Path(os.path.realpath(os.path.join(base, name)))
    if os.path.lexists(target) and not target.is_file():
        check_input_file(target, f"scene file {path}: {what}")  # a folder, a FIFO, a device: refused
    return target


def check_image_size(source, what, path):
    """Refuse an image (a file Path or bytes) that declares more than MAX_TEXTURE_PIXELS pixels,
    from its header only (PIL's ``open`` reads no pixel data).  An image PIL cannot identify
    passes: whoever decodes it reports that."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # refused below, in one line
            with Image.open(io.BytesIO(source) if isinstance(source, bytes) else source) as image:
                width, height = image.size
    except Image.DecompressionBombError as exc:  # beyond twice PIL's own limit: it gives only the count
        count = re.search(r"\((\d+) pixels\)", str(exc))
        raise InputFileError(f"scene file {path}: {what} declares {count.group(1) if count else 'too many'} pixels, "
                             f"more than the {MAX_TEXTURE_PIXELS} (8192 x 8192) a texture may have; "
                             "refused before decoding") from None
    except Exception:  # PIL raises many types for what it cannot identify
        return
    if width * height > MAX_TEXTURE_PIXELS:
        raise InputFileError(f"scene file {path}: {what} is {width} x {height} pixels, more than the "
                             f"{MAX_TEXTURE_PIXELS} (8192 x 8192) a texture may have; refused before decoding")


def _data_uri_bytes(uri):
    """The bytes of a base64 data URI as trimesh finds them (after ``base64,``), or None when
    ``uri`` names a file."""
    index = uri.find("base64,")
    if index < 0:
        return None
    try:
        return base64.b64decode(uri[index + 7:])
    except ValueError:
        return b""  # trimesh fails on it too; nothing to measure


def _gltf_assets(path, doc, binary, allow_outside):
    """Every file a glTF names lies in its folder (or is trusted); every image's header is within
    the pixel budget -- checked before trimesh opens any of them."""
    buffers = []
    for i, buffer in enumerate(doc.get("buffers", [])):
        uri = buffer.get("uri")
        if uri is None:
            buffers.append(("bytes", binary or b""))
        elif _data_uri_bytes(uri) is not None:
            buffers.append(("bytes", _data_uri_bytes(uri)))
        else:
            buffers.append(("file", asset_file(path, uri, f"buffer {uri!r} (buffers[{i}].uri)", allow_outside)))
    views = doc.get("bufferViews", [])
    for i, image in enumerate(doc.get("images", [])):
        what = f"texture image images[{i}]"
        if image.get("mimeType") == "image/ktx2":  # trimesh skips these
            continue
        if "uri" in image:
            data = _data_uri_bytes(image["uri"])
            if data is None:
                what = f"texture image {image['uri']!r} (images[{i}].uri)"
                file = asset_file(path, image["uri"], what, allow_outside)
                if file.is_file():
                    check_image_size(file, what, path)
                continue
        elif "bufferView" in image:
            view = views[image["bufferView"]]
            kind, source = buffers[view["buffer"]]
            offset, length = view.get("byteOffset", 0), view["byteLength"]
            if kind == "file":
                if not source.is_file():
                    continue
                with open(source, "rb") as handle:
                    handle.seek(offset)
                    data = handle.read(length)
            else:
                data = source[offset:offset + length]
        else:
            continue
        check_image_size(data, what, path)


def _gltf_info(path, info, allow_outside):
    doc, binary = gltf_document(path)  # structure checked by check_scene_file: types and indices hold
    _gltf_assets(path, doc, binary, allow_outside)
    info.unsupported.update(str(e) for e in doc.get("extensionsUsed", []))
    textures, samplers = doc.get("textures", []), doc.get("samplers", [])
    for material in doc.get("materials", []):
        pbr = material.get("pbrMetallicRoughness", {})
        info.unsupported.update(k for k in _GLTF_OTHER_MAPS if k in material)
        if "metallicRoughnessTexture" in pbr:
            info.unsupported.add("metallicRoughnessTexture")
        if material.get("alphaMode", "OPAQUE") != "OPAQUE":
            info.unsupported.add(f"alphaMode {material['alphaMode']}")
        ref = pbr.get("baseColorTexture")
        if ref is None:
            continue
        if ref.get("texCoord", 0) != 0:
            info.unsupported.add("baseColorTexture.texCoord != 0")
        info.unsupported.update(str(e) for e in ref.get("extensions", {}))
        texture = textures[ref["index"]] if 0 <= ref.get("index", -1) < len(textures) else {}
        sampler = samplers[texture["sampler"]] if 0 <= texture.get("sampler", -1) < len(samplers) else {}
        wraps = (GLTF_WRAP.get(sampler.get("wrapS", 10497)), GLTF_WRAP.get(sampler.get("wrapT", 10497)))
        if None in wraps:
            raise InputFileError(f"scene file {path}: sampler wrap mode {sampler} is not a glTF wrap mode")
        info.gltf_wraps[material.get("name")] = wraps


def parse_map(rest):
    """``(file name, options)`` of what follows an MTL map keyword: the options (``-clamp on``,
    ``-o 0.5 0.5``, ...; ``{name: [arguments]}``) first, then the file name, which is the rest of
    the line and may hold spaces (``map_Kd my texture.png``)."""
    tokens = list(re.finditer(r"\S+", rest))
    options, k = {}, 0
    while k < len(tokens) and tokens[k].group().lower() in _MTL_OPTIONS:
        name, arity = tokens[k].group().lower(), _MTL_OPTIONS[tokens[k].group().lower()]
        k += 1
        taken = []
        while k < len(tokens) and len(taken) < abs(arity) and (arity > 0 or _is_number(tokens[k].group())):
            taken.append(tokens[k].group())
            k += 1
        options[name] = taken
    return (rest[tokens[k].start():].strip() if k < len(tokens) else ""), options


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _mtl_info(path, info, allow_outside):
    lines = path.read_text(errors="replace").splitlines()  # UTF-8 text: checked by check_scene_file
    for number, line in enumerate(lines, 1):
        words = line.split(None, 1)
        if not words or words[0].lower() != "mtllib":
            continue
        name = words[1].strip() if len(words) > 1 else ""  # the rest of the line, as trimesh reads it
        what = f"material library {name!r} (mtllib, line {number})"
        if not name:
            raise InputFileError(f"scene file {path}: line {number}: mtllib names no file")
        mtl = asset_file(path, name, what, allow_outside)
        if not mtl.is_file():
            raise InputFileError(f"scene file {path}: {what} not found; its materials and textures would be "
                                 "lost (remove the mtllib line to render the mesh without them)")
        material = None
        for raw in mtl.read_text(errors="replace").splitlines():
            parts = raw.split(None, 1)
            if not parts:
                continue
            key = parts[0].lower()
            if key == "newmtl":
                material = " ".join(parts[1].split()) if len(parts) > 1 else ""
            elif key == "map_kd":
                file, options = parse_map(parts[1] if len(parts) > 1 else "")
                if not file:
                    raise InputFileError(f"scene file {path}: material library {mtl.name}: map_Kd of "
                                         f"{material!r} names no file")
                what = f"texture file {file!r} (map_Kd of {material!r} in {mtl.name})"
                target = asset_file(path, file, what, allow_outside)
                if target.is_file():
                    check_image_size(target, what, path)
                clamp = [a.lower() for a in options.get("-clamp", [])] == ["on"]
                info.mtl_maps[material] = (target, clamp, file)
                if set(options) - {"-clamp"}:
                    info.unsupported.add("map_Kd options other than -clamp")
            elif key in _MTL_OTHER_MAPS:
                info.unsupported.add(parts[0])


def file_texture_info(path, allow_outside=False):
    """The :class:`TextureInfo` of a mesh file (empty for formats without textures), read before
    trimesh opens the file: every file it names is checked here (see the module docstring);
    ``allow_outside`` trusts the file's references outside its folder."""
    path = Path(path)
    info = TextureInfo(base_dir=path.parent)
    suffix = path.suffix.lower()
    if suffix in (".gltf", ".glb"):
        _gltf_info(path, info, allow_outside)
    elif suffix == ".obj":
        _mtl_info(path, info, allow_outside)
    return info


def _pixels(image, what, path):
    width, height = image.size  # trimesh opened it lazily: no pixel is decoded yet
    if width * height > MAX_TEXTURE_PIXELS:
        raise InputFileError(f"scene file {path}: {what} is {width} x {height} pixels, more than the "
                             f"{MAX_TEXTURE_PIXELS} (8192 x 8192) a texture may have; refused before decoding")
    try:
        return np.asarray(image.convert("RGB"), np.uint8)
    except Exception as exc:  # PIL raises many types for broken images
        raise InputFileError(f"scene file {path}: cannot decode {what}: {exc}") from None


def _open_image(file, material, path):
    if not file.is_file():
        raise InputFileError(f"scene file {path}: texture file {file} (map_Kd of {material!r}) not found")
    check_image_size(file, f"texture file {file} (map_Kd of {material!r})", path)  # before decoding
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # within the budget, checked above
            with Image.open(file) as image:
                image.load()
                return image.copy()
    except Exception as exc:  # PIL raises many types for broken or unsupported images
        raise InputFileError(f"scene file {path}: texture file {file} (map_Kd of {material!r}) cannot be decoded "
                             f"(unsupported or broken image: {exc})") from None


def mesh_texture(mesh, path, info):
    """The :class:`MeshTexture` of one loaded trimesh mesh, or None when it has no base-colour
    texture.  Raises InputFileError for a declared texture that trimesh could not load."""
    visual = mesh.visual
    material = getattr(visual, "material", None)
    name = getattr(material, "name", None)
    uv = getattr(visual, "uv", None) if getattr(visual, "kind", None) == "texture" else None
    if path.suffix.lower() in (".gltf", ".glb"):
        image = getattr(material, "baseColorTexture", None)
        if name in info.gltf_wraps and image is None:
            raise InputFileError(f"scene file {path}: the baseColorTexture of material {name!r} is missing or "
                                 "cannot be decoded")
        if image is None:
            return None
        wraps = info.gltf_wraps.get(name, ("repeat", "repeat"))
        factor = getattr(material, "baseColorFactor", None)
        factor = (1.0, 1.0, 1.0) if factor is None else tuple(float(c) / 255.0 for c in np.asarray(factor)[:3])
    else:
        image = getattr(material, "image", None)
        declared = info.mtl_maps.get(name)
        if declared is not None:  # opened here: trimesh takes "-clamp on x.png" for a file name
            image = _open_image(declared[0], name, path)
        if image is None:
            return None
        wraps = ("clamp", "clamp") if declared is not None and declared[1] else ("repeat", "repeat")
        factor = (1.0, 1.0, 1.0)
    if uv is None or len(uv) != len(mesh.vertices):
        info.unsupported.add("base colour texture without TEXCOORD_0 (ignored)")
        return None
    uv = np.asarray(uv, np.float64)
    if not np.isfinite(uv).all():
        raise InputFileError(f"scene file {path}: texture coordinates (UVs) are NaN or Inf")
    texture = texture_from_srgb8(_pixels(image, "its base colour texture", path), *wraps)
    return MeshTexture(factor, uv.astype(np.float32), texture)
