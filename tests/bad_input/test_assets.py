"""Issue 29, slice C: what a mesh file names stays inside its folder, images are bounded before
they are decoded, and malformed or misleading scene files are refused in one line.

Every CLI case exits 2 with one line ``hybridocc: error: ...``, writes nothing and leaves a good
output folder intact; every API case raises an InputFileError / SceneError in one line.
"""
import base64
import json
import os
import shutil
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
from PIL import Image

import hybridocc as ho
import hybridocc.scenes as scenes
from hybridocc.cli import main
from hybridocc.errors import InputFileError, SceneError
import hybridocc.model.scene as scene_module
import hybridocc.model.texture as texture_module
from hybridocc.model.scene import load_scene
from hybridocc.model.texture import Texture

TINY = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]
RED, GREEN, BLUE = (200, 10, 10), (10, 200, 10), (10, 10, 200)
OBJ = "mtllib {mtl}\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3\n"


def png_header(width, height):
    """The first bytes of a PNG that declares ``width`` x ``height`` (signature, IHDR, IEND):
    enough for PIL to read its size, nothing to decode -- no test allocates the pixels."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
            + chunk(b"IEND", b""))


def gltf(folder, name, image):
    """A one-triangle textured .gltf in ``folder`` whose image is ``image`` (a dict: uri, bufferView
    ...); geometry in a data-URI buffer, optionally followed by ``image["_bytes"]``."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    blob = pos.tobytes() + uv.tobytes()
    image = dict(image)
    extra = image.pop("_bytes", b"")
    views = [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 24}]
    if extra:
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(extra)})
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "material": 0}]}],
           "materials": [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
           "textures": [{"source": 0}], "images": [image],
           "buffers": [{"byteLength": len(blob + extra),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob + extra).decode()}],
           "bufferViews": views,
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}]}
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def obj(folder, name, mtl_name, mtl_text=None):
    """A one-triangle OBJ naming ``mtl_name``; the MTL (``mtl_text``) written beside it if given."""
    (folder / name).write_text(OBJ.format(mtl=mtl_name))
    if mtl_text is not None:
        (folder / mtl_name).write_text(mtl_text)
    return folder / name


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """An asset folder of hostile and good files, a folder outside it, and a good render folder."""
    root = tmp_path_factory.mktemp("assets")
    asset, outside = root / "asset", root / "outside"
    asset.mkdir()
    outside.mkdir()
    Image.fromarray(np.full((4, 4, 3), RED, np.uint8)).save(outside / "red.png")
    Image.fromarray(np.full((4, 4, 3), GREEN, np.uint8)).save(asset / "green.png")
    Image.fromarray(np.full((4, 4, 3), BLUE, np.uint8)).save(asset / "my blue.png")  # and no blue.png
    (asset / "huge.png").write_bytes(png_header(11000, 11000))
    (asset / "bomb.png").write_bytes(png_header(40000, 40000))  # beyond PIL's own error limit
    os.symlink(outside / "red.png", asset / "link.png")
    (outside / "x.mtl").write_text("newmtl m\nmap_Kd green.png\n")
    files = {
        "abs.gltf": gltf(asset, "abs.gltf", {"uri": str(outside / "red.png")}),
        "up.gltf": gltf(asset, "up.gltf", {"uri": "../outside/red.png"}),
        "passwd.gltf": gltf(asset, "passwd.gltf", {"uri": "/etc/passwd"}),
        "file-uri.gltf": gltf(asset, "file-uri.gltf", {"uri": "file:///etc/passwd"}),
        "link.gltf": gltf(asset, "link.gltf", {"uri": "link.png"}),
        "good.gltf": gltf(asset, "good.gltf", {"uri": "green.png"}),
        "huge.gltf": gltf(asset, "huge.gltf", {"uri": "huge.png"}),
        "bomb.gltf": gltf(asset, "bomb.gltf", {"uri": "bomb.png"}),
        "huge-data.gltf": gltf(asset, "huge-data.gltf", {
            "uri": "data:image/png;base64," + base64.b64encode(png_header(11000, 11000)).decode()}),
        "huge-view.gltf": gltf(asset, "huge-view.gltf", {"bufferView": 2, "mimeType": "image/png",
                                                         "_bytes": png_header(11000, 11000)}),
        "absmap.obj": obj(asset, "absmap.obj", "absmap.mtl", f"newmtl m\nmap_Kd {outside / 'red.png'}\n"),
        "upmap.obj": obj(asset, "upmap.obj", "upmap.mtl", "newmtl m\nmap_Kd -clamp on ../outside/red.png\n"),
        "outmtl.obj": obj(asset, "outmtl.obj", "../outside/x.mtl"),
        "absmtl.obj": obj(asset, "absmtl.obj", str(outside / "x.mtl")),
        "nomtl.obj": obj(asset, "nomtl.obj", "missing.mtl"),
        "space.obj": obj(asset, "space.obj", "space.mtl", "newmtl m\nmap_Kd my blue.png\n"),
        "hugemap.obj": obj(asset, "hugemap.obj", "hugemap.mtl", "newmtl m\nmap_Kd huge.png\n"),
    }
    good = root / "good"
    assert main(["render", "sphere", *TINY, "--out", str(good)]) == 0
    return {"root": root, "asset": asset, "outside": outside, "good": good, **files}


def snapshot(folder):
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def refuse_in_one_line(argv, fragment, world, tmp_path, capsys, monkeypatch):
    """Run ``argv`` (``render FILE`` ...) with --out a copy of the good folder: exit 2, one line
    holding ``fragment``, the folder intact, nothing written beside it; returns the line."""
    monkeypatch.chdir(tmp_path)
    good = tmp_path / "good"
    shutil.copytree(world["good"], good)
    before, inputs_before = snapshot(good), snapshot(world["asset"])
    capsys.readouterr()
    status = main([*argv, *TINY, "--out", str(good)])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, (status, err)
    assert len(lines) == 1 and lines[0].startswith("hybridocc: error: ") and "Traceback" not in err, err
    assert fragment in lines[0], lines[0]
    assert out == "" and snapshot(good) == before and snapshot(world["asset"]) == inputs_before
    assert sorted(os.listdir(tmp_path)) == ["good"]
    return lines[0]


# --------------------------------------------------------------------------- 4. assets stay inside their folder

OUTSIDE = [  # (file, fragment of the refusal)
    ("abs.gltf", "is an absolute path or URI, refused"),
    ("up.gltf", "'../outside/red.png' (images[0].uri) lies outside the scene file's folder"),
    ("passwd.gltf", "'/etc/passwd' (images[0].uri) is an absolute path or URI"),
    ("file-uri.gltf", "'file:///etc/passwd' (images[0].uri) is an absolute path or URI"),
    ("link.gltf", "'link.png' (images[0].uri) lies outside the scene file's folder"),  # a symlink out
    ("absmap.obj", "(map_Kd of 'm' in absmap.mtl) is an absolute path or URI"),
    ("upmap.obj", "'../outside/red.png' (map_Kd of 'm' in upmap.mtl) lies outside"),
    ("outmtl.obj", "material library '../outside/x.mtl' (mtllib, line 1) lies outside"),
    ("absmtl.obj", "(mtllib, line 1) is an absolute path or URI"),
]


@pytest.mark.parametrize("name, fragment", OUTSIDE, ids=[n for n, _ in OUTSIDE])
def test_an_asset_outside_the_folder_is_refused_by_the_api(name, fragment, world):
    with pytest.raises(InputFileError) as caught:
        load_scene(world[name])
    message = str(caught.value)
    assert fragment in message and "\n" not in message and str(world[name]) in message, message
    assert "--allow-outside-assets" in message


@pytest.mark.parametrize("name, fragment", OUTSIDE[:3] + OUTSIDE[5:6] + OUTSIDE[7:8],
                         ids=[n for n, _ in OUTSIDE[:3] + OUTSIDE[5:6] + OUTSIDE[7:8]])
def test_an_asset_outside_the_folder_is_refused_by_the_cli(name, fragment, world, tmp_path, capsys, monkeypatch):
    refuse_in_one_line(["render", str(world[name])], fragment, world, tmp_path, capsys, monkeypatch)


def test_export_does_not_write_an_outside_texture(world, tmp_path, capsys):
    out = tmp_path / "export"
    assert main(["export", str(world["absmap.obj"]), *TINY, "--out", str(out)]) == 2
    assert not out.exists() and "absolute path" in capsys.readouterr().err


def _red(scene):
    (texture,) = scene.textures
    return np.allclose(texture.image, ho.colour.srgb_to_linear(np.array(RED) / 255.0), atol=1e-6)


@pytest.mark.parametrize("name", ["abs.gltf", "up.gltf", "link.gltf", "absmap.obj", "upmap.obj"])
def test_trusted_files_may_name_assets_outside_their_folder(name, world):
    assert _red(load_scene(world[name], allow_outside_assets=True))
    with scene_module.trusted_assets():
        assert _red(load_scene(world[name]))
    with pytest.raises(InputFileError):  # the policy ends with the block
        load_scene(world[name])
    with scene_module.trusted_assets(False):
        with pytest.raises(InputFileError):
            load_scene(world[name])


def test_a_trusted_material_library_outside_the_folder_is_read(world):
    scene = load_scene(world["outmtl.obj"], allow_outside_assets=True)  # map_Kd: relative to the OBJ's folder
    assert len(scene.textures) == 1


def test_the_cli_opt_in_reads_an_outside_texture(world, tmp_path, capsys):
    """--allow-outside-assets (cli/_options.add_asset_option) enters trusted_assets() around the
    command (cli/__init__.run_args)."""
    out = tmp_path / "run"
    status = main(["render", str(world["abs.gltf"]), *TINY, "--allow-outside-assets", "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    assert (out / "final.png").is_file()


def test_an_asset_that_is_a_fifo_is_refused_without_opening_it(tmp_path):
    """A FIFO named as a texture would block trimesh's read forever: refused from its stat, even
    for a trusted file (subprocess: the code of before hangs)."""
    os.mkfifo(tmp_path / "tex.png")
    path = gltf(tmp_path, "fifo.gltf", {"uri": "tex.png"})
    code = ("import sys, hybridocc as ho\n"
            "try:\n    ho.load_scene(sys.argv[1], allow_outside_assets=True)\n"
            "except ho.InputFileError as e:\n    print(e)\n")
    try:
        run = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("loading a glTF whose texture is a FIFO hangs")
    assert "is not a regular file (a FIFO)" in run.stdout, (run.stdout, run.stderr)


# --------------------------------------------------------------------------- 5. bounded images

@pytest.mark.parametrize("name, fragment", [
    ("huge.gltf", "'huge.png' (images[0].uri) is 11000 x 11000 pixels, more than the 67108864"),
    ("bomb.gltf", "'bomb.png' (images[0].uri) declares 1600000000 pixels, more than the 67108864"),
    ("huge-data.gltf", "texture image images[0] is 11000 x 11000 pixels"),
    ("huge-view.gltf", "texture image images[0] is 11000 x 11000 pixels"),
    ("hugemap.obj", "'huge.png' (map_Kd of 'm' in hugemap.mtl) is 11000 x 11000 pixels"),
])
def test_an_image_beyond_the_pixel_budget_is_refused_from_its_header(name, fragment, world, recwarn):
    with pytest.raises(InputFileError) as caught:
        load_scene(world[name])
    message = str(caught.value)
    assert fragment in message and "refused before decoding" in message and "\n" not in message, message
    assert not [w for w in recwarn if "DecompressionBomb" in type(w.message).__name__], "PIL's warning leaked"


def test_a_real_11000_square_png_is_refused_fast(tmp_path, capsys):
    """The issue's case: a 11000 x 11000 PNG of a few hundred KB took 45 s and 5.4 GB."""
    Image.new("1", (11000, 11000)).save(tmp_path / "big.png")  # 15 MB in memory, about 40 KB on disk
    path = gltf(tmp_path, "big.gltf", {"uri": "big.png"})
    start = time.perf_counter()
    assert main(["render", str(path), *TINY, "--out", str(tmp_path / "run")]) == 2
    assert time.perf_counter() - start < 10
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "11000 x 11000 pixels" in err and "DecompressionBomb" not in err
    assert not (tmp_path / "run").exists()


def test_a_texture_array_beyond_the_budget_is_refused_before_it_is_copied():
    side = int(texture_module.MAX_TEXTURE_PIXELS ** 0.5) + 1
    image = np.broadcast_to(np.float32(0.5), (side, side, 3))  # no memory behind it
    with pytest.raises(SceneError, match="exceeds the limit of 67108864"):
        Texture(image)


def test_a_probe_header_declaring_a_huge_size_is_refused_before_decoding(tmp_path, capsys):
    pytest.importorskip("cv2")
    cases = {"huge.hdr": b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 20000 +X 40000\n" + bytes(64),
             "huge.pfm": b"PF\n40000 20000\n-1.0\n" + bytes(64)}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        start = time.perf_counter()
        with pytest.raises(InputFileError) as caught:
            ho.load_probe(tmp_path / name)
        assert time.perf_counter() - start < 5
        message = str(caught.value)
        assert "40000 x 20000 pixels" in message and "refused before decoding" in message, message
        assert main(["render", "sphere", *TINY, "--probe", str(tmp_path / name), "--out", str(tmp_path / "r")]) == 2
        assert "refused before decoding" in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_a_truncated_pfm_is_named_as_such(tmp_path):
    (tmp_path / "short.pfm").write_bytes(b"PF\n64 32\n-1.0\n" + bytes(100))
    with pytest.raises(InputFileError, match="the file holds 114 bytes"):
        ho.load_probe(tmp_path / "short.pfm")


# --------------------------------------------------------------------------- 7. scene-file messages

def _good_doc(world):
    return json.loads(world["good.gltf"].read_text())


MALFORMED = [  # (id, change to the good glTF, fragment)
    ("baseColorTexture-5", lambda d: d["materials"][0]["pbrMetallicRoughness"].update(baseColorTexture=5),
     "glTF materials[0].pbrMetallicRoughness.baseColorTexture must be an object, got 5"),
    ("material-str", lambda d: d["materials"].__setitem__(0, "x"), "glTF materials[0] must be an object"),
    ("node-str", lambda d: d["nodes"].__setitem__(0, "x"), "glTF nodes[0] must be an object"),
    ("matrix-2", lambda d: d["nodes"][0].update(matrix=[1, 2]), "glTF nodes[0].matrix must be an array of 16 numbers"),
    ("textures-int", lambda d: d.update(textures=5), "glTF textures must be an array, got 5"),
    ("sampler-str", lambda d: d["textures"][0].update(sampler="x"), "glTF textures[0].sampler must be an integer"),
    ("index-str", lambda d: d["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"].update(index="x"),
     "baseColorTexture.index must be an integer"),
    ("mesh-index", lambda d: d["nodes"][0].update(mesh=7), "glTF nodes[0].mesh must be an index into meshes"),
    ("scene-nodes-int", lambda d: d["scenes"][0].update(nodes=5), "glTF scenes[0].nodes must be an array"),
    ("extensions-int", lambda d: d.update(extensionsUsed=5), "glTF extensionsUsed must be an array"),
    ("count-1e9", lambda d: d["accessors"][0].update(count=10 ** 9), "accessors[0] must be within the 36 bytes"),
    ("alpha-int", lambda d: d["materials"][0].update(alphaMode=5), "glTF materials[0].alphaMode must be a string"),
]


@pytest.mark.parametrize("change, fragment", [pytest.param(c, f, id=i) for i, c, f in MALFORMED])
def test_malformed_gltf_is_named_by_its_json_path(change, fragment, world, tmp_path, capsys, monkeypatch):
    doc = _good_doc(world)
    change(doc)
    path = world["asset"] / f"bad-{abs(hash(fragment))}.gltf"
    path.write_text(json.dumps(doc))
    try:
        with pytest.raises(InputFileError) as caught:
            load_scene(path)
        message = str(caught.value)
        assert fragment in message and "\n" not in message and "object has no attribute" not in message, message
        refuse_in_one_line(["render", str(path)], fragment, world, tmp_path, capsys, monkeypatch)
    finally:
        path.unlink()


def test_a_glb_shorter_than_its_header_is_named(tmp_path):
    (tmp_path / "g.glb").write_bytes(b"glTF" + struct.pack("<II", 2, 12))  # "not enough values to unpack"
    with pytest.raises(InputFileError, match="the GLB file ends inside its header"):
        load_scene(tmp_path / "g.glb")


@pytest.mark.parametrize("path, fragment", [("/tmp", "is a directory"), ("/dev/zero", "is not a regular file")])
def test_a_scene_that_is_not_a_file_says_what_it_is(path, fragment, world, tmp_path, capsys, monkeypatch):
    with pytest.raises(InputFileError, match=fragment):
        load_scene(path)
    refuse_in_one_line(["render", path], fragment, world, tmp_path, capsys, monkeypatch)


def test_an_unknown_scene_name_lists_the_built_in_ones(world, tmp_path, capsys, monkeypatch):
    line = refuse_in_one_line(["render", "bunny"], "scene file not found: bunny", world, tmp_path, capsys,
                              monkeypatch)
    assert "default, sphere, plane, fins" in line


def test_a_missing_material_library_is_refused(world, tmp_path, capsys, monkeypatch):
    with pytest.raises(InputFileError, match=r"material library 'missing.mtl' \(mtllib, line 1\) not found"):
        load_scene(world["nomtl.obj"])
    refuse_in_one_line(["render", str(world["nomtl.obj"])], "not found", world, tmp_path, capsys, monkeypatch)


def test_a_texture_file_name_with_a_space_is_read(world):
    (texture,) = load_scene(world["space.obj"]).textures
    assert np.allclose(texture.image, ho.colour.srgb_to_linear(np.array(BLUE) / 255.0), atol=1e-6)


TRI = dict(faces=[[0, 1, 2]], normals=[[0, 1, 0]] * 3, albedo=[[0.5, 0.5, 0.5]] * 3)


@pytest.mark.parametrize("field, value", [
    ("vertices", np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1]], complex) + 1j),
    ("vertices", [[0, 0, 0], [1 + 2j, 0, 0], [0, 0, 1]]),
    ("normals", np.array([[0, 1, 0]] * 3, complex)),
    ("albedo", np.array([[0.5, 0.5, 0.5]] * 3, complex)),
])
def test_complex_arrays_are_refused(field, value):
    arrays = dict(TRI, vertices=[[0, 0, 0], [1, 0, 0], [0, 0, 1]])
    arrays[field] = value
    with pytest.raises(SceneError, match=f"{field} must be real numbers, got complex"):
        ho.Scene(**arrays)


@pytest.mark.parametrize("scale", [1e-19, 1e-25, 1e-30])
def test_a_scene_too_small_for_float32_is_refused(scale, tmp_path, capsys):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1]]) * scale
    with pytest.raises(SceneError, match="its bounding box spans only .* below the supported 1e-18"):
        ho.Scene(vertices=vertices, **TRI)
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in vertices]
    (tmp_path / "tiny.obj").write_text("".join(lines) + "f 1 2 3\n")
    assert main(["render", str(tmp_path / "tiny.obj"), *TINY, "--out", str(tmp_path / "run")]) == 2
    assert "below the supported 1e-18" in capsys.readouterr().err and not (tmp_path / "run").exists()


@pytest.mark.parametrize("scale", [1e-12, 1e-15, 1e-18])
def test_a_small_scene_the_kernels_can_hold_renders_as_at_unit_scale(scale):
    """Down to MIN_EXTENT the image is the unit-scale one: covered pixels, lit and shadowed alike
    (the scene framed automatically: model.camera.frame_bounds must not floor the distance)."""
    base = scenes.sphere_scene()
    small = ho.Scene(base.vertices.astype(np.float64) * scale, base.faces, base.normals, base.albedo, "small")
    settings = dict(width=32, height=24, lights=2, shadow_resolution=32, ssao_samples=2)
    unit, tiny = ho.render(base, **settings), ho.render(small, **settings)
    assert (tiny.buffers["triangle_id"] >= 0).sum() == (unit.buffers["triangle_id"] >= 0).sum()
    assert abs(float(tiny.buffers["visibility"].mean()) - float(unit.buffers["visibility"].mean())) < 1e-3


def test_a_changed_texture_is_named_as_a_texture(tmp_path):
    """The scene description records the textures' own digest beside the geometry's, so that a
    changed texture file reads as such (oracle.reproducibility compares it first)."""
    Image.fromarray(np.full((4, 4, 3), GREEN, np.uint8)).save(tmp_path / "green.png")
    path = gltf(tmp_path, "t.gltf", {"uri": "green.png"})
    from hybridocc.inputs import resolve_scene

    first = resolve_scene(str(path))[1]
    Image.fromarray(np.full((4, 4, 3), RED, np.uint8)).save(tmp_path / "green.png")
    second = resolve_scene(str(path))[1]
    assert first["file_sha256"] == second["file_sha256"]
    assert first["textures_sha256"] != second["textures_sha256"]
    assert "textures_sha256" not in resolve_scene("sphere")[1]


def test_render_verify_names_a_changed_texture_not_the_geometry(tmp_path, capsys):
    """The issue's case end to end: a render of a textured glTF, its texture file changed, then
    ``render --verify`` (HEAD: "the scene's geometry differs from the one recorded")."""
    Image.fromarray(np.full((4, 4, 3), GREEN, np.uint8)).save(tmp_path / "green.png")
    path = gltf(tmp_path, "t.gltf", {"uri": "green.png"})
    small = ["--width", "16", "--height", "12", "--lights", "2", "--shadow-res", "16", "--ssao-samples", "2",
             "--quiet"]
    assert main(["render", str(path), *small, "--out", str(tmp_path / "run")]) == 0
    Image.fromarray(np.full((4, 4, 3), RED, np.uint8)).save(tmp_path / "green.png")
    capsys.readouterr()
    assert main(["render", "--verify", str(tmp_path / "run" / "manifest.json")]) == 1
    out = capsys.readouterr()
    report = out.out + out.err
    assert "the scene's textures differ from the ones recorded" in report, report
    assert "geometry differs" not in report, report


def test_an_exr_probe_declaring_a_huge_data_window_is_refused_from_its_header(tmp_path):
    """(A guard, already true before: io.exr reads the data window from the header first.)"""
    from hybridocc.io import write_exr_channels

    plane = np.ones((8, 16), np.float32)
    write_exr_channels(tmp_path / "p.exr", {"R": plane, "G": plane, "B": plane}, compression="none")
    data = bytearray((tmp_path / "p.exr").read_bytes())
    at = data.index(b"dataWindow\0box2i\0") + len(b"dataWindow\0box2i\0") + 4
    data[at + 8:at + 16] = struct.pack("<ii", 39999, 19999)  # xMax, yMax: 40000 x 20000
    (tmp_path / "huge.exr").write_bytes(bytes(data))
    start = time.perf_counter()
    with pytest.raises(InputFileError, match="data window 40000 x 20000 is corrupt or larger than"):
        ho.load_probe(tmp_path / "huge.exr")
    assert time.perf_counter() - start < 5
