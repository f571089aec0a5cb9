"""Animations: frames equal standalone renders, the light list is sampled once, non-manifold
meshes render, mesh sequences check their topology, and the ``animate`` command's files."""
import json
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import trimesh

import hybridocc as ho
from hybridocc import animation as anim
from hybridocc import cli
from hybridocc.animation.builtin import BUILTIN_ANIMATIONS, banner_mesh, tube_mesh
from hybridocc.errors import HybridoccError, InputFileError, ParameterError, SceneError
from hybridocc.io import buffer_digest, read_exr
from hybridocc.pipeline import LAYERS, RenderSettings

SMALL = RenderSettings(width=64, height=48, lights=8, shadow_resolution=64, ssao_samples=8)
SMALL_ARGS = ["--width", "64", "--height", "48", "--lights", "8", "--shadow-res", "64", "--ssao-samples", "8",
              "--quiet"]


def animate_main(argv):
    """``hybridocc animate`` through the command line's main."""
    return cli.main(argv)


def same_bits(a, b):
    return all(a.buffers[name].tobytes() == b.buffers[name].tobytes() for name in LAYERS)


@pytest.fixture(scope="module")
def flag_frames():
    flag = BUILTIN_ANIMATIONS["flag"]()
    return flag, anim.render_animation(flag, frames=[0, 5, 11], settings=SMALL)


# --------------------------------------------------------------------------- rendering


def test_frame_k_is_bit_identical_to_a_standalone_render_of_pose_k(flag_frames):
    flag, results = flag_frames
    lights = ho.sample_probe(ho.default_probe(), SMALL.lights)
    camera = anim.animation_camera(flag, [0, 5, 11], width=64, height=48)
    radius = 0.03 * float(np.linalg.norm(np.ptp(flag.bounds([0, 5, 11]), axis=0)))
    fresh = BUILTIN_ANIMATIONS["flag"]()  # a new instance: the pose depends on nothing but k
    for k, result in zip((0, 5, 11), results):
        assert result.inputs["animation"]["frame"] == k and result.inputs["animation"]["time_s"] == k / 24
        assert result.camera == camera  # one camera, framed on the union of the frames' boxes
        assert result.lights.directions.tobytes() == lights.directions.tobytes()
        assert result.settings == replace(SMALL, ssao_radius=result.settings.ssao_radius)
        alone = ho.render(fresh.frame(k), light_list=lights, camera=camera, settings=result.settings)
        assert same_bits(result, alone), k
        for name, array in result.buffers.items():
            assert np.isfinite(array).all(), (k, name)
    # the animation moves, and the SSAO radius is one value for all frames
    assert len({buffer_digest(r["final"]) for r in results}) == 3
    assert len({r.settings.ssao_radius for r in results}) == 1
    assert results[0].settings.ssao_radius == pytest.approx(radius, rel=1e-12)


def test_a_frame_with_its_background_is_a_standalone_render_of_its_pose_with_the_probe_shown():
    """The background comes from the probe the lights were sampled from, turned once (a double
    turn would show another part of the sky)."""
    settings = replace(SMALL, background=True, probe_rotation=30.0)
    flag = BUILTIN_ANIMATIONS["flag"]()
    texel = np.arange(1, 16 * 32 + 1, dtype=np.float32).reshape(16, 32) / 512  # every texel its own value
    probe = ho.Probe(np.repeat(texel[..., None], 3, axis=2))
    (result,) = anim.render_animation(flag, probe, frames=[5], settings=settings)
    alone = ho.render(BUILTIN_ANIMATIONS["flag"]().frame(5), probe, camera=result.camera, settings=result.settings)
    assert same_bits(result, alone)
    assert result["background"].tobytes() == alone["background"].tobytes()
    seen = result["triangle_id"] >= 0
    assert seen.any() and (~seen).any()
    assert np.all(result["background"][seen] == 0) and np.all(result["background"][~seen].sum(axis=-1) > 0)
    assert result.inputs["probe"]["rotation_deg"] == 30.0
    with pytest.raises(ParameterError, match="background needs a probe"):
        anim.iter_render_animation(flag, frames=[0], settings=settings, light_list=result.lights)
    # with the user's lights and the probe to show, the same frame
    (given,) = anim.render_animation(flag, probe, frames=[5], settings=result.settings, light_list=result.lights,
                                     camera=result.camera)
    assert same_bits(given, result) and given["background"].tobytes() == result["background"].tobytes()


def test_an_animation_reads_its_probe_file_once_and_never_copies_it(tmp_path, monkeypatch):
    """The lights and every frame's background come from one read of the file; each frame's
    render turns the probe without copying or hashing its radiance again."""
    from hybridocc import inputs
    from hybridocc.model.probe import save_probe

    path = tmp_path / "sky.exr"
    save_probe(path, ho.default_probe(64))
    reads, loaded = [], inputs.load_probe

    def counted(*args, **kwargs):
        reads.append(args)
        return loaded(*args, **kwargs)

    monkeypatch.setattr(inputs, "load_probe", counted)
    settings = replace(SMALL, background=True, probe_rotation=45.0)
    results = anim.render_animation("flag", str(path), frames=3, settings=settings)
    assert len(reads) == 1
    assert all(r.inputs["probe"]["absolute_path"] == str(path) for r in results)
    probe = ho.default_probe(64)
    turned = probe.rotated(45.0).rotated(-10.0)
    assert turned.radiance is probe.radiance and not turned.radiance.flags.writeable
    assert turned.rotation == 35.0 and turned.radiance_digest() == probe.radiance_digest()


def test_frames_carry_no_state_so_order_and_subset_do_not_matter(flag_frames):
    flag, results = flag_frames
    settings = results[0].settings  # ssao_radius resolved
    again = anim.render_animation(flag, frames=[11, 0], settings=settings, camera=results[0].camera)
    assert same_bits(again[0], results[2]) and same_bits(again[1], results[0])


def test_the_light_list_is_sampled_once_and_render_never_samples(monkeypatch):
    import hybridocc.inputs

    calls = []
    real = hybridocc.inputs.sample_probe

    def counting(probe, n):  # every light list of the library is sampled here (inputs.resolve_lights)
        calls.append(n)
        return real(probe, n)

    monkeypatch.setattr(hybridocc.inputs, "sample_probe", counting)
    results = anim.render_animation("tube", frames=3, settings=SMALL)
    assert calls == [SMALL.lights]  # once for the animation, never in the three renders
    assert len(results) == 3 and all(r.lights is results[0].lights for r in results)
    assert results[0].inputs["probe"]["source"] == "builtin:default"
    assert set(results[0].timings) >= {"pose", "gbuffer", "global", "local"}


def non_manifold_object(**kwargs):
    """Open edges, an edge with three triangles, a duplicated face, a T-junction, zero-area faces."""
    v = np.array([
        [-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0],  # 0-3 ground quad (open edges)
        [-0.4, 0.3, -0.2], [0.4, 0.3, -0.2], [0.0, 0.9, -0.2], [0.0, 0.6, 0.4],  # 4-7 fin: edge 4-5 has 3 faces
        [0.0, 0.3, -0.2],  # 8: T-junction, on the middle of edge 4-5
        [0.2, 0.5, 0.3], [0.3, 0.6, 0.4], [0.4, 0.7, 0.5],  # 9-11 collinear: zero area
        [0.6, 0.4, 0.0], [0.6, 0.8, 0.0], [0.9, 0.4, 0.3],  # 12-14 a lone triangle, duplicated below
    ])
    f = np.array([
        [0, 2, 1], [0, 3, 2],
        [4, 5, 6], [4, 5, 7], [4, 8, 6], [8, 5, 6],  # edge 4-5 in faces 2, 3 and split by vertex 8 in 4-5
        [9, 10, 11], [7, 7, 6],  # zero-area: collinear, repeated index
        [12, 13, 14], [12, 13, 14], [14, 13, 12],  # duplicated (and flipped) faces
    ])
    return anim.AnimatedObject(v, f, (0.7, 0.6, 0.5), name="broken", **kwargs)


def test_a_non_manifold_deforming_mesh_renders_with_no_error_and_no_nan():
    def wobble(t, v):
        out = v.copy()
        out[4:, 1] += 0.2 * np.sin(2.0 * np.pi * t + v[4:, 0])
        return out

    broken = anim.ObjectAnimation([non_manifold_object(deform=wobble,
                                                       motion=lambda t: anim.rotation_matrix((0, 1, 0), t))],
                                  name="broken", frame_count=3, fps=4)
    for result in anim.render_animation(broken, settings=SMALL):
        assert (result["triangle_id"] >= 0).mean() > 0.1
        for name, array in result.buffers.items():
            assert np.isfinite(array).all(), name
        assert ((result["ao"] >= 0) & (result["ao"] <= 1)).all()


def test_builtin_deforming_objects_are_open_and_non_manifold():
    faces, u, w, pane = banner_mesh(8, 4)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 3).sum() == 4  # the shared hoist column: 4 edges of 3 triangles each
    assert (counts == 1).any()  # open borders
    faces, s, phi = tube_mesh(6, 8)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 1).sum() == 2 * 8  # both ends of the tube are open
    for name, builder in BUILTIN_ANIMATIONS.items():
        a = builder()
        assert a.default_frames == 48 and a.frame(0).triangle_count == a.frame(30).triangle_count
        np.testing.assert_array_equal(a.frame(0).faces, a.frame(30).faces)
        assert not np.array_equal(a.frame(0).vertices, a.frame(6).vertices), name


def test_rigid_motion_moves_normals_with_the_object():
    box = trimesh.creation.box((1.0, 2.0, 0.5))
    rotation = anim.compose(anim.translation_matrix((1.0, 2.0, 3.0)), anim.rotation_matrix((1, 2, 3), 0.7))
    obj = anim.AnimatedObject.from_trimesh(box, (0.5, 0.5, 0.5), crease_degrees=30, motion=lambda t: rotation)
    vertices, normals = obj.pose(0.0)
    np.testing.assert_allclose(vertices, obj.vertices @ rotation[:3, :3].T + rotation[:3, 3], atol=1e-12)
    np.testing.assert_allclose(normals, obj.normals @ rotation[:3, :3].T, atol=1e-6)


def test_bad_animations_and_frames_are_refused():
    obj = non_manifold_object()
    with pytest.raises(ParameterError, match="affine"):
        anim.AnimatedObject(obj.vertices, obj.faces, motion=lambda t: np.ones((4, 4))).pose(0.0)
    with pytest.raises(SceneError, match="topology"):
        anim.AnimatedObject(obj.vertices, obj.faces, deform=lambda t, v: v[:-1]).pose(0.0)
    with pytest.raises(SceneError, match="NaN"):
        anim.AnimatedObject(obj.vertices, obj.faces, deform=lambda t, v: v * np.nan).pose(0.0)
    unbounded = anim.ObjectAnimation([obj])
    with pytest.raises(ParameterError, match="unbounded"):
        unbounded.frame_indices(None)
    bounded = anim.ObjectAnimation([obj], frame_count=3)
    for frames, message in ((0, ">= 1"), ([1, 1], "twice"), ([3], "has 3 frames"), ([-1], ">= 0"), ([], "empty")):
        with pytest.raises(ParameterError, match=message):
            bounded.frame_indices(frames)
    with pytest.raises(ParameterError, match="fps"):
        anim.ObjectAnimation([obj], fps=0)


# --------------------------------------------------------------------------- mesh sequences


def export_frames(tmp_path, animation, names, frames):
    paths = []
    for name, k in zip(names, frames):
        scene = animation.frame(k)
        path = tmp_path / name
        trimesh.Trimesh(scene.vertices, scene.faces, process=False).export(path)
        paths.append(path)
    return paths


def test_a_mesh_sequence_plays_its_files_in_natural_order(tmp_path):
    tube = BUILTIN_ANIMATIONS["tube"]()
    export_frames(tmp_path, tube, ["f10.ply", "f2.ply", "f1.ply"], [2, 1, 0])
    seq = anim.load_mesh_sequence(str(tmp_path / "f*.ply"), fps=12)
    assert seq.frame_count == 3 and [p.rsplit("/", 1)[-1] for p in seq.sources] == ["f1.ply", "f2.ply", "f10.ply"]
    for k in range(3):
        scene = seq.frame(k)
        np.testing.assert_array_equal(scene.vertices, ho.load_scene(seq.sources[k], crease_angle=180).vertices)
        np.testing.assert_array_equal(scene.vertices, tube.frame(k).vertices)
    results = anim.render_animation(seq, frames=[1], settings=SMALL)
    alone = ho.render(ho.load_scene(seq.sources[1], crease_angle=180), light_list=results[0].lights, camera=results[0].camera,
                      settings=results[0].settings)
    assert same_bits(results[0], alone) and results[0].inputs["animation"]["file"] == seq.sources[1]
    scenes = anim.MeshSequence([tube.frame(0), tube.frame(1)], fps=24)  # in-memory frames work too
    assert scenes.frame(1) is not None and scenes.name == "tube"


def test_a_mesh_sequence_rejects_a_different_topology(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=1)
    sphere.export(tmp_path / "a.ply")
    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "b.ply")
    with pytest.raises(SceneError, match=r"b\.ply has 162 vertices and 320 faces but .*a\.ply has 42 vertices "
                                         r"and 80 faces"):
        anim.load_mesh_sequence([tmp_path / "a.ply", tmp_path / "b.ply"])
    trimesh.Trimesh(sphere.vertices, sphere.faces[::-1], process=False).export(tmp_path / "c.ply")
    with pytest.raises(SceneError, match="different face indices"):
        anim.load_mesh_sequence([tmp_path / "a.ply", tmp_path / "c.ply"])
    with pytest.raises(InputFileError, match="no mesh files match"):
        anim.load_mesh_sequence(str(tmp_path / "nothing*.obj"))
    with pytest.raises(InputFileError, match="not found"):
        anim.load_mesh_sequence([tmp_path / "a.ply", tmp_path / "missing.ply"])


def morph_gltf(path):
    """A one-triangle glTF with a morph target and an animation channel on its weights."""
    import base64

    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    target = np.array([[0, 0, 1]] * 3, np.float32)
    blob = pos.tobytes() + target.tobytes() + np.array([0, 1, 2, 0], np.uint16).tobytes()
    gltf = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 2, "targets": [{"POSITION": 1}]}]}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 72, "byteLength": 6}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]},
                      {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
        "animations": [{"channels": [], "samplers": []}],
    }
    path.write_text(json.dumps(gltf))
    return path


def test_gltf_animations_and_morph_targets_are_refused_not_dropped(tmp_path):
    path = morph_gltf(tmp_path / "morph.gltf")
    assert ho.load_scene(path).triangle_count == 1  # trimesh reads the rest pose and drops the rest
    with pytest.raises(InputFileError, match="animation.*morph targets are not supported"):
        anim.load_mesh_sequence([path])


# --------------------------------------------------------------------------- command line


def test_animate_writes_every_frame_the_gif_and_the_manifest(tmp_path):
    out = tmp_path / "anim"
    assert animate_main(["animate", "flag", *SMALL_ARGS, "--frames", "3", "--fps", "12", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["animation.json", "frame_0000", "frame_0001", "frame_0002",
                                                     "preview.gif"]
    manifest = json.loads((out / "animation.json").read_text())
    assert manifest["frame_count"] == 3 and manifest["fps"] == 12 and manifest["name"] == "flag"
    assert manifest["preview"]["frame_duration_ms"] == 80 and manifest["lights"]["count"] == 8
    for k, entry in enumerate(manifest["frames"]):
        frame_dir = out / entry["dir"]
        assert sorted(p.name for p in frame_dir.iterdir()) == ["buffers.exr", "final.png", "manifest.json"]
        layers = read_exr(frame_dir / "buffers.exr")
        assert buffer_digest(layers["final"]) == entry["final_sha256"]
        frame_manifest = json.loads((frame_dir / "manifest.json").read_text())
        assert frame_manifest["inputs"]["animation"]["frame"] == k
        assert frame_manifest["camera"]["eye"] == manifest["camera"]["eye"]
    import imageio.v3 as iio

    gif = iio.imread(out / "preview.gif", index=None)
    assert gif.shape == (3, 48, 64, 3)


def srgb8(x):
    """The sRGB OETF (IEC 61966-2-1) of linear values in [0, 1], to 8 bits."""
    x = np.asarray(x, np.float64)
    return np.round(255 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055))


def test_animate_exposure_and_background_reach_every_frame_and_the_gif(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "shown"
    assert animate_main(["animate", "flag", *SMALL_ARGS, "--frames", "2", "--background", "--exposure", "1.5",
                         "--out", str(out)]) == 0
    manifest = json.loads((out / "animation.json").read_text())
    assert manifest["preview"]["operator"] == "clamp-srgb" and manifest["preview"]["exposure_ev"] == 1.5
    gif = iio.imread(out / "preview.gif", index=None)
    for k, entry in enumerate(manifest["frames"]):
        frame_dir = out / entry["dir"]
        layers = read_exr(frame_dir / "buffers.exr")
        seen = layers["triangle_id"] >= 0
        assert (~seen).any() and np.all(layers["background"][seen] == 0)
        png = iio.imread(frame_dir / "final.png").astype(int)
        # Mitsuba's film at +1.5 EV: radiance x 2^1.5, clipped, sRGB-encoded; the sky shows in it
        radiance = layers["final"] + layers["background"]
        assert np.abs(png - srgb8(np.clip(radiance * 2 ** 1.5, 0, 1))).max() <= 1
        assert png[~seen].mean() > 20
        assert json.loads((frame_dir / "manifest.json").read_text())["preview"] == {
            "operator": "clamp-srgb", "exposure_ev": 1.5}
        # the GIF shows the same images, up to its 256-colour palette
        assert np.abs(gif[k].astype(int) - png).mean() < 3

    auto = tmp_path / "auto"
    assert animate_main(["animate", "flag", *SMALL_ARGS, "--frames", "2", "--exposure", "auto",
                         "--out", str(auto)]) == 0
    manifest = json.loads((auto / "animation.json").read_text())
    final = read_exr(auto / "frame_0000" / "buffers.exr")["final"].astype(np.float64)
    luminance = final @ np.array([0.2126, 0.7152, 0.0722])
    positive = np.sort(luminance[luminance > 0])
    assert manifest["preview"]["operator"] == "auto-reinhard"
    # ONE scale for the GIF: the first frame's median luminance to 0.18
    assert manifest["preview"]["exposure_scale"] == pytest.approx(0.18 / positive[(positive.size - 1) // 2],
                                                                  rel=1e-12)
    for entry in manifest["frames"]:
        assert json.loads((auto / entry["dir"] / "manifest.json").read_text())["preview"]["operator"] == \
            "auto-reinhard"


def test_an_automatic_gif_has_one_scale_the_first_frames_while_each_png_has_its_own(tmp_path):
    import imageio.v3 as iio

    first, second = anim.render_animation("flag", frames=[0, 1], settings=SMALL)
    second.buffers["final"] = second.buffers["final"] * np.float32(4)  # two EV brighter
    manifest = ho.write_animation([first, second], tmp_path / "a", exposure=None)
    scale = manifest["preview"]["exposure_scale"]
    gif = iio.imread(tmp_path / "a" / "preview.gif", index=None).astype(int)
    pngs = [iio.imread(tmp_path / "a" / entry["dir"] / "final.png").astype(int) for entry in manifest["frames"]]
    for k, result in enumerate((first, second)):
        # the extended Reinhard curve, white 4 (docs/output_format.md), at the first frame's scale
        x = np.maximum(result["final"].astype(np.float64), 0) * scale
        assert np.abs(gif[k] - srgb8(np.clip(x * (1 + x / 16) / (1 + x), 0, 1))).mean() < 3
    assert gif[1].mean() > 1.4 * gif[0].mean()  # one scale: the brighter frame shows brighter
    assert np.abs(pngs[1] - pngs[0]).mean() < 3  # each final.png auto-exposed on its own


@pytest.mark.parametrize("scenes, options, message", [
    (["nosuch"], [], "neither a built-in animation"),
    (["missing.obj"], [], "scene file not found"),
    (["nomatch/*.obj"], [], "no mesh files match"),
    (["flag"], ["--frames", "0"], "frames must be >= 1"),
    (["flag"], ["--fps", "0"], "fps"),
    (["flag"], ["--lights", "0"], "lights"),
    (["flag"], ["--ssao-samples", "5"], "even"),
    (["flag"], ["--width", "-3"], "width"),
    (["flag", "tube"], [], "cannot be mixed"),
    (["flag"], ["--probe", "missing.exr"], "missing.exr"),
    (["a.ply", "b.ply"], [], "same topology"),
    (["a.ply"], ["--frames", "2"], "has 1 frame "),
    (["flag"], ["--width", "16384", "--height", "16384", "--shadow-res", "8192", "--lights", "4096"], "GiB"),
])
def test_bad_input_prints_one_line_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys, scenes, options,
                                                              message):
    monkeypatch.chdir(tmp_path)
    trimesh.creation.icosphere(subdivisions=1).export(tmp_path / "a.ply")
    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "b.ply")
    out = tmp_path / "never"
    assert animate_main(["animate", *scenes, *SMALL_ARGS, "--frames", "1", *options, "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hybridocc: error:") and message in lines[0], lines
    assert not out.exists()


def test_an_output_path_that_is_a_file_is_refused_before_rendering(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert animate_main(["animate", "flag", *SMALL_ARGS, "--frames", "1", "--out", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err and target.read_text() == "x"


def test_animate_help_and_a_subprocess_error_are_one_line(tmp_path):
    command = [sys.executable, "-m", "hybridocc.cli"]
    result = subprocess.run([*command, "animate", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    for option in ("--frames", "--fps", "--preview", "--probe", "--lights", "--shadow-res", "--ssao-samples",
                   "--out", "flag", "tube"):
        assert option in result.stdout, option
    result = subprocess.run([*command, "animate", "nosuch.obj", "--quiet", "--out", str(tmp_path / "x")],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "x").exists()


def test_write_animation_writes_nothing_when_a_later_frame_fails(tmp_path):
    """The folder is published whole (docs/output_format.md): a failure at frame 1 leaves no
    frame_0000/ of this run, and an earlier run's folder as it was."""
    results = anim.iter_render_animation("flag", frames=2, settings=SMALL)

    def failing():
        yield next(results)
        raise HybridoccError("frame 1 went wrong")

    with pytest.raises(HybridoccError, match="went wrong"):
        ho.write_animation(failing(), tmp_path / "out")
    assert not (tmp_path / "out").exists() and os.listdir(tmp_path) == []
    with pytest.raises(ParameterError, match="no frames"):
        ho.write_animation(iter(()), tmp_path / "empty")
    assert not (tmp_path / "empty").exists()


def test_frame_manifests_say_how_to_rebuild_the_frame(tmp_path, flag_frames):
    flag, results = flag_frames
    info = results[1].inputs["animation"]
    assert info["source"] is None  # made by the builder directly: in memory
    with pytest.raises(InputFileError, match="in-memory"):
        anim.frame_from_inputs(results[1].inputs)
    named = anim.get_animation("flag")
    assert named.source == "builtin:flag"
    result = anim.render_animation(named, frames=[5], settings=SMALL)[0]
    rebuilt = anim.frame_from_inputs(json.loads(json.dumps(result.inputs)))  # survives the manifest's JSON
    np.testing.assert_array_equal(rebuilt.vertices, named.frame(5).vertices)
    np.testing.assert_array_equal(rebuilt.normals, named.frame(5).normals)


def test_a_mesh_sequence_frame_directory_verifies_like_a_standalone_render(tmp_path, monkeypatch):
    from hybridocc.oracle.reproducibility import verify_manifest

    monkeypatch.chdir(tmp_path)
    tube = BUILTIN_ANIMATIONS["tube"]()
    export_frames(tmp_path, tube, ["t0.ply", "t1.ply"], [0, 3])
    seq = anim.load_mesh_sequence("t*.ply")
    ho.write_animation(anim.iter_render_animation(seq, settings=SMALL), "out", preview="none")
    manifest = json.loads((tmp_path / "out" / "animation.json").read_text())
    assert manifest["preview"] is None and not (tmp_path / "out" / "preview.gif").exists()
    frame = json.loads((tmp_path / "out" / "frame_0001" / "manifest.json").read_text())
    assert frame["inputs"]["scene"]["source"] == "t1.ply" and frame["inputs"]["scene"]["file_sha256"]
    report = verify_manifest(tmp_path / "out" / "frame_0001" / "manifest.json")
    assert report.ok, report.format()


def test_a_long_preview_keeps_at_most_max_preview_frames(tmp_path):
    """300 frames at 24 fps: every 3rd goes into the GIF (100 <= 120), each shown 3/24 s, so the
    GIF writer never holds more than MAX_PREVIEW_FRAMES frames whatever the animation's length."""
    from PIL import Image

    from hybridocc.formats import animation as fa

    spool = fa._PreviewSpool()
    for k in range(300):
        spool.append(np.full((8, 8, 3), k % 256, np.uint8))
    with spool:
        fa._write_gif(tmp_path / "p.gif", spool, 24.0)
    assert fa.preview_step(300) == 3 and fa.preview_step(120) == 1 and fa.preview_step(121) == 2
    with Image.open(tmp_path / "p.gif") as gif:
        assert gif.n_frames == 100
        assert gif.info["duration"] == 10 * round(100 * 3 / 24)  # whole centiseconds
        gif.seek(1)
        assert np.asarray(gif.convert("RGB"))[0, 0, 0] == 3  # the second GIF frame is frame 3
