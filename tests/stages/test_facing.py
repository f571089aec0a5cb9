"""The light loop skips segments of pixels that face away from a light: never one that holds a
pixel with c = n.d > 0, and the sums are those of the spec's per-pixel formula, bit for bit."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_global import _accumulate, _lookup_inputs

from hybridocc.model.camera import Camera
from hybridocc.model.lights import Lights
from hybridocc.stages.sampling import sample_probe
from hybridocc.model.probe import uniform_probe
from hybridocc.scenes import sphere_scene
from hybridocc.stages import _shading_kernels as K


def _away(normals, directions):
    """face_away for one segment of normals (m, 3) float32 and lights (B, 3): (B,) bool."""
    bounds = np.empty((7, 1))
    n = np.ascontiguousarray(normals.astype(np.float64).T)
    K.bound_segments(len(normals), n[0], n[1], n[2], bounds)
    away = np.empty((len(directions), 1))
    K.face_away(1, bounds, np.ascontiguousarray(np.asarray(directions, np.float64).T), away)
    return away[:, 0] != 0.0


def _cosines(normals, d):
    """c = (n_x d_x + n_y d_y) + n_z d_z in float64, the light loop's order (m,)."""
    n = normals.astype(np.float64)
    return (n[:, 0] * d[0] + n[:, 1] * d[1]) + n[:, 2] * d[2]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, K.SEGMENT), st.floats(1e-12, 1e-3))
def test_a_segment_left_out_never_holds_a_pixel_that_faces_the_light(seed, m, tilt):
    """Normals all but perpendicular to the light (c within about +-tilt of 0, either sign,
    float32 rounding included) and some clearly facing away: wherever a segment is left out,
    every pixel's float64 c is <= 0."""
    rng = np.random.default_rng(seed)
    d = _unit(rng.normal(size=3))
    side = _unit(np.cross(d, rng.normal(size=(m, 3))))  # perpendicular to d
    normals = _unit(side + rng.uniform(-tilt, tilt, (m, 1)) * d).astype(np.float32)
    normals[rng.random(m) < 0.3] = (-d).astype(np.float32)
    lights = np.stack([d, -d, _unit(d + tilt * side[0])])
    away = _away(normals, lights)
    for b in np.flatnonzero(away):
        assert (_cosines(normals, lights[b]) <= 0.0).all()


def test_a_segment_facing_away_is_left_out_and_one_with_a_lit_pixel_is_not():
    """The bound does its work: normals within 30 degrees of -d are left out; one pixel at a
    tiny positive c among them keeps the segment; so does a NaN or infinite normal component
    (any of the three) or a non-finite light direction."""
    rng = np.random.default_rng(1)
    d = _unit(np.array([0.3, -0.5, 0.8]))
    around = _unit(-d + 0.5 * _unit(np.cross(d, rng.normal(size=(K.SEGMENT, 3)))))
    normals = around.astype(np.float32)
    assert (_cosines(normals, d) < -0.8).all()
    assert _away(normals, [d]).all()
    perpendicular = _unit(np.cross(d, [1.0, 0.0, 0.0]))
    normals[5] = _unit(perpendicular + 2.0**-26 * d).astype(np.float32)
    assert 0.0 < _cosines(normals[5:6], d)[0] < 1e-6  # after float32 rounding
    assert not _away(normals, [d]).any()
    for bad in (np.nan, np.inf, -np.inf):
        for k in range(3):
            spoiled = around.astype(np.float32)
            spoiled[3, k] = bad
            assert not _away(spoiled, [d]).any()
    for bad in (np.nan, np.inf, -np.inf):
        assert not _away(around.astype(np.float32), [[bad, d[1], d[2]], [d[0], bad, d[2]], [d[0], d[1], bad]]).any()


def _reference_sums(inputs, start):
    """docs/spec.md, global pass, steps 3-4, pixel by pixel in NumPy (float64, the spec's order of
    operations), lights in index order: the sums accumulate_lights must give."""
    (position, normal, covered, directions, irradiance, weight, matrices, maps, noise, shifts, radius, bias_texels,
     texel_size, depth_range) = inputs
    acc_rgb, acc_w, acc_v = (a.copy() for a in start)
    rows, cols = np.nonzero(covered)
    p, n = position[rows, cols].astype(np.float64), normal[rows, cols].astype(np.float64)
    size, res = noise.shape[0], maps.shape[1]
    with np.errstate(all="ignore"):  # zero, infinite and NaN normals of the synthetic rows
        for b, d in enumerate(directions):
            c = (n[:, 0] * d[0] + n[:, 1] * d[1]) + n[:, 2] * d[2]
            m = matrices[b]
            x, y, z = (((m[k, 0] * p[:, 0] + m[k, 1] * p[:, 1]) + m[k, 2] * p[:, 2]) + m[k, 3] for k in range(3))
            offset = noise[(rows + shifts[b, 0]) % size, (cols + shifts[b, 1]) % size].astype(np.float64)
            tx = np.floor(np.clip(x + radius * offset[:, 0], -1.0, res)).astype(np.int64)
            ty = np.floor(np.clip(y + radius * offset[:, 1], -1.0, res)).astype(np.int64)
            inside = (tx >= 0) & (tx < res) & (ty >= 0) & (ty < res)
            stored = maps[b][np.where(inside, ty, 0), np.where(inside, tx, 0)].astype(np.float64)
            cb = np.minimum(c, 1.0)
            tan = np.sqrt(1.0 - cb * cb) / cb
            bias = texel_size[b] * (bias_texels + (np.sqrt(2.0) / 2.0 + radius) * tan) / depth_range[b]
            visible = np.where(inside & (z - bias > stored), 0.0, 1.0)
            lit = ~(c <= 0.0)  # a NaN c is looked up (docs/spec.md)
            r, k = rows[lit], cols[lit]
            for ch in range(3):
                acc_rgb[r, k, ch] = acc_rgb[r, k, ch] + irradiance[b, ch] * c[lit] * visible[lit]
            acc_w[r, k] = acc_w[r, k] + weight[b] * c[lit]
            acc_v[r, k] = acc_v[r, k] + weight[b] * c[lit] * visible[lit]
    return acc_rgb, acc_w, acc_v


@pytest.mark.parametrize("grazing", [False, True])
def test_the_light_loop_gives_the_spec_formula_bit_for_bit(grazing):
    """Sums from earlier batches carried in; 24 lights over the sphere (about half of all
    pixel-light pairs face away, so many segments are left out) or lights grazing the ground
    (c = 0 exactly on it, and tiny either way on the sphere's rim)."""
    scene = sphere_scene(ground_cells=8, subdivisions=3)
    cam = Camera((2.0, 2.5, 4.0), (0.0, 0.5, 0.0), fov_y=45.0, near=1.0, far=10.0, width=96, height=64)
    if grazing:
        ring = [[np.cos(a), s, np.sin(a)] for a in np.linspace(0.0, 2.0 * np.pi, 7) for s in (0.0, 1e-9, -1e-9)]
        lights = Lights(_unit(np.array(ring)), np.tile([1.0, 0.5, 0.25], (len(ring), 1)))
    else:
        lights = sample_probe(uniform_probe(1.0, width=32), 24)
    inputs = _lookup_inputs(scene, cam, lights)
    rng = np.random.default_rng(7)
    start = [rng.random((64, 96, 3)), rng.random((64, 96)), rng.random((64, 96))]
    got = _accumulate(inputs, 2, start)
    want = _reference_sums(inputs, start)
    assert not np.array_equal(got[1], start[1])  # light was added
    assert all(a.tobytes() == b.tobytes() for a, b in zip(got, want))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_synthetic_rows_give_the_spec_formula_bit_for_bit(seed):
    """Rows whose segments face away from some lights and not others: normals coherent in
    blocks of random widths around random axes, non-unit ones, a zero and an infinite one; rows
    53-55 pixels wide with gaps, an empty row, a row of 17 covered pixels (a last segment of
    one); three segments facing away from light 2 but for one NaN component each (a NaN c is
    looked up: its sums become NaN, as the spec says)."""
    from hybridocc.stages.shading import noise_shifts, noise_texture

    rng = np.random.default_rng(seed)
    h, w, n_l, res = 9, 53 + seed, 11, 8
    directions = _unit(rng.normal(size=(n_l, 3)))
    directions[0] = -directions[1]
    covered = rng.random((h, w)) < rng.uniform(0.3, 1.0, (h, 1))
    covered[5:8, :16] = True
    covered[2] = False
    covered[3, :17], covered[3, 17:] = True, False
    axes = _unit(rng.normal(size=(h, 5, 3)))
    block = (np.arange(w)[None, :] // rng.integers(6, 40, (h, 1))) % 5
    normal = _unit(axes[np.arange(h)[:, None], block] + 0.15 * rng.normal(size=(h, w, 3)))
    normal = (normal * rng.choice([1.0, 0.5, 3.0], (h, w, 1))).astype(np.float32)
    normal[4, 5] = 0.0
    normal[8, 9, 2] = np.inf
    normal[5:8, :16] = (-directions[2]).astype(np.float32)
    for k in range(3):
        normal[5 + k, 7, k] = np.nan
    position = rng.uniform(-1, 1, (h, w, 3)).astype(np.float32)
    irradiance = rng.uniform(0.1, 1.0, (n_l, 3))
    weight = irradiance @ np.array([0.2126, 0.7152, 0.0722])
    matrices = rng.normal(size=(n_l, 3, 4)) * 3.0
    matrices[:, :2, 3] += res / 2
    maps = rng.uniform(-1, 1, (n_l, res, res)).astype(np.float32)
    inputs = (position, normal, np.ascontiguousarray(covered), directions, irradiance, weight, matrices, maps,
              noise_texture(), noise_shifts(n_l), 1.5, 1.0, rng.uniform(0.01, 0.1, n_l), rng.uniform(1, 3, n_l))
    start = [rng.random((h, w, 3)), rng.random((h, w)), rng.random((h, w))]
    start[1][0, :] = -0.0
    for lights in (slice(None), slice(2, 3)):  # light 2 alone: the NaN pixels' segments face away from it
        part = tuple(a[lights] if i in (3, 4, 5, 6, 7, 9, 12, 13) else a for i, a in enumerate(inputs))
        got = _accumulate(part, 2, start)
        want = _reference_sums(part, start)
        assert all(a.tobytes() == b.tobytes() for a, b in zip(got, want))
        assert np.isnan(got[1][5:8, 7]).all()
