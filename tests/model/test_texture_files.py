"""Textures from files (docs/spec.md "Textures"): glTF baseColorTexture x factor with the
sampler's wrap modes, OBJ/MTL map_Kd, the warning, and bad input."""
import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

import hybridocc as ho
from hybridocc.colour import srgb_to_linear
from hybridocc.errors import InputFileError
from hybridocc.model.scene import load_scene

DATA = Path(__file__).resolve().parents[2] / "data"
PIXELS = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)  # 2 x 2


def quad_glb(path, factor=(255, 255, 255, 255), sampler=None, material_extra=None, extensions=()):
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]],
                                                material=trimesh.visual.material.PBRMaterial(
                                                    name="m", baseColorTexture=Image.fromarray(PIXELS),
                                                    baseColorFactor=np.array(factor, np.uint8)))
    data = quad.export(file_type="glb")
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    if sampler is not None:
        doc["samplers"] = [sampler]
        doc["textures"][0]["sampler"] = 0
    doc["materials"][0].update(material_extra or {})
    if extensions:
        doc["extensionsUsed"] = list(extensions)
    chunk = json.dumps(doc).encode()
    chunk += b" " * (-len(chunk) % 4)
    rest = data[20 + length:]
    path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + 8 + len(chunk) + len(rest))
                     + struct.pack("<II", len(chunk), 0x4E4F534A) + chunk + rest)
    return path


def test_gltf_texture_factor_and_sampler(tmp_path):
    scene = load_scene(quad_glb(tmp_path / "q.glb", factor=(255, 128, 255, 255),
                                sampler={"wrapS": 33071, "wrapT": 33648}))
    (tex,) = scene.textures
    assert (tex.wrap_s, tex.wrap_t) == ("clamp", "mirror")
    assert np.array_equal(tex.image, srgb_to_linear(PIXELS / 255.0).astype(np.float32))  # row 0 = top row
    assert np.allclose(scene.albedo, [1.0, 128 / 255, 1.0])  # the factor is linear, not sRGB-decoded
    assert np.all(scene.face_texture == 0)
    # trimesh flips glTF's v: the file's (0, 0) corner (image top-left) has v = 1 here
    corner = np.flatnonzero(np.all(scene.vertices == [0, 0, 0], axis=1))[0]
    assert np.allclose(scene.uv[corner], [0.0, 0.0])


def test_gltf_default_wrap_is_repeat_and_unsupported_named_once(tmp_path):
    path = quad_glb(tmp_path / "q.glb", material_extra={"normalTexture": {"index": 0}},
                    extensions=["KHR_materials_clearcoat"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_scene(path)
    lines = [str(w.message) for w in caught if "not honoured" in str(w.message)]
    assert len(lines) == 1 and "normalTexture" in lines[0] and "KHR_materials_clearcoat" in lines[0]
    assert "\n" not in lines[0]
    assert (scene.textures[0].wrap_s, scene.textures[0].wrap_t) == ("repeat", "repeat")


def write_obj(tmp_path, map_line="map_Kd tex.png", vt="vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"):
    (tmp_path / "m.mtl").write_text(f"newmtl mat\nKd 0.5 0.5 0.5\n{map_line}\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n" + vt
                                    + "usemtl mat\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    return tmp_path / "m.obj"


def test_obj_map_kd(tmp_path):
    Image.fromarray(PIXELS).save(tmp_path / "tex.png")
    scene = load_scene(write_obj(tmp_path))
    (tex,) = scene.textures
    assert np.array_equal(tex.image, srgb_to_linear(PIXELS / 255.0).astype(np.float32))
    assert np.all(scene.albedo == 1.0)  # Kd is not multiplied in
    assert tex.wrap_s == "repeat"
    Image.fromarray(PIXELS).save(tmp_path / "tex.png")
    clamped = load_scene(write_obj(tmp_path, "map_Kd -clamp on tex.png"))
    assert clamped.textures[0].wrap_s == "clamp" == clamped.textures[0].wrap_t


def test_missing_broken_texture_and_nan_uv(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        load_scene(write_obj(tmp_path))
    (tmp_path / "tex.png").write_bytes(b"\x89PNG not really")
    with pytest.raises(InputFileError, match="cannot be decoded"):
        load_scene(write_obj(tmp_path))
    (tmp_path / "tex.png").unlink()
    Image.fromarray(PIXELS).save(tmp_path / "tex.png")
    with pytest.raises(ho.HybridoccError, match="NaN"):
        load_scene(write_obj(tmp_path, vt="vt nan 0\nvt 1 0\nvt 1 1\nvt 0 1\n"))


def test_data_tiles_renders_with_its_colours():
    """data/tiles.glb seen from above: the albedo layer shows both tile colours (linear), in the
    checkerboard's places, and the ball keeps its untextured colour."""
    scene = load_scene(DATA / "tiles.glb")
    assert len(scene.textures) == 1 and (scene.face_texture == -1).any()
    cam = ho.Camera((0.0, 4.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 30.0, 2.0, 6.0, 128, 128)
    result = ho.render(scene, camera=cam, lights=8, shadow_resolution=128, ssao_samples=8)
    albedo, uv = result.buffers["albedo"], result.buffers["uv"]
    terracotta, teal = (srgb_to_linear(np.array(c) / 255.0) for c in ((200, 80, 40), (30, 150, 140)))
    floor = scene.face_texture[np.maximum(result.buffers["triangle_id"], 0)] == 0
    floor &= result.buffers["triangle_id"] >= 0
    x, y = uv[..., 0] * 4, (1 - uv[..., 1]) * 4  # texel space of the 4 x 4 board (repeat)
    # within 0.04 texel of a centre, the pixel's own texel has bilinear weight >= 0.96^2 = 0.92, so
    # its colour is off by at most 0.08 x the largest channel difference of the two colours (0.56)
    centre = floor & (np.abs(x % 1 - 0.5) < 0.04) & (np.abs(y % 1 - 0.5) < 0.04)
    odd = (np.floor(x).astype(int) + np.floor(y).astype(int)) % 2 == 1
    assert (centre & odd).sum() > 10 and (centre & ~odd).sum() > 10
    assert np.abs(albedo[centre & ~odd] - terracotta).max() < 0.05
    assert np.abs(albedo[centre & odd] - teal).max() < 0.05
    ball = (result.buffers["triangle_id"] >= 0) & ~floor
    assert ball.any() and np.allclose(albedo[ball], srgb_to_linear(240 / 255.0), atol=1e-5)
    assert np.all(uv[~floor] == 0)


def test_gltf_undecodable_embedded_texture_refused(tmp_path):
    data = bytearray(quad_glb(tmp_path / "q.glb").read_bytes())
    start = data.find(b"\x89PNG")
    data[start:start + 8] = b"XXXXXXXX"  # the PNG signature destroyed
    (tmp_path / "bad.glb").write_bytes(bytes(data))
    with pytest.raises(InputFileError, match="baseColorTexture of material 'm' is missing or cannot be decoded"):
        load_scene(tmp_path / "bad.glb")
