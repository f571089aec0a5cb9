"""The bad-input table (docs/errors.md): every case through the CLI exits 2 with one line
``hybridocc: error: ...`` naming the problem, writes nothing and leaves a good output folder
intact; every Python API case raises the documented HybridoccError subclass, one line."""
import hashlib
import json
import os
import shutil
import struct
import subprocess

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.io import write_exr_channels
from hybridocc.oracle.reproducibility import verify_manifest

TINY = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]
OBJ_HEAD = "v 0 0 0\nv 1 0 0\nv 0 0 1\n"


def write_files(folder):
    """The bad (and a few good) input files of the table, in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(13)
    files = {
        "random.obj": rng.bytes(3000), "tiny.obj": b"v 0 0 0\nv 1e-30 0 0\nv 0 0 1e-30\nf 1 2 3\n", "empty.glb": b"", "empty.obj": b"",
        "index0.obj": (OBJ_HEAD + "f 0 1 2\n").encode(), "index9.obj": (OBJ_HEAD + "f 1 2 9\n").encode(),
        "letters.obj": (OBJ_HEAD + "f a b c\n").encode(),
        "huge.obj": b"v 0 0 0\nv 1e30 0 0\nv 0 0 1e30\nf 1 2 3\n",
        "overflow.obj": b"v 0 0 0\nv 3e38 0 0\nv 0 0 3e38\nf 1 2 3\n",
        "line.obj": b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
        "nan.obj": b"v 0 0 0\nv nan 0 0\nv 0 0 1\nf 1 2 3\n",
        "good.obj": (OBJ_HEAD + "f 1 2 3\n").encode(),
        "random.ply": rng.bytes(2000),
        "lying.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\n"
                     b"property float y\nproperty float z\nend_header\n" + bytes(36),
        "short.glb": b"glTF" + struct.pack("<II", 2, 5000) + bytes(20),
        "notglb.glb": rng.bytes(64),
        "random.exr": rng.bytes(500),
        "notes.json": b"{not json",
        "empty.json": b"{}",
    }
    for name, data in files.items():
        (folder / name).write_bytes(data)
    good = ho.uniform_probe(1.0, 16)
    ho.model.probe.save_probe(folder / "good.exr", good)
    data = (folder / "good.exr").read_bytes()
    (folder / "truncated.exr").write_bytes(data[: len(data) // 2])
    negative = np.full((8, 16), -1.0, np.float32)
    write_exr_channels(folder / "negative.exr", {"R": negative, "G": negative, "B": negative})
    zero = np.zeros((8, 16), np.float32)
    write_exr_channels(folder / "black.exr", {"R": zero, "G": zero, "B": zero})
    write_exr_channels(folder / "squat.exr", {"R": zero[:3], "G": zero[:3], "B": zero[:3]})
    return folder


def snapshot(folder):
    """Names and SHA-256 of every file below ``folder`` (None if it does not exist)."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Input files, a good render folder and manifests made bad in one way each."""
    root = tmp_path_factory.mktemp("bad_input")
    files = write_files(root / "files")
    good = root / "good"
    assert main(["render", "sphere", *TINY, "--out", str(good)]) == 0
    manifest = json.loads((good / "manifest.json").read_text())
    variants = {
        "no_buffers": {k: v for k, v in manifest.items() if k != "buffers"},
        "empty_buffers": dict(manifest, buffers={}),
        "one_layer": dict(manifest, buffers={"final": manifest["buffers"]["final"]}),
        "no_inputs": {k: v for k, v in manifest.items() if k != "inputs"},
        "array_scene": dict(manifest, inputs=dict(manifest["inputs"], scene={"source": "array"})),
        "bad_settings": dict(manifest, settings=dict(manifest["settings"], wobble=1)),
        "camera_list": dict(manifest, camera=[1, 2, 3]),
    }
    for name, value in variants.items():
        (files / f"{name}.json").write_text(json.dumps(value))
    # a render of a file whose bytes change afterwards
    changing = root / "changing"
    changing.mkdir()
    shutil.copy(files / "good.obj", changing / "mesh.obj")
    assert main(["render", str(changing / "mesh.obj"), *TINY, "--out", str(changing / "out")]) == 0
    with open(changing / "mesh.obj", "a") as handle:
        handle.write("# edited\n")
    return {"files": files, "good": good, "root": root, "changed": changing / "out" / "manifest.json"}


def F(name):
    return ("file", name)


#: (id, argv with F(...) placeholders, message fragment).  Every case: exit 2, one line.
CLI_CASES = [
    ("missing-scene", ["render", "nope.obj"], "scene file not found"),
    ("random-bytes-obj", ["render", F("random.obj")], "not an OBJ text file"),
    ("empty-glb", ["render", F("empty.glb")], "is empty"),
    ("empty-obj", ["render", F("empty.obj")], "is empty"),
    ("obj-index-0", ["render", F("index0.obj")], "face index 0"),
    ("obj-index-beyond", ["render", F("index9.obj")], "face index 9 is outside the 3 vertices"),
    ("obj-index-letters", ["render", F("letters.obj")], "is not an integer"),
    ("coordinates-1e30", ["render", F("huge.obj")], "vertex coordinates reach 1e+30"),
    ("coordinates-3e38", ["render", F("overflow.obj")], "vertex coordinates reach 3e+38"),
    ("degenerate-obj", ["render", F("line.obj")], "degenerate"),
    ("nan-obj", ["render", F("nan.obj")], "NaN"),
    ("random-ply", ["render", F("random.ply")], "not a PLY file"),
    ("ply-lying-counts", ["render", F("lying.ply")], "announces at least"),
    ("truncated-glb", ["render", F("short.glb")], "GLB header says"),
    ("not-glb", ["render", F("notglb.glb")], "no 'glTF' magic"),
    ("missing-probe", ["render", "sphere", "--probe", "nope.exr"], "probe file not found"),
    ("truncated-probe", ["render", "sphere", "--probe", F("truncated.exr")], "corrupt or truncated OpenEXR"),
    ("random-probe", ["render", "sphere", "--probe", F("random.exr")], "is not an OpenEXR, Radiance RGBE (.hdr, .pic) or PFM file"),
    ("negative-probe", ["render", "sphere", "--probe", F("negative.exr")], "negative"),
    ("squat-probe", ["render", "sphere", "--probe", F("squat.exr")], "cannot tell the probe layout"),
    ("width-0", ["render", "sphere", "--width", "0"], "width"),
    ("lights-0", ["render", "sphere", "--lights", "0"], "lights"),
    ("shadow-res-huge", ["render", "sphere", "--shadow-res", "1000000"], "shadow"),
    ("out-is-a-file", ["render", "sphere", "--out", F("good.obj")], "is not a directory"),
    ("out-under-a-file", ["render", "sphere", "--out", F("good.obj/sub")], "is not a directory"),
    ("out-read-only-fs", ["render", "sphere", "--out", "/proc/hybridocc-out"], "cannot"),
    ("verify-missing", ["render", "--verify", "nope.json"], "nope.json: no such file"),
    ("scale-1e-30", ["render", F("tiny.obj")], "below the supported 1e-18"),
    ("verify-invalid-json", ["render", "--verify", F("notes.json")], "invalid JSON"),
    ("verify-not-a-manifest", ["render", "--verify", F("empty.json")], "not a hybridocc render manifest"),
    ("verify-no-buffers", ["render", "--verify", F("no_buffers.json")], "no 'buffers'"),
    ("verify-empty-buffers", ["render", "--verify", F("empty_buffers.json")], "no SHA-256 recorded for layer"),
    ("verify-one-layer", ["render", "--verify", F("one_layer.json")], "global, visibility"),
    ("verify-no-inputs", ["render", "--verify", F("no_inputs.json")], "no 'inputs'"),
    ("verify-array-scene", ["render", "--verify", F("array_scene.json")], "in memory"),
    ("verify-unknown-setting", ["render", "--verify", F("bad_settings.json")], "unknown parameters ['wobble']"),
    ("verify-camera-list", ["render", "--verify", F("camera_list.json")], "'camera' must be a dict"),
    ("verify-changed-input", ["render", "--verify", ("changed",)], "changed since the manifest was written"),
    ("animate-fps-tiny", ["animate", "flag", "--frames", "2", "--fps", "1e-300"], "fps"),
    ("animate-fps-huge", ["animate", "flag", "--frames", "2", "--fps", "1e6"], "fps"),
    ("animate-missing-files", ["animate", "a.obj", "b.obj"], "a.obj"),
    ("export-out-is-a-file", ["export", "sphere", "--out", F("good.obj")], "is not a directory"),
    ("compare-missing", ["compare", "nope_a", "nope_b"], "nope_a"),
    ("export-maps-beyond-memory", ["export", "sphere", "--shadow-maps", "all", "--shadow-res", "8192",
                                   "--lights", "4096"], "export fewer maps"),
    ("export-map-index", ["export", "sphere", "--shadow-maps", "0,99"], "shadow-map index (a light index) must be an integer in [0, 3], got 99"),
]


def resolve(argv, world):
    out = []
    for item in argv:
        if isinstance(item, tuple) and item[0] == "file":
            out.append(str(world["files"] / item[1]))
        elif isinstance(item, tuple) and item[0] == "changed":
            out.append(str(world["changed"]))
        else:
            out.append(item)
    return out


@pytest.mark.parametrize("argv, fragment", [pytest.param(a, m, id=i) for i, a, m in CLI_CASES])
def test_cli_refuses_bad_input_in_one_line_and_writes_nothing(argv, fragment, world, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    good = tmp_path / "good"
    shutil.copytree(world["good"], good)
    before, files_before = snapshot(good), snapshot(world["files"])
    argv = resolve(argv, world)
    if argv[0] in ("render", "export", "animate") and "--out" not in argv and "--verify" not in argv:
        argv += ["--out", str(good)]
    if argv[0] in ("render", "export", "animate") and "--verify" not in argv:
        argv += [a for a in TINY if a not in argv] if "--width" not in argv and "--lights" not in argv \
            and "--shadow-res" not in argv else ["--quiet"]
    capsys.readouterr()
    status = main(argv)
    out, err = capsys.readouterr()
    assert status == 2, (status, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hybridocc: error: "), err
    assert fragment in lines[0], lines[0]
    assert "Traceback" not in err and out == ""
    assert snapshot(good) == before, "the good output folder changed"
    assert snapshot(world["files"]) == files_before, "an input folder changed"
    assert sorted(os.listdir(tmp_path)) == ["good"], "something was written beside it"


def test_out_in_an_immutable_folder_is_refused_before_rendering(world, tmp_path, capsys):
    folder = tmp_path / "frozen"
    folder.mkdir()
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here (needs CAP_LINUX_IMMUTABLE on a supporting file system)")
    try:
        status = main(["render", "default", "--lights", "2048", "--quiet", "--out", str(folder / "run")])
        err = capsys.readouterr().err
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)
    assert status == 2 and "cannot write into" in err and len(err.strip().splitlines()) == 1
    assert os.listdir(folder) == []


SCENE = ho.scenes.plane_scene()
TRI = dict(vertices=[[0, 0, 0], [1, 0, 0], [0, 0, 1]], faces=[[0, 1, 2]], normals=[[0, 1, 0]] * 3,
           albedo=[[0.5, 0.5, 0.5]] * 3)
SMALL = dict(width=16, height=12, lights=2, shadow_resolution=16, ssao_samples=2)


def scene_with(**changes):
    return lambda: ho.Scene(**dict(TRI, **changes))


#: (id, call, exception class, message fragment)
API_CASES = [
    ("load_scene-None", lambda: ho.load_scene(None), ho.ParameterError, "scene path must be a file path"),
    ("load_scene-int", lambda: ho.load_scene(5), ho.ParameterError, "got int"),
    ("load_scene-missing", lambda: ho.load_scene("nope.obj"), ho.InputFileError, "not found"),
    ("load_probe-int", lambda: ho.load_probe(123), ho.ParameterError, "probe path must be a file path"),
    ("load_probe-None", lambda: ho.load_probe(None), ho.ParameterError, "got NoneType"),
    ("load_probe-layout", lambda: ho.load_probe("x.exr", layout="cube"), ho.ParameterError, "layout"),
    ("render-array-probe", lambda: ho.render(SCENE, np.ones((4, 8, 3)), **SMALL), ho.ParameterError,
     "wrap an array in hybridocc.Probe"),
    ("render-progress-int", lambda: ho.render(SCENE, progress=1, **SMALL), ho.ParameterError, "progress must be"),
    ("render-settings-str", lambda: ho.render(SCENE, settings="x"), ho.ParameterError, "settings must be"),
    ("render-ssao-radius-str", lambda: ho.render(SCENE, ssao_radius="1"), ho.ParameterError, "ssao_radius"),
    ("render-unknown-setting", lambda: ho.render(SCENE, wobble=1), ho.ParameterError, "unknown RenderSettings"),
    ("render-width-0", lambda: ho.render(SCENE, width=0), ho.ParameterError, "width"),
    ("render-lights-5000", lambda: ho.render(SCENE, lights=5000), ho.ParameterError, "lights"),
    ("render-seed-negative", lambda: ho.render(SCENE, seed=-1), ho.ParameterError, "seed"),
    ("render-camera-str", lambda: ho.render(SCENE, camera="x", **SMALL), ho.ParameterError, "camera must be"),
    ("render-scene-None", lambda: ho.render(None, **SMALL), ho.ParameterError, "scene (a Scene"),
    ("Camera-eye-str", lambda: ho.Camera(eye="abc", target=(0, 0, 0)), ho.ParameterError, "camera eye"),
    ("Camera-same-points", lambda: ho.Camera(eye=(0, 0, 0), target=(0, 0, 0)), ho.ParameterError, "distinct"),
    ("Camera-fov-180", lambda: ho.Camera(eye=(0, 0, 5), target=(0, 0, 0), fov_y=180), ho.ParameterError, "fov_y"),
    ("Camera-near-far", lambda: ho.Camera(eye=(0, 0, 5), target=(0, 0, 0), near=2, far=1), ho.ParameterError, "far"),
    ("Scene-vertices-str", scene_with(vertices="abc"), ho.SceneError, "vertices must be an array of numbers"),
    ("Scene-faces-str", scene_with(faces="abc"), ho.SceneError, "faces must be an array of numbers"),
    ("Scene-faces-float", scene_with(faces=[[0, 1, 2.5]]), ho.SceneError, "integer vertex indices"),
    ("Scene-index-out-of-range", scene_with(faces=[[0, 1, 3]]), ho.SceneError, "face indices must lie in"),
    ("Scene-nan-vertex", scene_with(vertices=[[0, 0, 0], [np.nan, 0, 0], [0, 0, 1]]), ho.SceneError, "NaN"),
    ("Scene-zero-normals", scene_with(normals=[[0, 0, 0]] * 3), ho.SceneError, "vertex normals are zero"),
    ("Scene-1e30", scene_with(vertices=[[0, 0, 0], [1e30, 0, 0], [0, 0, 1e30]]), ho.SceneError, "coordinates reach"),
    ("Scene-albedo-2", scene_with(albedo=[[2.0, 0, 0]] * 3), ho.SceneError, "albedo must lie in"),
    ("Scene-degenerate", scene_with(vertices=[[0, 0, 0], [1, 0, 0], [2, 0, 0]]), ho.SceneError, "degenerate"),
    ("write_render-None", lambda: ho.write_render(None, "never-written"), ho.ParameterError, "RenderResult"),
    ("frame_bounds-width-0", lambda: ho.frame_bounds(SCENE.bounds, 0, 8), ho.ParameterError, "width"),
    ("frame_bounds-str", lambda: ho.frame_bounds("x"), ho.ParameterError, "bounds"),
    ("frame_bounds-inverted", lambda: ho.frame_bounds([[1, 1, 1], [0, 0, 0]]), ho.ParameterError, "min <= max"),
    ("Probe-negative", lambda: ho.Probe(np.full((8, 16, 3), -1, np.float32), "latlong"), ho.ProbeError, "negative"),
    ("Probe-nan", lambda: ho.Probe(np.full((8, 16, 3), np.nan, np.float32), "latlong"), ho.ProbeError, "NaN"),
    ("uniform_probe-negative", lambda: ho.uniform_probe(-1.0), ho.ParameterError, "uniform radiance"),
    ("default_probe-odd", lambda: ho.default_probe(3), ho.ParameterError, "probe width"),
    ("sample_probe-0", lambda: ho.sample_probe(ho.uniform_probe(1.0, 8), 0), ho.ParameterError, "lights"),
    ("fibonacci-0", lambda: ho.fibonacci_directions(0), ho.ParameterError, ""),
    ("get_animation-int", lambda: ho.get_animation(42), ho.ParameterError, "cannot make an animation"),
    ("verify-no-path", lambda: verify_manifest(None), ho.ParameterError, "manifest must be a file path"),
    ("read_render-missing", lambda: ho.read_render("no-such-folder"), ho.InputFileError, "no-such-folder"),
]


@pytest.mark.parametrize("call, kind, fragment", [pytest.param(c, k, m, id=i) for i, c, k, m in API_CASES])
def test_python_api_raises_the_documented_error_in_one_line(call, kind, fragment, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(kind) as caught:
        call()
    message = str(caught.value)
    assert isinstance(caught.value, ho.HybridoccError) and fragment in message and "\n" not in message, message
    assert os.listdir(tmp_path) == [], "an API call that failed wrote something"


def test_the_table_has_at_least_forty_cases_through_each_door():
    assert len(CLI_CASES) >= 40 and len(API_CASES) >= 40


@pytest.mark.parametrize("camera, probe, fragment", [
    ("0,0,5:10,0,5", None, "covers no pixel"),  # the sphere beside the view
    (None, "black.exr", "zero irradiance"),
], ids=["looking-aside", "all-zero-probe"])
def test_a_legitimately_empty_image_renders_with_one_warning_line(camera, probe, fragment, world, tmp_path, capsys):
    argv = ["render", "sphere", *TINY, "--out", str(tmp_path / "run")]
    if camera:
        argv += ["--camera", camera]
    if probe:
        argv += ["--probe", str(world["files"] / probe)]
    capsys.readouterr()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [l for l in err.strip().splitlines() if l.startswith("hybridocc: warning: ")]
    assert len(err.strip().splitlines()) == 1 and fragment in err
    away = ho.Camera((0.0, 0.0, 5.0), (10.0, 0.0, 5.0), width=SMALL["width"], height=SMALL["height"])
    with pytest.warns(ho.HybridoccWarning, match=fragment):
        ho.render("sphere", None if probe is None else str(world["files"] / probe), camera=away if camera else None,
                  **{k: v for k, v in SMALL.items() if camera is None or k not in ("width", "height")})
