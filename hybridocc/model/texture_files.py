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
"""
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from ..errors import InputFileError
from .texture import GLTF_WRAP, texture_from_srgb8

_GLTF_OTHER_MAPS = ("normalTexture", "occlusionTexture", "emissiveTexture")
_MTL_OTHER_MAPS = ("map_ka", "map_ks", "map_ns", "map_d", "map_bump", "bump", "disp", "decal", "refl", "norm",
                   "map_pr", "map_pm", "map_ke")


@dataclass
class TextureInfo:
    """Per-file texture facts: glTF material name -> (wrap_s, wrap_t), MTL material name ->
    (texture file name, clamp), and the names of what is not honoured."""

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


def _gltf_json(path):
    data = path.read_bytes()
    if data[:4] == b"glTF":
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != 0x4E4F534A:  # "JSON"
            raise InputFileError(f"cannot read scene file {path}: the first GLB chunk is not JSON")
        data = data[20:20 + length]
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(f"cannot read scene file {path}: {exc}") from None


def _gltf_info(path, info):
    doc = _gltf_json(path)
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


def _mtl_info(path, info):
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return
    for line in lines:
        if line.lower().startswith("mtllib "):
            mtl = path.parent / line[7:].strip()
            if not mtl.is_file():
                continue
            material = None
            for raw in mtl.read_text(errors="replace").splitlines():
                parts = raw.split()
                if not parts:
                    continue
                key = parts[0].lower()
                if key == "newmtl":
                    material = " ".join(parts[1:])
                elif key == "map_kd":
                    clamp = any(a.lower() == "-clamp" and b.lower() == "on" for a, b in zip(parts, parts[1:]))
                    info.mtl_maps[material] = (parts[-1], clamp)
                    if len(parts) > 2 and not (clamp and len(parts) == 4):
                        info.unsupported.add("map_Kd options other than -clamp")
                elif key in _MTL_OTHER_MAPS:
                    info.unsupported.add(parts[0])


def file_texture_info(path):
    """The :class:`TextureInfo` of a mesh file (empty for formats without textures)."""
    path = Path(path)
    info = TextureInfo(base_dir=path.parent)
    suffix = path.suffix.lower()
    if suffix in (".gltf", ".glb"):
        _gltf_info(path, info)
    elif suffix == ".obj":
        _mtl_info(path, info)
    return info


def _pixels(image, what, path):
    try:
        return np.asarray(image.convert("RGB"), np.uint8)
    except Exception as exc:  # PIL raises many types for broken images
        raise InputFileError(f"scene file {path}: cannot decode {what}: {exc}") from None


def _open_image(file, material, path):
    if not file.is_file():
        raise InputFileError(f"scene file {path}: texture file {file} (map_Kd of {material!r}) not found")
    try:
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
            image = _open_image(info.base_dir / declared[0], name, path)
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
