"""Invariance and parallelism: what must not change a single bit.

* Rotating a face's corners or reversing its winding (or permuting the vertex array) changes
  no depth, triangle id or interpolated attribute -- clipped triangles included -- and flips
  ``front_facing`` exactly where the winding was reversed; the stored barycentrics follow the
  corners they belong to.
* The tiled, multi-threaded G-buffer is bit-identical to a serial run for every tile size and
  thread count, and equal depths go to the lower triangle index whatever the tiling.
"""
import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import hybridocc as ho
from hybridocc.errors import ParameterError
from hybridocc.stages.raster import rasterize, rasterize_coverage
from hybridocc.model.scene import Scene

from test_raster_exact import one_thread  # noqa: F401 (an autouse fixture)
from test_raster_exact import (assert_same_buffers, cases, kernel_gbuffer, perspective, perspective_triangle,
                               window_matrix, window_triangle)


@st.composite
def mixed_scene(draw, max_triangles=8):
    """Perspective or window-space triangles (clipped ones included), some sharing corners,
    some duplicated (equal depths), with 4 attribute channels per vertex."""
    if draw(st.booleans()):
        width, height = draw(st.sampled_from([(16, 12), (13, 7), (24, 24)]))
        tri, matrix = perspective_triangle(width, height), perspective(width, height)
    else:
        width, height = draw(st.sampled_from([(16, 16), (32, 8)]))
        tri, matrix = window_triangle(width, height), window_matrix(width, height)
    n = draw(st.integers(1, max_triangles))
    vertices = []
    for _ in range(n):
        vertices += draw(tri)
    faces = np.arange(3 * n).reshape(n, 3)
    if n > 1 and draw(st.booleans()):  # a duplicate of triangle 0, later in the list: a depth tie
        faces[-1] = np.roll(faces[0], draw(st.integers(0, 2)))
    if n > 2 and draw(st.booleans()):  # triangles 1 and 2 share an edge
        faces[2, :2] = faces[1, [1, 0]]
    vertices = np.array(vertices, np.float32)
    attributes = np.array([[draw(st.floats(-2, 2, width=32)) for _ in range(4)] for _ in range(len(vertices))],
                          np.float32)
    return vertices, faces, matrix, width, height, attributes


def per_vertex_weights(buffers, faces):
    """{(row, col, vertex): float32 bits} of the stored barycentrics (face corners 1 and 2)."""
    out = {}
    ids = buffers["triangle_id"]
    bits = buffers["barycentrics"].view(np.uint32)
    for row, col in zip(*np.nonzero(ids >= 0)):
        face = faces[ids[row, col]]
        out[(row, col, int(face[1]))] = bits[row, col, 0]
        out[(row, col, int(face[2]))] = bits[row, col, 1]
    return out


def check_invariance(scene, shifts, reverse, permute_seed):
    vertices, faces, matrix, width, height, attributes = scene
    base = kernel_gbuffer(vertices, faces, matrix, width, height, attributes)
    new_faces = np.array([np.roll(f, s) for f, s in zip(faces, shifts)])
    new_faces[reverse] = new_faces[reverse][:, ::-1]
    got = kernel_gbuffer(vertices, new_faces, matrix, width, height, attributes)
    assert_same_buffers({k: got[k] for k in ("depth", "triangle_id", "attributes")},
                        {k: base[k] for k in ("depth", "triangle_id", "attributes")})
    covered = base["triangle_id"] >= 0
    flipped = reverse[np.maximum(base["triangle_id"], 0)] & covered
    np.testing.assert_array_equal(got["front_facing"], base["front_facing"] ^ flipped)
    w0, w1 = per_vertex_weights(base, faces), per_vertex_weights(got, new_faces)
    common = set(w0) & set(w1)
    assert len(common) >= covered.sum()  # two corners of three are stored: at least one in common
    assert all(w0[k] == w1[k] for k in common)
    # a permutation of the vertex array (faces remapped): the same again
    perm = np.random.default_rng(permute_seed).permutation(len(vertices))
    inverse = np.argsort(perm)
    moved = kernel_gbuffer(vertices[perm], inverse[faces], matrix, width, height, attributes[perm])
    assert_same_buffers({k: moved[k] for k in ("depth", "triangle_id", "attributes", "front_facing")},
                        {k: base[k] for k in ("depth", "triangle_id", "attributes", "front_facing")})


@st.composite
def scene_and_reordering(draw):
    scene = draw(mixed_scene())
    n = len(scene[1])
    shifts = draw(st.lists(st.integers(0, 2), min_size=n, max_size=n))
    reverse = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    return scene, shifts, reverse, draw(st.integers(0, 2**32 - 1))


@cases(300)
@given(scene_and_reordering())
def test_corner_order_and_winding_change_no_bit(case):
    check_invariance(*case)


@pytest.mark.slow
@cases(2000)
@given(scene_and_reordering())
def test_corner_order_and_winding_change_no_bit_many(case):
    check_invariance(*case)


def test_clipped_triangle_is_invariant_under_every_corner_order():
    """A triangle crossing the near plane and the guard band, in all six corner orders."""
    width, height = 24, 16
    v = np.array([[-3.0, -1.0, 2.0], [40.0, -1.0, -5.0], [0.5, 2.0, -20.0]], np.float32)
    attributes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    m = perspective(width, height)
    results = [kernel_gbuffer(v, [order], m, width, height, attributes)
               for order in ([0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2])]
    assert (results[0]["triangle_id"] == 0).sum() > 50
    for r in results[1:]:
        assert_same_buffers({k: r[k] for k in ("depth", "triangle_id", "attributes")},
                            {k: results[0][k] for k in ("depth", "triangle_id", "attributes")})


# ---------------------------------------------------------------------------- parallel = serial

TILES = [0, 1, 7, 16, 64, None]  # None: the image's larger side


def all_tilings(scene):
    vertices, faces, matrix, width, height, attributes = scene
    out = []
    before = numba.get_num_threads()
    try:
        most = numba.config.NUMBA_NUM_THREADS
        for threads in sorted({1, min(2, most), most}):
            numba.set_num_threads(threads)
            for tile in TILES:
                tile = max(width, height) if tile is None else tile
                out.append(((threads, tile), kernel_gbuffer(vertices, faces, matrix, width, height, attributes,
                                                            tile_size=tile)))
    finally:
        numba.set_num_threads(before)
    return out


def check_parallel_equals_serial(scene):
    runs = all_tilings(scene)
    (_, serial) = runs[0]
    for key, got in runs[1:]:
        assert_same_buffers(got, serial)
    return serial


@st.composite
def big_scene(draw):
    """Up to 120 triangles, overlapping, many clipped, with exact duplicates (depth ties)."""
    width, height = draw(st.sampled_from([(40, 30), (33, 17), (64, 8)]))
    n = draw(st.integers(1, 120))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    a, t = width / height, np.tan(np.radians(30))
    d = rng.uniform(-2, 40, size=(n, 3))
    x = rng.uniform(-1.5, 1.5, size=(n, 3)) * np.abs(d) * a * t
    y = rng.uniform(-1.5, 1.5, size=(n, 3)) * np.abs(d) * t
    vertices = np.stack([x, y, -d], axis=-1).reshape(-1, 3).astype(np.float32)
    faces = np.arange(3 * n).reshape(n, 3)
    dup = rng.random(n) < 0.2  # some triangles repeat an earlier one, corners rotated
    for i in np.nonzero(dup)[0]:
        j = rng.integers(0, i + 1)
        faces[i] = np.roll(faces[j], rng.integers(0, 3))
    attributes = rng.normal(size=(len(vertices), 3)).astype(np.float32)
    return vertices, faces, perspective(width, height), width, height, attributes


@cases(25)
@given(big_scene())
def test_tiled_parallel_equals_serial(scene):
    serial = check_parallel_equals_serial(scene)
    # ties: a pixel never shows a triangle whose exact duplicate has a lower index
    _, faces = scene[0], scene[1]
    first = {}
    for i, f in enumerate(faces):
        first.setdefault(tuple(sorted(f)), i)
    ids = serial["triangle_id"]
    for i in np.unique(ids[ids >= 0]):
        assert first[tuple(sorted(faces[i]))] == i


@pytest.mark.slow
@cases(200)
@given(big_scene())
def test_tiled_parallel_equals_serial_many(scene):
    check_parallel_equals_serial(scene)


def test_default_scene_is_identical_for_every_tile_size_and_thread_count():
    scene = ho.default_scene()
    cam = ho.frame_bounds(scene.bounds, 96, 72)
    before = numba.get_num_threads()
    results = []
    try:
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            for tile in (None, 0, 1, 7, 16, 64, 96):
                g = rasterize(scene, cam, tile_size=tile)
                results.append((g.depth, g.triangle_id, g.barycentrics, g.front_facing, g.normal, g.albedo))
    finally:
        numba.set_num_threads(before)
    for r in results[1:]:
        for a, b in zip(r, results[0]):
            np.testing.assert_array_equal(a, b)
    assert (results[0][1] >= 0).mean() > 0.1


def test_tile_size_is_validated():
    scene = ho.default_scene()
    cam = ho.frame_bounds(scene.bounds, 16, 12)
    for bad in (-1, 2.5, "8", True):
        with pytest.raises(ParameterError, match="tile_size"):
            rasterize_coverage(scene, cam, tile_size=bad)


def test_equal_depths_go_to_the_lower_index_across_tiles():
    """Two copies of a screen-filling quad, corners listed differently: the first one wins every
    pixel for any tiling; with the copies swapped, the other."""
    v = np.array([[-50, -50, -5], [50, -50, -5], [50, 50, -5], [-50, 50, -5]], np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3], [2, 0, 1], [3, 0, 2]], np.int32)
    scene = Scene(v, f, np.tile([0, 0, 1], (4, 1)).astype(np.float32), np.full((4, 3), 0.5, np.float32))
    cam = ho.Camera((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), fov_y=60.0, near=0.5, far=20.0, width=37, height=23)
    for tile in (0, 1, 5, 16):
        _, ids, _, _ = rasterize_coverage(scene, cam, tile_size=tile)
        assert set(np.unique(ids)) == {0, 1}
    swapped = Scene(v, f[[2, 3, 0, 1]], scene.normals, scene.albedo)
    for tile in (0, 1, 5, 16):
        _, ids2, _, _ = rasterize_coverage(swapped, cam, tile_size=tile)
        np.testing.assert_array_equal(ids2, ids)  # the first copy again: now indices 0, 1
