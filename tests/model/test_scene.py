"""Scene loading through trimesh (formats, scene graphs, colours) and the built-in scenes."""
import numpy as np
import pytest
import trimesh

from hybridocc.model.camera import frame_bounds
from hybridocc.errors import InputFileError, ParameterError, SceneError
from hybridocc.stages.raster import rasterize
from hybridocc.scenes import default_scene, get_scene, sphere_scene
from hybridocc.model.scene import Scene, load_scene
from hybridocc.colour import srgb_to_linear


def test_default_scene_has_about_100k_triangles_and_valid_arrays():
    s = default_scene()
    assert 90_000 <= s.triangle_count <= 130_000
    assert s.vertices.dtype == np.float32 and s.faces.dtype == np.int32
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-6)
    assert s.bounds[0, 1] >= -1e-6  # nothing below the ground


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "off", "glb"])
def test_formats_load_with_the_same_geometry(tmp_path, ext):
    mesh = trimesh.creation.box((1.0, 2.0, 3.0))
    path = tmp_path / f"box.{ext}"
    mesh.export(path)
    scene = load_scene(path)
    np.testing.assert_allclose(scene.bounds, [[-0.5, -1.0, -1.5], [0.5, 1.0, 1.5]], atol=1e-6)
    assert scene.triangle_count == 12


def test_scene_graph_transforms_are_applied(tmp_path):
    graph = trimesh.Scene()
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    graph.add_geometry(box, node_name="a", transform=trimesh.transformations.translation_matrix((10.0, 0, 0)))
    graph.add_geometry(box, node_name="b", transform=trimesh.transformations.translation_matrix((0, -5.0, 0)))
    path = tmp_path / "graph.glb"
    graph.export(path)
    scene = load_scene(path)
    assert scene.triangle_count == 24
    np.testing.assert_allclose(scene.bounds, [[-0.5, -5.5, -0.5], [10.5, 0.5, 0.5]], atol=1e-6)


def test_vertex_colours_become_linear_albedo(tmp_path):
    mesh = trimesh.creation.box((1.0, 1.0, 1.0))
    mesh.visual.vertex_colors = np.tile([188, 255, 0, 255], (len(mesh.vertices), 1)).astype(np.uint8)
    path = tmp_path / "coloured.ply"
    mesh.export(path)
    scene = load_scene(path)
    np.testing.assert_allclose(scene.albedo[0], srgb_to_linear(np.array([188, 255, 0]) / 255.0), atol=1e-6)
    assert abs(scene.albedo[0, 0] - 0.5) < 0.01  # sRGB 188 is linear ~0.5


def test_no_colour_means_grey(tmp_path):
    path = tmp_path / "plain.stl"
    trimesh.creation.icosphere(subdivisions=1).export(path)
    assert (load_scene(path).albedo == np.float32(0.8)).all()


def test_open_non_manifold_mesh_with_duplicates_renders_without_nan(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0, 0], [0.5, 0.5, 1]], np.float32)
    # duplicated face, a T-junction at vertex 4, a zero-area face, an edge shared by 3 faces
    f = np.array([[0, 1, 2], [0, 1, 2], [1, 3, 2], [0, 4, 5], [0, 4, 1], [1, 2, 5]])
    path = tmp_path / "messy.obj"
    trimesh.Trimesh(v, f, process=False).export(path)
    scene = load_scene(path)
    g = rasterize(scene, frame_bounds(scene.bounds, 48, 32))
    assert g.covered.any() and np.isfinite(g.normal).all()


def test_missing_unreadable_and_empty_files_are_refused(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        load_scene(tmp_path / "nope.obj")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"\x00\x01 definitely not a mesh")
    with pytest.raises((InputFileError, SceneError)):
        load_scene(junk)
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\n")
    with pytest.raises((InputFileError, SceneError)):
        load_scene(empty)
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(SceneError):
        load_scene(nan)
    flat = tmp_path / "degenerate.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match="degenerate"):
        load_scene(flat)


@pytest.mark.parametrize("good", [None, 0, 255, 256, 1279, 1280, 5375, 5376, 9999])
def test_a_scene_needs_one_triangle_with_area_wherever_it_is(good):
    """10,000 faces on a line (zero area) and at most one real triangle, at the start, at the
    edges of the runs the check looks in, or last."""
    x = np.arange(10_002, dtype=np.float32)
    vertices = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    vertices = np.concatenate([vertices, [[0.0, 1.0, 0.0]]]).astype(np.float32)
    faces = np.stack([np.arange(10_000), np.arange(1, 10_001), np.arange(2, 10_002)], axis=1).astype(np.int32)
    if good is not None:
        faces[good, 2] = len(vertices) - 1  # the apex above the line
    normals, albedo = np.tile([0.0, 0.0, 1.0], (len(vertices), 1)), np.full((len(vertices), 3), 0.5)
    if good is None:
        with pytest.raises(SceneError, match="all 10000 triangles are degenerate"):
            Scene(vertices, faces, normals, albedo)
    else:
        assert Scene(vertices, faces, normals, albedo).triangle_count == 10_000


def test_builtin_names_resolve():
    assert get_scene("sphere").name == "sphere"
    assert sphere_scene().triangle_count == get_scene("sphere").triangle_count


def test_the_shipped_gltf_scene_graph_loads_with_its_materials():
    from pathlib import Path

    scene = load_scene(Path(__file__).resolve().parents[2] / "data" / "courtyard.glb")
    # floor 4 x 0.1 x 4 at y = -0.05 .. lintel top at 1.8; four instanced pillars via node transforms
    np.testing.assert_allclose(scene.bounds, [[-2.0, -0.1, -2.0], [2.0, 1.8, 2.0]], atol=1e-5)
    colours = np.unique(np.round(scene.albedo, 5), axis=0)
    assert len(colours) == 4  # floor, pillars, lintel, ball
    ball = srgb_to_linear(np.array([70, 110, 200]) / 255.0)
    assert np.isclose(colours, ball, atol=1e-5).all(axis=1).any()


def test_a_scene_keeps_its_own_copy_so_its_digest_and_shadow_corners_stay_true():
    """A Scene built from the caller's contiguous float32 buffer must not see later writes to
    that buffer: its digest and bounding box (kept after the first call) and the maps drawn from
    it (corners kept per scene) stay those of the values it was given."""
    from hybridocc.model.scene import Scene
    from hybridocc.stages.sampling import sample_probe
    from hybridocc.model.probe import uniform_probe
    from hybridocc.stages.shadow import fit_light_frames, render_shadow_maps

    base = sphere_scene(subdivisions=1, ground_cells=2)
    buf = base.vertices.copy()  # writeable, contiguous float32: a view-free path into Scene
    ids = base.faces.copy()
    scene = Scene(buf, ids, base.normals, base.albedo)
    frames = fit_light_frames(sample_probe(uniform_probe(), 3).directions, scene.bounds, 16)
    digest, maps, bounds = scene.digest(), render_shadow_maps(scene, frames), scene.bounds
    buf *= 0.5
    ids[:] = ids[:, ::-1]
    scene.bounds[:] = 0  # the kept box is handed out as a copy: this changes nothing
    np.testing.assert_array_equal(scene.bounds, bounds)
    np.testing.assert_array_equal(bounds, [base.vertices.min(axis=0), base.vertices.max(axis=0)])
    assert scene.digest() == digest == Scene(base.vertices, base.faces, base.normals, base.albedo).digest()
    np.testing.assert_array_equal(render_shadow_maps(scene, frames).view(np.uint32), maps.view(np.uint32))
    assert not np.shares_memory(scene.vertices, buf) and not scene.vertices.flags.writeable


def test_srgb8_decoding_is_the_standard_curve_from_a_libm_table():
    """The 8-bit sRGB codes of colours and textures decode by IEC 61966-2-1: 0 and 255 exactly,
    the linear segment exactly (code / 255 / 12.92 up to code 10), and the power segment as
    Python's math.pow gives it (so not NumPy's CPU-dependent SIMD power)."""
    import math

    from hybridocc.colour import srgb8_to_linear

    table = srgb8_to_linear(np.arange(256, dtype=np.uint8))
    assert table.dtype == np.float32 and table[0] == 0.0 and table[255] == 1.0
    for code in range(256):
        c = code / 255.0
        want = c / 12.92 if c <= 0.04045 else math.pow((c + 0.055) / 1.055, 2.4)
        assert table[code] == np.float32(want), code
    assert abs(float(table[128]) - 0.21586050011389926) < 1e-7  # the curve's textbook mid-grey
    assert np.all(np.diff(table) > 0)
    with pytest.raises(ParameterError, match="uint8"):
        srgb8_to_linear(np.array([1.0]))
