"""The global part: shadow maps, analytic shadow areas, energy, and invariance to batching."""
import numba
import numpy as np
from helpers import pixel_area_on_ground, sphere_shadow_setup, top_camera
import pytest

from hybridocc.model.camera import Camera
from hybridocc.model.lights import Lights
from hybridocc.stages.sampling import sample_probe
from hybridocc.model.probe import uniform_probe
from hybridocc.stages.raster import rasterize
from hybridocc.scenes import plane_scene, sphere_scene
from hybridocc.stages.shading import noise_shifts, noise_texture, shade_global
from hybridocc.stages.shadow import fit_light_frames, light_basis, render_shadow_maps


@pytest.mark.parametrize("theta_deg", [45.0, 55.0])
def test_sphere_shadow_area_matches_the_analytic_ellipse(theta_deg):
    scene, light, cam, g, on_ground, expected = sphere_shadow_setup(theta_deg)
    for noise in (0.0, 1.5):
        result = shade_global(scene, g, cam, light, shadow_resolution=1024, noise_radius=noise)
        shadow_area = ((1.0 - result.visibility[on_ground]).sum()) * pixel_area_on_ground(cam)
        assert shadow_area == pytest.approx(expected, rel=0.03)


def test_unshadowed_plane_under_a_white_probe_gives_albedo_times_radiance():
    radiance, albedo = 2.0, 0.8
    scene = plane_scene(size=4.0)
    cam = top_camera(height=4.0, size=64)
    g = rasterize(scene, cam)
    for n in (256, 1024):
        lights = sample_probe(uniform_probe(radiance, width=256), n)
        result = shade_global(scene, g, cam, lights, shadow_resolution=256)
        inside = g.covered
        assert inside.mean() > 0.5
        np.testing.assert_allclose(result.image[inside], albedo * radiance, rtol=0.01)
        assert (result.visibility[inside] == 1.0).all()  # a plane never shadows itself


def test_background_is_black_and_fully_visible():
    scene = plane_scene(size=1.0)
    cam = top_camera(height=4.0, size=32)
    g = rasterize(scene, cam)
    result = shade_global(scene, g, cam, Lights.single((0, 1, 0)))
    assert (result.image[~g.covered] == 0).all() and (result.visibility[~g.covered] == 1).all()


def test_shadow_map_of_a_horizontal_square_under_a_vertical_light():
    scene = plane_scene(size=2.0, cells=2)
    frames = fit_light_frames(np.array([[0.0, 1.0, 0.0]]), scene.bounds, 64)
    maps = render_shadow_maps(scene, frames)
    # the fitted window is the square plus the margin: the square covers its inner texels
    covered = maps[0] < 1
    side = covered.sum(axis=0).max()
    assert side == pytest.approx(64 / 1.02, abs=1.0)
    assert covered.sum() == side * side  # an axis-aligned square of texels, no holes
    assert np.unique(maps[0][covered]).size == 1  # flat depth


def test_light_basis_is_orthonormal_and_right_handed():
    d = np.random.default_rng(1).normal(size=(500, 3))
    d = np.concatenate([d / np.linalg.norm(d, axis=1, keepdims=True), [[0, 0, 1], [0, 0, -1], [0, 1, 0]]])
    basis = light_basis(d)
    gram = np.einsum("nij,nkj->nik", basis, basis)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-12)
    # (e1, e2, d) is right-handed: a camera frame (right, up, back) looking along -d
    np.testing.assert_allclose(np.linalg.det(basis), -1.0, atol=1e-12)
    np.testing.assert_allclose(basis[:, 2], -d, atol=0)


def test_noise_texture_is_deterministic_and_inside_the_unit_disk():
    a = noise_texture(size=16, seed=3)
    assert a.shape == (16, 16, 2) and a.dtype == np.float32
    assert ((a[..., 0].astype(np.float64) ** 2 + a[..., 1].astype(np.float64) ** 2) < 1).all()
    np.testing.assert_array_equal(a, noise_texture(size=16, seed=3))
    assert not np.array_equal(a, noise_texture(size=16, seed=4))
    assert abs(a.mean()) < 0.1  # centred
    shifts = noise_shifts(64, size=16, seed=3)
    assert shifts.min() >= 0 and shifts.max() < 16 and len(np.unique(shifts[:, 0])) > 4


def test_batch_size_and_thread_count_change_no_bit():
    scene = sphere_scene(ground_cells=16, subdivisions=3)
    cam = Camera((2.0, 3.0, 4.0), (0.0, 0.5, 0.0), fov_y=45.0, near=1.0, far=10.0, width=96, height=72)
    g = rasterize(scene, cam)
    lights = sample_probe(uniform_probe(1.0, width=64), 37)
    ref = shade_global(scene, g, cam, lights, shadow_resolution=128, batch_size=37)
    threads = numba.get_num_threads()
    try:
        for batch, nthreads in ((1, threads), (5, 1), (16, threads), (36, 1)):
            numba.set_num_threads(nthreads)
            other = shade_global(scene, g, cam, lights, shadow_resolution=128, batch_size=batch)
            assert other.image.tobytes() == ref.image.tobytes()
            assert other.visibility.tobytes() == ref.visibility.tobytes()
    finally:
        numba.set_num_threads(threads)
    maps_all = render_shadow_maps(scene, fit_light_frames(lights.directions, scene.bounds, 128))
    maps_some = render_shadow_maps(scene, fit_light_frames(lights.directions, scene.bounds, 128), [3, 20])
    assert maps_all[[3, 20]].tobytes() == maps_some.tobytes()


def _lookup_inputs(scene, cam, lights, resolution=64):
    """What shade_global hands the light loop, from the public stage functions."""
    from hybridocc.colour import luminance
    from hybridocc.stages.shading import face_camera, reconstruct_positions

    g = rasterize(scene, cam)
    frames = fit_light_frames(lights.directions, scene.bounds, resolution)
    position = reconstruct_positions(g.depth, cam)
    normal = face_camera(g.normal, position, cam.eye)
    n = len(lights.directions)
    return (position, normal, np.ascontiguousarray(g.covered), np.ascontiguousarray(lights.directions),
            np.ascontiguousarray(lights.irradiance), luminance(lights.irradiance), frames.matrices,
            render_shadow_maps(scene, frames), noise_texture(), noise_shifts(n), 1.5, 1.0, frames.texel_size,
            frames.depth_range)


def _accumulate(inputs, workers, start):
    from hybridocc.stages import _shading_kernels as K

    acc = [a.copy() for a in start]
    K.accumulate_lights(*inputs, workers, *acc)
    return acc


def test_the_light_loop_gives_the_same_bits_for_any_worker_count():
    scene = sphere_scene(ground_cells=8, subdivisions=2)
    cam = Camera((2.0, 3.0, 4.0), (0.0, 0.5, 0.0), fov_y=45.0, near=1.0, far=10.0, width=53, height=31)
    inputs = _lookup_inputs(scene, cam, sample_probe(uniform_probe(1.0, width=32), 9))
    rng = np.random.default_rng(5)  # sums carried in from earlier batches
    start = [rng.random((31, 53, 3)), rng.random((31, 53)), rng.random((31, 53))]
    ref = _accumulate(inputs, 1, start)
    assert not np.array_equal(ref[0], start[0])  # the lights did add something
    for workers in (2, 3, 31, 40):  # more workers than rows: the extra ones find no row
        assert all(a.tobytes() == b.tobytes() for a, b in zip(_accumulate(inputs, workers, start), ref))


def test_a_light_below_every_surface_leaves_each_sum_bit_for_bit_alone():
    """c <= 0 for every pixel: the spec adds nothing, so even a -0.0 sum stays -0.0 (the
    vectorised loop keeps the old value, it does not add 0 * visible)."""
    scene = plane_scene(size=4.0, cells=4)
    cam = top_camera(size=32)
    below = Lights([[0.0, -1.0, 0.0], [0.6, -0.8, 0.0], [0.0, 0.0, -1.0]], [[1.0, 2.0, 3.0]] * 3)
    inputs = _lookup_inputs(scene, cam, below)
    assert inputs[2].any()
    start = [np.full((32, 32, 3), -0.0), np.full((32, 32), -0.0), np.full((32, 32), 7.25)]
    after = _accumulate(inputs, 2, start)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(after, start))
    above = Lights([[0.0, 1.0, 0.0]], [[1.0, 2.0, 3.0]])  # and a light overhead adds E c = E
    after = _accumulate(_lookup_inputs(scene, cam, above), 2, start)
    covered = inputs[2]
    assert np.allclose(after[0][covered], [1.0, 2.0, 3.0], rtol=1e-6)
    assert (after[0][~covered] == 0).all() and np.signbit(after[0][~covered]).all()


def _one_lookup(noise_radius, position, noise_x=0.6):
    """One pixel, one light straight along its normal (c = 1 exactly, so tan = 0 and, with no
    constant bias, no bias at all), over a 4 x 4 map at depth 0 everywhere (an occluder in
    front of every point at depth 0.5); returns the pixel's added visibility sum (0 or 1)."""
    from hybridocc.stages import _shading_kernels as K

    column = lambda v: np.array([v], np.float64)  # noqa: E731
    sums = [np.zeros(1) for _ in range(5)]
    m = np.array([[4.0, 0.0, 0.0, 0.0], [0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 0.5]])  # x = 4 p_x, y = 4 p_z, z = 0.5
    K.look_up_row(np.array([0, 1]), 1, column(position[0]), column(position[1]), column(position[2]), column(0.0), column(1.0),
                  column(0.0), np.zeros(1, np.int64), np.array([noise_x, 0.0], np.float32), 1, 0, m,
                  np.array([0.0, 1.0, 0.0]), np.ones(3), 1.0, np.zeros(16, np.float32), 4, noise_radius, 0.0, 1.0,
                  1.0, *sums)
    assert sums[3][0] == 1.0  # the weight: c = 1
    return sums[4][0]


def test_a_lookup_thrown_far_outside_the_map_is_lit_and_one_inside_is_not():
    """The spec counts a lookup outside the map as lit, however far outside: offsets of 1e30
    texels either way, an infinite and a NaN position all read nothing (the kernel clamps the
    position to [-1, R] before it becomes an index) -- against the control, the same pixel
    with no noise, which reads the occluder and is shadowed."""
    assert _one_lookup(0.0, (0.5, 0.0, 0.5)) == 0.0  # texel (2, 2): depth 0 < 0.5, shadowed
    assert _one_lookup(1e30, (0.5, 0.0, 0.5)) == 1.0
    assert _one_lookup(1e30, (0.5, 0.0, 0.5), noise_x=-0.6) == 1.0
    assert _one_lookup(0.0, (np.inf, 0.0, 0.5)) == 1.0
    assert _one_lookup(0.0, (np.nan, 0.0, 0.5)) == 1.0


def test_a_huge_noise_radius_gives_a_lit_image_without_nan():
    """Through the whole global pass: 1e30 texels of noise (and the bias that grows with it)
    leave every pixel lit and nothing NaN."""
    scene = sphere_scene(ground_cells=8, subdivisions=2)
    cam = Camera((2.0, 3.0, 4.0), (0.0, 0.5, 0.0), fov_y=45.0, near=1.0, far=10.0, width=48, height=36)
    g = rasterize(scene, cam)
    lights = sample_probe(uniform_probe(1.0, width=32), 16)
    plain = shade_global(scene, g, cam, lights, shadow_resolution=64)
    assert (plain.visibility < 1).any()  # with the default radius the sphere does cast shadows
    huge = shade_global(scene, g, cam, lights, shadow_resolution=64, noise_radius=1e30)
    assert np.isfinite(huge.image).all()
    assert (huge.visibility == 1.0).all()


def test_noise_smooths_the_shadow_border():
    scene = sphere_scene(ground_cells=8, subdivisions=4)
    cam = top_camera(size=128)
    g = rasterize(scene, cam)
    light = Lights.single((0.5, 1.0, 0.0))
    hard = shade_global(scene, g, cam, light, shadow_resolution=64, noise_radius=0.0)
    soft = shade_global(scene, g, cam, light, shadow_resolution=64, noise_radius=2.0)
    assert set(np.unique(hard.visibility)) <= {0.0, 1.0}
    # the noise turns a 1-pixel border into a dithered band several pixels wide
    border = lambda v: ((v > 0) & (v < 1)).sum() + (np.abs(np.diff(v, axis=1)) > 0).sum()
    assert border(soft.visibility) > 2 * border(hard.visibility)


def test_shadow_maps_are_streamed_within_the_memory_budget():
    from hybridocc.stages.shadow import DEFAULT_BATCH_BYTES, default_batch_size, iter_shadow_batches

    # 512 lights at 1024^2 would be 2 GiB of maps at once; the default batch holds 256 MiB
    batch = default_batch_size(1024, 512)
    assert batch * 1024 * 1024 * 4 <= DEFAULT_BATCH_BYTES and batch == 32
    assert default_batch_size(1024, 512, max_maps=4096) == 64
    assert default_batch_size(8192, 4) == 1 and default_batch_size(16, 7) == 7
    scene = plane_scene(size=1.0, cells=1)
    frames = fit_light_frames(sample_probe(uniform_probe(1.0, width=16), 10).directions, scene.bounds, 8)
    sizes = [len(maps) for _, maps in iter_shadow_batches(scene, frames, 4)]
    assert sizes == [4, 4, 2]


def test_an_albedo_of_another_shape_is_refused_before_any_light_is_drawn():
    """shade_global checks the G-buffer's albedo against the camera up front (a ParameterError,
    not an index error in the final kernel after every shadow map has been drawn)."""
    from dataclasses import replace

    from hybridocc.errors import ParameterError

    scene = plane_scene(size=1.0)
    cam = top_camera(height=4.0, size=16)
    g = rasterize(scene, cam)
    drawn = []
    with pytest.raises(ParameterError, match="albedo"):
        shade_global(scene, replace(g, albedo=g.albedo[:, :-1]), cam, Lights.single((0, 1, 0)),
                     progress=drawn.append)
    assert drawn == []
