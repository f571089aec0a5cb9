"""hybridocc export: the files, their index, and every stage re-run from the exported files alone.

The reproduction tests read nothing but the export directory (np.load of the .npy files and
the parameters of oracle.json) and feed hybridocc's own stage functions and kernels with it;
each stage output must come back bit for bit.  That is the promise to a GPU implementation:
these inputs are all it needs.
"""
import json

import numpy as np
from helpers import same_array_bits as same_bits
import pytest

from hybridocc.errors import InputFileError, ParameterError
from hybridocc.formats.export import DESCRIPTIONS, ORACLE_NAME, default_shadow_map_indices, export, load_export, parse_shadow_maps
from hybridocc.io import buffer_digest, read_exr, read_json
from hybridocc.pipeline import LAYERS, OUTPUT_FORMAT_VERSION

from helpers import SMALL  # noqa: E402
CLI_SMALL = ["--width", "64", "--height", "48", "--lights", "8", "--shadow-res", "64", "--ssao-samples", "8",
             "--quiet"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The default scene with a large SSAO radius (so AO is not all ones) and every shadow map."""
    out = tmp_path_factory.mktemp("export") / "default"
    export(out, "default", ssao_radius=1.0, shadow_maps="all", **SMALL)
    return load_export(out)


def npy(exported, name):
    """What a foreign implementation does: np.load the file named in the index."""
    return np.load(exported.path / exported.meta["arrays"][name]["npy"])




# ------------------------------------------------------------------------------- the files


def test_every_array_is_written_as_npy_and_little_endian_bin_with_its_digest(exported):
    meta = exported.meta
    assert meta["format"] == "hybridocc-oracle" and meta["output_format_version"] == OUTPUT_FORMAT_VERSION
    assert set(DESCRIPTIONS) | {f"output_{layer}" for layer in LAYERS} == set(meta["arrays"])
    for name, entry in meta["arrays"].items():
        array = npy(exported, name)
        raw = (exported.path / entry["bin"]).read_bytes()
        assert raw == array.astype(array.dtype.newbyteorder("<")).tobytes(), name
        assert entry["sha256"] == buffer_digest(array) and entry["dtype"] == array.dtype.name, name
        assert entry["shape"] == list(array.shape) and entry["description"], name
        from_bin = np.frombuffer(raw, dtype=np.dtype(entry["dtype"]).newbyteorder("<")).reshape(entry["shape"])
        assert np.array_equal(from_bin, array, equal_nan=True)
    exported.verify()


def test_the_directory_is_also_a_render_directory(exported):
    layers = read_exr(exported.path / "buffers.exr")
    manifest = read_json(exported.path / "manifest.json")
    assert (exported.path / "final.png").is_file()
    for layer in LAYERS:
        assert same_bits(layers[layer], npy(exported, f"output_{layer}")), layer
        assert manifest["buffers"][layer]["sha256"] == buffer_digest(layers[layer])


def test_parameters_are_json_and_round_trip_exactly(exported):
    text = (exported.path / ORACLE_NAME).read_text()
    params = json.loads(text)["parameters"]
    camera = exported.camera
    assert params["camera"]["p00"] == camera.projection_matrix[0, 0]
    assert params["camera"]["p11"] == camera.projection_matrix[1, 1]
    assert params["ssao"]["radius"] == 1.0 and params["ssao"]["bias"] == 0.02
    assert params["shadow"]["map_indices"] == list(range(8))
    assert exported.settings.ssao_radius == 1.0 and exported.settings.lights == 8


# ------------------------------------------------------------- re-running every stage


def test_gbuffer_from_exported_geometry_and_camera(exported):
    from hybridocc.model.camera import Camera
    from hybridocc.stages.raster import rasterize
    from hybridocc.model.scene import Scene

    c = exported.parameters["camera"]
    camera = Camera(tuple(c["eye"]), tuple(c["target"]), tuple(c["up"]), c["fov_y"], c["near"], c["far"],
                    c["width"], c["height"])
    for name, matrix in (("camera_view", camera.view_matrix), ("camera_projection", camera.projection_matrix),
                         ("camera_view_projection", camera.view_projection),
                         ("camera_view_to_world", camera.view_to_world)):
        assert same_bits(matrix, npy(exported, name)), name  # the very matrices the rasterizer uses
    scene = Scene(npy(exported, "scene_vertices"), npy(exported, "scene_indices"), npy(exported, "scene_normals"),
                  npy(exported, "scene_albedo"))
    gbuffer = rasterize(scene, camera, fill_rule=exported.parameters["shadow"]["fill_rule"])
    for layer in ("depth", "triangle_id", "normal", "albedo"):
        assert same_bits(getattr(gbuffer, layer), npy(exported, f"output_{layer}")), layer


def test_world_positions_from_depth_and_the_exported_camera(exported):
    from hybridocc.stages import _shading_kernels as K

    c = exported.parameters["camera"]
    depth = npy(exported, "output_depth")
    out = np.empty(depth.shape + (3,), np.float32)
    K.reconstruct_world(depth, c["near"], c["far"], c["p00"], c["p11"], npy(exported, "camera_view_to_world"), out)
    assert same_bits(out, npy(exported, "output_position"))


def test_shadow_frames_and_maps_from_exported_files(exported):
    from hybridocc.stages.shadow import ShadowFrames, fit_light_frames, render_shadow_maps

    p = exported.parameters
    frames = fit_light_frames(npy(exported, "light_directions"), np.array(p["scene"]["bounds"]),
                              p["shadow"]["resolution"])
    for name, array in (("shadow_matrices", frames.matrices), ("shadow_texel_size", frames.texel_size),
                        ("shadow_depth_range", frames.depth_range)):
        assert same_bits(array, npy(exported, name)), name
    frames = ShadowFrames(npy(exported, "shadow_matrices"), npy(exported, "shadow_texel_size"),
                          npy(exported, "shadow_depth_range"), p["shadow"]["resolution"])
    maps = render_shadow_maps(exported.scene, frames, npy(exported, "shadow_map_indices").astype(np.int64))
    assert same_bits(maps, npy(exported, "shadow_maps"))
    assert (maps < 1).any(axis=(1, 2)).all()  # every map sees the scene


def test_light_view_and_projection_compose_to_the_map_matrix(exported):
    views, projections = npy(exported, "shadow_view"), npy(exported, "shadow_projection")
    matrices, r = npy(exported, "shadow_matrices"), exported.parameters["shadow"]["resolution"]
    windows = npy(exported, "shadow_windows")
    bounds = np.array(exported.parameters["scene"]["bounds"])
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2], 1.0]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    for view, proj, m, win in zip(views, projections, matrices, windows):
        clip = corners @ (proj @ view).T
        texel = np.stack([(clip[:, 0] + 1) / 2 * r, (1 - clip[:, 1]) / 2 * r, clip[:, 2]], axis=1)
        np.testing.assert_allclose(texel, corners @ m.T, rtol=1e-12, atol=1e-9)
        assert np.allclose(view[:3, :3] @ view[:3, :3].T, np.eye(3), atol=1e-12)
        assert win[1] > win[0] and win[3] > win[2] and win[5] > win[4]
    # the box corners lie inside every window
    texels = np.einsum("nij,pj->npi", matrices, corners)
    assert texels[..., :2].min() >= 0 and texels[..., :2].max() <= r and 0 <= texels[..., 2].min()


def test_global_pass_from_exported_tables(exported):
    """The light loop fed with nothing but exported arrays: noise texture, shifts, luminance, maps."""
    from hybridocc.stages import _shading_kernels as K
    from hybridocc.stages.shading import face_camera

    p = exported.parameters
    position = npy(exported, "output_position")
    normal = face_camera(npy(exported, "output_normal"), position, p["camera"]["eye"])
    covered = np.ascontiguousarray(npy(exported, "output_triangle_id") >= 0)
    maps = npy(exported, "shadow_maps")  # all 8 lights were exported
    assert list(npy(exported, "shadow_map_indices")) == list(range(len(maps)))
    h, w = covered.shape
    acc_rgb, acc_weight, acc_visible = np.zeros((h, w, 3)), np.zeros((h, w)), np.zeros((h, w))
    K.accumulate_lights(position, normal, covered, npy(exported, "light_directions"),
                        npy(exported, "light_irradiance"), npy(exported, "light_luminance"),
                        npy(exported, "shadow_matrices"), maps, npy(exported, "noise_texture"),
                        npy(exported, "noise_shifts").astype(np.int64), float(p["shadow"]["noise_radius"]),
                        float(p["shadow"]["bias_texels"]), npy(exported, "shadow_texel_size"),
                        npy(exported, "shadow_depth_range"), 1, acc_rgb, acc_weight, acc_visible)
    image = (npy(exported, "output_albedo").astype(np.float64) * acc_rgb / np.pi).astype(np.float32)
    visibility = np.ones((h, w))
    np.divide(acc_visible, acc_weight, out=visibility, where=acc_weight > 0)
    assert same_bits(image, npy(exported, "output_global"))
    assert same_bits(visibility.astype(np.float32), npy(exported, "output_visibility"))
    assert (visibility[covered] < 1).any()  # the shadows are really there


def test_tables_are_the_stage_functions_outputs(exported):
    from hybridocc.stages.shading import noise_shifts, noise_texture
    from hybridocc.stages.ssao import dither_rotations, filter_taps, ssao_kernel

    s = exported.settings
    assert same_bits(noise_texture(size=s.noise_size, seed=s.seed), npy(exported, "noise_texture"))
    assert np.array_equal(noise_shifts(s.lights, size=s.noise_size, seed=s.seed), npy(exported, "noise_shifts"))
    assert same_bits(ssao_kernel(s.ssao_samples, seed=s.seed), npy(exported, "ssao_kernel"))
    assert same_bits(dither_rotations(tile=s.ssao_tile, seed=s.seed), npy(exported, "ssao_rotations"))
    assert same_bits(filter_taps(s.ssao_tile), npy(exported, "ssao_filter_taps"))


def test_local_pass_and_combination_from_exported_tables(exported):
    from hybridocc.stages import _ssao_kernels as K

    c, ssao = exported.parameters["camera"], exported.parameters["ssao"]
    depth = npy(exported, "output_depth")
    ao_raw = np.empty_like(depth)
    K.estimate_occlusion(depth, npy(exported, "ssao_kernel"), npy(exported, "ssao_rotations"), c["near"], c["far"],
                         c["p00"], c["p11"], ssao["radius"], ssao["bias"], ao_raw)
    assert same_bits(ao_raw, npy(exported, "output_ao_raw"))
    assert (ao_raw < 1).sum() > 10  # a non-trivial AO
    ao = np.empty_like(depth)
    K.filter_occlusion(ao_raw, depth, npy(exported, "ssao_filter_taps"), c["near"], c["far"],
                       ssao["depth_tolerance"], ao)
    assert same_bits(ao, npy(exported, "output_ao"))
    assert same_bits(npy(exported, "output_global") * ao[..., None], npy(exported, "output_final"))


def test_export_object_rebuilds_the_inputs(exported):
    import hybridocc as ho

    result = ho.render(exported.scene, light_list=exported.lights, camera=exported.camera, settings=exported.settings)
    for layer in LAYERS:
        assert same_bits(result[layer], exported.outputs[layer]), layer
    assert same_bits(exported.array("ssao_kernel", source="bin"), exported["ssao_kernel"])


# ------------------------------------------------------------------------- selection


def test_default_shadow_maps_are_first_brightest_last():
    from hybridocc.model.lights import Lights

    d = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1], [0, -1, 0]], float)
    e = np.array([[1, 1, 1], [5, 5, 5], [2, 2, 2], [0, 0, 0]], float)
    assert default_shadow_map_indices(Lights(d, e)) == [0, 1, 3]
    assert parse_shadow_maps("5,0,5", 8) == [0, 5] and parse_shadow_maps("all", 3) == [0, 1, 2]
    assert parse_shadow_maps("none", 3) == [] and parse_shadow_maps(None, 3) is None


@pytest.mark.parametrize("text", ["8", "-1", "1,x", "1.5"])
def test_bad_shadow_map_lists_are_refused(text):
    with pytest.raises(ParameterError, match="shadow"):
        parse_shadow_maps(text, 8)


# ------------------------------------------------------------------------------ CLI


def test_cli_export_writes_the_chosen_maps(tmp_path):
    from hybridocc.cli import main

    out = tmp_path / "e"
    assert main(["export", "sphere", *CLI_SMALL, "--shadow-maps", "3,1", "--out", str(out), "--quiet"]) == 0
    exp = load_export(out)
    assert list(exp["shadow_map_indices"]) == [1, 3] and exp["shadow_maps"].shape == (2, 64, 64)
    assert exp.parameters["scene"]["name"] == "sphere" and exp.settings.width == 64


def test_every_cli_render_option_reaches_the_render_and_the_export(tmp_path):
    """Each option of `hybridocc render` / `export`, given a non-default value, is the value the
    render used (its manifest / oracle.json), and shows in the output where it can."""
    import json

    from hybridocc.cli import main
    from hybridocc.model.probe import save_probe, uniform_probe

    probe = tmp_path / "p.exr"
    save_probe(probe, uniform_probe(0.5, width=16))
    options = {"--lights": ("lights", 6), "--shadow-res": ("shadow_resolution", 48), "--width": ("width", 40),
               "--height": ("height", 30), "--ssao-samples": ("ssao_samples", 6), "--ssao-radius": ("ssao_radius", 0.3),
               "--shadow-bias": ("shadow_bias", 0.5), "--noise-radius": ("noise_radius", 0.75), "--seed": ("seed", 3)}
    from hybridocc import RenderSettings

    defaults = RenderSettings()
    assert all(getattr(defaults, field) != value for field, value in options.values())  # all non-default
    argv = ["sphere", "--probe", str(probe), "--probe-layout", "latlong", "--quiet"]
    for flag, (_, value) in options.items():
        argv += [flag, str(value)]
    assert main(["render", *argv, "--out", str(tmp_path / "r")]) == 0
    assert main(["export", *argv, "--out", str(tmp_path / "e")]) == 0
    manifest = json.loads((tmp_path / "r" / "manifest.json").read_text())
    exp = load_export(tmp_path / "e")
    for field, value in options.values():
        assert manifest["settings"][field] == value, field
        assert getattr(exp.settings, field) == value, field
    for inputs in (manifest["inputs"], exp.meta["inputs"]):
        assert inputs["probe"]["layout"] == "latlong" and inputs["probe"]["shape"] == [8, 16, 3]
        assert inputs["scene"]["name"] == "sphere"
    # where the values show in the output: image size, number of lights, map size, kernel size,
    # the probe's energy (a uniform probe of radiance 0.5 delivers 4 pi 0.5 in all), the radius
    assert exp.outputs["final"].shape == (30, 40, 3)
    assert exp["light_irradiance"].shape == (6, 3)
    np.testing.assert_allclose(exp["light_irradiance"].sum(axis=0), 4 * np.pi * 0.5, rtol=1e-12)
    assert exp["ssao_kernel"].shape == (6, 3) and exp.parameters["ssao"]["radius"] == 0.3
    np.testing.assert_allclose(exp["shadow_texel_size"] * 48, exp["shadow_windows"][:, 1] - exp["shadow_windows"][:, 0])
    assert exp.parameters["shadow"]["bias_texels"] == 0.5 and exp.parameters["shadow"]["noise_radius"] == 0.75
    assert exp.parameters["noise"]["seed"] == 3 and exp.parameters["ssao"]["seed"] == 3


@pytest.mark.parametrize("argv, message", [
    (["sphere", "--shadow-maps", "9"], "shadow-map index"),
    (["sphere", "--lights", "0"], "lights"),
    (["sphere", "--ssao-samples", "5"], "even"),
    (["missing.obj"], "not found"),
])
def test_cli_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, argv, message):
    from hybridocc.cli import main

    out = tmp_path / "never"
    assert main(["export", *CLI_SMALL, *argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hybridocc: error: ") and message in err[0]
    assert not out.exists()


def test_a_failing_writer_leaves_no_file(tmp_path, monkeypatch):
    import hybridocc.formats.render

    out = tmp_path / "e"
    out.mkdir()
    (out / "keep.txt").write_text("old")

    def broken(path, image):
        raise InputFileError("disk full")

    monkeypatch.setattr(hybridocc.formats.render, "write_png", broken)
    with pytest.raises(InputFileError, match="disk full"):
        export(out, "plane", **SMALL)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_load_export_refuses_other_directories(tmp_path):
    with pytest.raises(InputFileError):
        load_export(tmp_path)
    (tmp_path / ORACLE_NAME).write_text('{"format": "something-else"}')
    with pytest.raises(InputFileError, match="not a hybridocc-oracle"):
        load_export(tmp_path)
