"""Cameras users choose: --camera text, JSON files, glTF camera nodes, and the image-size rule."""
import json

import numpy as np
import pytest
import trimesh

import hybridocc as ho
from hybridocc.errors import HybridoccError, InputFileError, ParameterError
from hybridocc.model.camera_spec import CameraSpec, gltf_camera_spec, parse_camera
from hybridocc.inputs import resolve_camera

BOX = np.array([[-1.0, 0.0, -1.0], [1.0, 2.0, 1.0]])


def test_text_form_gives_eye_target_fov_and_planes_hugging_the_box():
    spec = parse_camera("0,1,10:0,1,0:30")
    cam = spec.resolve(BOX, 64, 48)
    assert cam.eye == (0.0, 1.0, 10.0) and cam.target == (0.0, 1.0, 0.0) and cam.fov_y == 30.0
    assert cam.up == (0.0, 1.0, 0.0) and (cam.width, cam.height) == (64, 48)
    # the box's corners lie at depths 9 .. 11 along -Z from the eye
    assert cam.far == pytest.approx(1.02 * 11.0) and cam.near == pytest.approx(0.98 * 9.0)
    assert parse_camera("0,1,10:0,1,0").fov_y == 40.0


def test_eye_inside_the_box_keeps_a_positive_near_plane_and_a_box_behind_is_refused():
    cam = parse_camera("0,1,0:0,1,-1").resolve(BOX, 8, 8)
    # corners at depths -1 and 1 along -Z: far = 1.02, near falls back to 1e-4 far
    assert cam.far == pytest.approx(1.02) and cam.near == pytest.approx(1.02e-4)
    with pytest.raises(ParameterError, match="behind the camera"):
        parse_camera("0,1,10:0,1,20").resolve(BOX, 8, 8)


@pytest.mark.parametrize("text, message", [
    ("1,2,3:1,2,3", "eye and target must be distinct"),
    ("0,5,0:0,0,0", "up vector is parallel"),
    ("0,0,5:0,0", "target must be 3"),
    ("0,0,5:0,0,0:200", "fov_y"),
    ("0,0,5", "eye:target|ex,ey,ez"),
    ("a,b,c:0,0,0", "eye must be 3"),
])
def test_bad_cameras_are_one_clear_line(text, message):
    with pytest.raises(ParameterError, match=message) as info:
        parse_camera(text)
    assert "\n" not in str(info.value)


def test_json_file_with_up_near_far_and_a_size(tmp_path):
    path = tmp_path / "cam.json"
    path.write_text(json.dumps({"eye": [4, 3, 4], "target": [0, 1, 0], "up": [0, 1, 0], "fov": 25,
                                "near": 0.5, "far": 50, "width": 32, "height": 24}))
    cam = parse_camera(str(path)).resolve(BOX, 32, 24)
    assert (cam.fov_y, cam.near, cam.far, cam.eye) == (25.0, 0.5, 50.0, (4.0, 3.0, 4.0))
    with pytest.raises(ParameterError, match="width is 32 but the image's is 64"):
        parse_camera(str(path)).resolve(BOX, 64, 24)
    path.write_text(json.dumps({"eye": [4, 3, 4], "target": [0, 1, 0], "zoom": 2}))
    with pytest.raises(ParameterError, match="unknown key.*zoom"):
        parse_camera(str(path))
    path.write_text("{not json")
    with pytest.raises(InputFileError, match="not readable JSON"):
        parse_camera(str(path))
    with pytest.raises(InputFileError, match="not found"):
        parse_camera(str(tmp_path / "none.json"))


def test_gltf_camera_node_is_read_from_the_file(tmp_path):
    scene = trimesh.Scene(trimesh.creation.box(extents=(2, 2, 2)))
    # a camera at (0, 1, 6) turned 90 deg about +Y: it looks down world -X, up +Y
    transform = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])
    transform[:3, 3] = (0.0, 1.0, 6.0)
    scene.camera = trimesh.scene.Camera(resolution=(64, 48), fov=(60.0, 47.0))
    scene.graph[scene.camera.name] = transform
    path = tmp_path / "cam.glb"
    scene.export(path)
    spec = gltf_camera_spec(path)
    assert np.allclose(spec.eye, (0, 1, 6)) and np.allclose(spec.target, (-1, 1, 6))
    assert np.allclose(spec.up, (0, 1, 0), atol=1e-12) and spec.fov_y == pytest.approx(47.0)
    cam = parse_camera("gltf").resolve(BOX, 16, 12, source=str(path))
    assert np.allclose(cam.eye, (0, 1, 6))
    plain = tmp_path / "plain.glb"
    trimesh.Scene(trimesh.creation.box()).export(plain)
    with pytest.raises(ParameterError, match="no camera node"):
        gltf_camera_spec(plain)
    with pytest.raises(ParameterError, match="needs a glTF"):
        parse_camera("gltf").resolve(BOX, 8, 8, source="builtin:plane")


def test_a_given_camera_does_not_silently_override_a_requested_size():
    cam = ho.Camera((0, 1, 5), (0, 0, 0), width=32, height=24)
    settings = ho.RenderSettings(width=64, height=48)
    with pytest.raises(ParameterError, match="camera is 32 x 24 but width, height ask for 64 x 48"):
        resolve_camera(cam, settings, BOX)
    same, recorded = resolve_camera(cam, ho.RenderSettings(), BOX)  # sizes left at their defaults
    assert same is cam and (recorded.width, recorded.height) == (32, 24)
    assert resolve_camera(cam, ho.RenderSettings(width=32, height=24), BOX)[0] is cam
    assert isinstance(resolve_camera(CameraSpec((0, 1, 5), (0, 0, 0)), settings, BOX)[0], ho.Camera)
    with pytest.raises(HybridoccError):
        resolve_camera("top", settings, BOX)
