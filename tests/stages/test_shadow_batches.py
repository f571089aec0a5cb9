"""Shadow maps do not depend on how the work is split: threads, light order, buffer reuse.

The depth of a texel is the minimum over the fragments that cover it (docs/rasterization.md,
section 10), so which thread draws a map, in which order the lights are dealt out, and whether
a batch is drawn into a fresh or a reused buffer must leave every bit as it is.
"""
import numba
import numpy as np
import pytest

from hybridocc.stages import _raster_kernels as C, _shadow_kernels as S
from hybridocc.stages.sampling import sample_probe
from hybridocc.model.probe import uniform_probe
from hybridocc.scenes import sphere_scene
from hybridocc.stages.shadow import fit_light_frames, iter_shadow_batches, render_shadow_maps


@pytest.fixture(scope="module")
def setup():
    scene = sphere_scene(subdivisions=2, ground_cells=8)
    lights = sample_probe(uniform_probe(), 9)
    return scene, fit_light_frames(lights.directions, scene.bounds, 48)


def test_one_thread_and_all_threads_draw_the_same_bits(setup):
    scene, frames = setup
    everyone = render_shadow_maps(scene, frames)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        alone = render_shadow_maps(scene, frames)
    finally:
        numba.set_num_threads(threads)
    assert (everyone < 1).any()  # the maps are not empty
    np.testing.assert_array_equal(alone.view(np.uint32), everyone.view(np.uint32))


def test_reused_batch_buffer_gives_the_maps_of_fresh_ones(setup):
    scene, frames = setup
    fresh = np.concatenate([maps for _, maps in iter_shadow_batches(scene, frames, 4)])
    reused = np.concatenate([maps.copy() for _, maps in iter_shadow_batches(scene, frames, 4, reuse=True)])
    np.testing.assert_array_equal(reused.view(np.uint32), fresh.view(np.uint32))
    np.testing.assert_array_equal(fresh.view(np.uint32), render_shadow_maps(scene, frames).view(np.uint32))


def test_any_light_order_and_worker_count_fill_each_light_s_own_map(setup):
    scene, frames = setup
    tri = S.drawable_triangles(scene.vertices, scene.faces)
    n = len(frames)
    expected = render_shadow_maps(scene, frames).view(np.uint32)
    for workers in (1, 2, 3, n, n + 2):  # more workers than lights: the extra ones draw nothing
        maps = np.full((n, frames.resolution, frames.resolution), np.nan, np.float32)  # the kernel clears
        S.draw_depth_maps(S.triangle_corners(scene.vertices, tri), np.ascontiguousarray(frames.matrices),
                          np.arange(n)[::-1].copy(), workers, C.FILL_TOP_LEFT, S.FLOAT_EXACT_SNAP, maps)
        np.testing.assert_array_equal(maps.view(np.uint32), expected)


def test_worker_count_is_one_per_thread_at_most_one_per_light():
    assert S.worker_count(0) == 1 and S.worker_count(1) == 1
    assert S.worker_count(1000) == numba.get_num_threads()


def test_a_scene_s_kept_geometry_follows_the_scene_and_dies_with_it():
    """The corners kept per scene (shadow._geometry_of) belong to that scene only: a moved
    copy (with_vertices) draws what the kernel draws from freshly made corners, and scenes
    nobody holds any more leave nothing behind."""
    import gc

    from hybridocc.stages import shadow

    gc.collect()
    before = len(shadow._geometry_of)
    scene = sphere_scene(subdivisions=2, ground_cells=8)
    frames = fit_light_frames(sample_probe(uniform_probe(), 5).directions, scene.bounds, 32)
    first = render_shadow_maps(scene, frames)
    moved = scene.with_vertices(scene.vertices * np.float32(0.5))
    kept_moved = render_shadow_maps(moved, frames)
    assert len(shadow._geometry_of) == before + 2
    cold = np.empty_like(kept_moved)  # no cache: corners made here from moved's own arrays
    corners = S.triangle_corners(moved.vertices, S.drawable_triangles(moved.vertices, moved.faces))
    S.draw_depth_maps(corners, np.ascontiguousarray(frames.matrices), np.arange(len(frames)), 1, C.FILL_TOP_LEFT,
                      S.FLOAT_EXACT_SNAP, cold)
    np.testing.assert_array_equal(cold.view(np.uint32), kept_moved.view(np.uint32))
    assert not np.array_equal(first, kept_moved)  # half the size: other maps
    del scene, moved
    gc.collect()
    assert len(shadow._geometry_of) == before
