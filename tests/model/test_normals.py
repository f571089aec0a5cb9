"""Normals of mesh files: the file's own, else flat (the default) or split at a crease angle."""
import json
import struct
from pathlib import Path

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.errors import ParameterError
from hybridocc.model.scene import load_scene

BOX_OBJ = """v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 8 7
f 4 7 3
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


@pytest.fixture
def box(tmp_path):
    path = tmp_path / "box.obj"
    path.write_text(BOX_OBJ)
    return path


def face_normals(scene):
    tri = scene.vertices[scene.faces].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def test_default_is_flat_every_corner_has_its_face_normal(box):
    scene = load_scene(box)
    assert len(scene.vertices) == 36 and len(scene.faces) == 12
    corner_normals = scene.normals[scene.faces]  # (F, 3, 3)
    expected = np.abs(face_normals(scene))[:, None, :]  # the winding may point in or out
    assert np.allclose(np.abs(corner_normals), expected, atol=1e-6)


@pytest.mark.parametrize("angle", [1.0, 30.0, 89.0])
def test_crease_below_90_keeps_box_edges_sharp(box, angle):
    scene = load_scene(box, crease_angle=angle)
    assert len(scene.vertices) == 24  # four corners per side
    axes = np.abs(scene.normals).max(axis=1)
    assert np.allclose(axes, 1.0, atol=1e-6)  # every normal is a face's axis


@pytest.mark.parametrize("angle", [91.0, 180.0])
def test_crease_above_90_smooths_across_the_edges(box, angle):
    scene = load_scene(box, crease_angle=angle)
    assert len(scene.vertices) == 8
    # area-weighted over the three sides at a corner: near the corner's diagonal, never a face axis
    diagonal = scene.vertices / np.sqrt(3.0)
    assert np.all(np.abs((scene.normals * diagonal).sum(axis=1)) > 0.9)
    assert np.all(np.abs(scene.normals) > 0.3)


def test_file_normals_are_kept_whatever_the_crease_angle(tmp_path):
    path = tmp_path / "tilted.obj"
    text = BOX_OBJ.replace("f ", "f_").splitlines()
    vn = ["vn 0 1 0"]
    faces = [" ".join(f"{i}//1" for i in line[2:].split()) for line in text if line.startswith("f_")]
    path.write_text("\n".join([line for line in text if line.startswith("v ")] + vn + ["f " + f for f in faces]) + "\n")
    for angle in (0.0, 45.0, 180.0):
        scene = load_scene(path, crease_angle=angle)
        assert np.array_equal(scene.normals, np.tile(np.float32([0, 1, 0]), (len(scene.vertices), 1)))


def test_courtyard_has_no_normals_and_is_shaded_flat():
    path = Path(__file__).resolve().parents[2] / "data" / "courtyard.glb"
    data = path.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    gltf = json.loads(data[20:20 + length])
    assert all("NORMAL" not in p["attributes"] for m in gltf["meshes"] for p in m["primitives"])
    scene = load_scene(path)
    assert len(scene.vertices) == 3 * len(scene.faces)
    n = scene.normals[scene.faces]
    assert np.array_equal(n[:, 0], n[:, 1]) and np.array_equal(n[:, 0], n[:, 2])


def test_bad_crease_angles_are_refused(box):
    for bad in (-1.0, 181.0, float("nan")):
        with pytest.raises(ParameterError, match="crease_angle"):
            load_scene(box, crease_angle=bad)
        with pytest.raises(ParameterError, match="crease_angle"):
            ho.RenderSettings(crease_angle=bad)


def test_crease_angle_reaches_the_render(box):
    flat = ho.render(str(box), width=16, height=12, lights=2, shadow_resolution=16, ssao_samples=2)
    smooth = ho.render(str(box), width=16, height=12, lights=2, shadow_resolution=16, ssao_samples=2,
                       crease_angle=180.0)
    assert flat.inputs["scene"]["vertices"] == 36 and smooth.inputs["scene"]["vertices"] == 8
    assert not np.array_equal(flat["normal"], smooth["normal"])
