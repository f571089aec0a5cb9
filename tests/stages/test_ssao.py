"""Tests of the local pass (hybridocc.ssao): kernel, dither, reconstruction, SSAO, filter.

Depth buffers are built analytically: each pixel-centre ray is intersected with planes in
float64, the view depth is pushed through the camera's projection to NDC and rounded to float32,
and rays that miss get the background value 1.0.  Run with ``python -m pytest`` from the repo
root (the package is imported from the working tree).
"""
import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from hybridocc.stages import _ssao_kernels as kernels
from hybridocc.model.camera import Camera, view_depth_from_ndc
from hybridocc.errors import ParameterError
from hybridocc.stages.ssao import DEFAULT_BIAS_FRACTION, compute_ssao, dither_rotations, filter_ao, filter_taps, ssao_kernel, view_positions

# ---------------------------------------------------------------------------- scene helpers


def view_rays(camera):
    """(H, W, 3) float64 view-space directions through the pixel centres, scaled to z = -1."""
    proj = camera.projection_matrix
    x_ndc = 2.0 * (np.arange(camera.width) + 0.5) / camera.width - 1.0
    y_ndc = 1.0 - 2.0 * (np.arange(camera.height) + 0.5) / camera.height
    xx, yy = np.meshgrid(x_ndc / proj[0, 0], y_ndc / proj[1, 1])
    return np.stack([xx, yy, -np.ones_like(xx)], axis=-1)


def ndc_depth(camera, d):
    """float32 z-buffer of view depths d (inf / outside [near, far] -> background 1.0)."""
    proj = camera.projection_matrix
    ok = np.isfinite(d) & (d >= camera.near) & (d <= camera.far)
    safe = np.where(ok, d, 1.0)
    z = (proj[2, 2] * -safe + proj[2, 3]) / safe
    return np.where(ok, z, 1.0).astype(np.float32)


def convex_region_depth(camera, planes):
    """View depth where pixel rays leave the convex free region {n . X > c for all planes}.

    The camera must be inside the region; returns (H, W) float64, inf where a ray never leaves.
    """
    rays = view_rays(camera) @ camera.view_matrix[:3, :3]  # world directions, |.| as in view
    eye = np.asarray(camera.eye)
    exit_t = np.full(rays.shape[:2], np.inf)
    for normal, offset in planes:
        normal = np.asarray(normal, np.float64)
        assert normal @ eye > offset, "camera must be on the free side of every plane"
        towards = rays @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(towards < 0.0, (offset - normal @ eye) / towards, np.inf)
        exit_t = np.minimum(exit_t, t)
    return exit_t  # the ray's z component is -1, so the ray parameter is the view depth


def world_points(camera, d):
    """World positions of the pixel-centre rays at view depth d: (H, W, 3) float64."""
    rays = view_rays(camera) @ camera.view_matrix[:3, :3]
    return np.asarray(camera.eye) + d[..., None] * rays


FLOOR = ((0.0, 1.0, 0.0), 0.0)  # y = 0, free above
WALL = ((0.0, 0.0, 1.0), 0.0)  # z = 0, free in front


def floor_camera(elevation_deg, distance=4.0, **kw):
    e = math.radians(elevation_deg)
    return Camera(eye=(0.0, distance * math.sin(e), distance * math.cos(e)), target=(0.0, 0.0, 0.0), **kw)


@pytest.fixture(scope="module")
def floor_scene():
    camera = floor_camera(50.0, width=320, height=240)
    return camera, ndc_depth(camera, convex_region_depth(camera, [FLOOR]))


@pytest.fixture(scope="module")
def crease_scene():
    # looking at the floor/wall crease along the bisector: 45 degrees to both planes
    camera = Camera(eye=(0.0, 3.0, 3.0), target=(0.0, 0.0, 0.0), width=320, height=240, near=0.5, far=50.0)
    d = convex_region_depth(camera, [FLOOR, WALL])
    return camera, ndc_depth(camera, d), world_points(camera, d)


# ---------------------------------------------------------------------------- sample tables


def test_kernel_is_point_symmetric_inside_ball_and_centre_weighted():
    k = ssao_kernel(256, seed=3)
    assert k.shape == (256, 3) and k.dtype == np.float32 and k.flags.c_contiguous
    assert np.array_equal(k[128:], -k[:128])
    radius = np.linalg.norm(k.astype(np.float64), axis=1)
    assert radius.max() < 1.0
    # radius 0.1 + 0.9 u^2 has mean 0.4 (a uniform ball: 3/4); 128 draws, sd ~ 0.27 / sqrt(128)
    assert abs(radius[:128].mean() - 0.4) < 0.08
    assert radius.min() >= 0.1 * (1 - 1e-6)
    assert np.median(radius) < 0.5
    directions = k[:128] / radius[:128, None]
    assert np.abs(directions.mean(axis=0)).max() < 0.2  # no preferred direction


def test_kernel_is_deterministic_and_seed_dependent():
    assert np.array_equal(ssao_kernel(16, seed=7), ssao_kernel(16, seed=7))
    assert not np.array_equal(ssao_kernel(16, seed=7), ssao_kernel(16, seed=8))
    # sample i does not depend on K: the kernel grows by appending pairs
    assert np.array_equal(ssao_kernel(32, seed=7)[:8], ssao_kernel(16, seed=7)[:8])


def test_rotations_are_proper_and_tile_one_is_identity():
    rot = dither_rotations(tile=5, seed=11).astype(np.float64)
    assert rot.shape == (5, 5, 3, 3)
    eye = np.broadcast_to(np.eye(3), rot.shape)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), eye, atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-6)
    assert len({m.tobytes() for m in rot.reshape(-1, 3, 3)}) == 25
    assert np.array_equal(dither_rotations(tile=1, seed=11)[0, 0], np.eye(3, dtype=np.float32))
    assert np.array_equal(dither_rotations(tile=4, seed=1), dither_rotations(tile=4, seed=1))
    assert not np.array_equal(dither_rotations(tile=4, seed=1), dither_rotations(tile=4, seed=2))


def test_filter_taps_give_every_phase_equal_weight():
    for tile in range(1, 17):
        taps = filter_taps(tile)
        assert taps.sum() == 2 * tile and len(taps) == 2 * (tile // 2) + 1
        per_phase = np.bincount(np.arange(len(taps)) % tile, weights=taps, minlength=tile)
        assert np.all(per_phase == 2.0)
    assert filter_taps(4).tolist() == [1, 2, 2, 2, 1]
    assert filter_taps(1).tolist() == [2]


# A transcription of docs/ssao.md in plain Python/NumPy, to hold the kernels to the spec.

MASK64 = (1 << 64) - 1


def spec_mix64(x):
    x = (x + 0x9E3779B97F4A7C15) & MASK64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & MASK64
    return x ^ (x >> 31)


def spec_unit(seed, a, b, c):
    h = spec_mix64(seed)
    for word in (a, b, c):
        h = spec_mix64(h ^ word)
    return (h >> 40) / 16777216.0


def spec_ball_point(seed, a, dims):
    attempt = 0
    while True:
        v = [2.0 * spec_unit(seed, a, attempt, axis) - 1.0 for axis in range(dims)]
        r2 = 0.0
        for x in v:
            r2 += x * x
        if 0.0 < r2 < 1.0:
            return v, r2, attempt
        attempt += 1


def spec_kernel(samples, seed):
    out = np.empty((samples, 3), np.float32)
    for i in range(samples // 2):
        a = (0x53414F4B << 32) + i
        v, r2, attempt = spec_ball_point(seed, a, 3)
        u = spec_unit(seed, a, attempt, 3)
        scale = 0.1 + 0.9 * (u * u)
        out[i] = [(x / math.sqrt(r2)) * scale for x in v]
    out[samples // 2:] = -out[:samples // 2]
    return out


def spec_rotations(tile, seed):
    out = np.empty((tile, tile, 3, 3), np.float32)
    for r in range(tile):
        for c in range(tile):
            if tile == 1:
                w, x, y, z = 1.0, 0.0, 0.0, 0.0
            else:
                q, n2, _ = spec_ball_point(seed, (0x53414F52 << 32) + r * tile + c, 4)
                w, x, y, z = [e / math.sqrt(n2) for e in q]
            out[r, c] = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return out


def spec_ssao(depth, camera, samples, radius, bias, tile, seed):
    hits = spec_hits(depth, camera, samples, radius, bias, tile, seed)
    ao = np.minimum(2.0 * (samples - hits) / samples, 1.0)
    return np.where(depth == 1.0, 1.0, ao).astype(np.float32)


def spec_hits(depth, camera, samples, radius, bias, tile, seed):
    """(H, W) int64: how many of the K samples of each pixel are occluded (docs/ssao.md)."""
    h, w = depth.shape
    n, f = camera.near, camera.far
    proj = camera.projection_matrix
    p00, p11 = proj[0, 0], proj[1, 1]
    z = depth.astype(np.float64)
    lin = np.where(z == 1.0, f, n * f / (f - z * (f - n)))
    x_ndc = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    y_ndc = 1.0 - 2.0 * (np.arange(h) + 0.5) / h
    px, py, pz = x_ndc[None, :] * lin / p00, y_ndc[:, None] * lin / p11, -lin
    k = spec_kernel(samples, seed).astype(np.float64)
    rot = spec_rotations(tile, seed).astype(np.float64)
    rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    cell = rot[rows % tile, cols % tile]  # (H, W, 3, 3)
    hits = np.zeros((h, w), np.int64)
    for i in range(samples):
        off = [radius * (cell[..., a, 0] * k[i, 0] + cell[..., a, 1] * k[i, 1] + cell[..., a, 2] * k[i, 2])
               for a in range(3)]
        sx, sy, ds = px + off[0], py + off[1], -(pz + off[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            xw = (p00 * sx / ds + 1.0) * 0.5 * w
            yw = (1.0 - p11 * sy / ds) * 0.5 * h
        ok = (ds >= n) & (xw >= 0) & (xw < w) & (yw >= 0) & (yw < h)
        rr, cc = np.where(ok, yw, 0).astype(np.int64), np.where(ok, xw, 0).astype(np.int64)
        diff = ds - lin[rr, cc]
        hits += ok & (depth[rr, cc] != 1.0) & (bias < diff) & (diff < radius)
    return hits


def spec_filter(ao_raw, depth, camera, tile, tolerance):
    h, w = depth.shape
    n, f = camera.near, camera.far
    z = depth.astype(np.float64)
    lin = np.where(z == 1.0, f, n * f / (f - z * (f - n)))
    half = tile // 2
    taps = [1.0 if tile % 2 == 0 and abs(o) == half else 2.0 for o in range(-half, half + 1)]
    pad = lambda a, v: np.pad(a, half, constant_values=v)  # noqa: E731
    lin_p, z_p, ao_p = pad(lin, np.nan), pad(z, 1.0), pad(ao_raw.astype(np.float64), 0.0)
    acc, wsum = np.zeros((h, w)), np.zeros((h, w))
    for dy in range(2 * half + 1):  # row-major tap order, as the kernel sums
        for dx in range(2 * half + 1):
            q = np.s_[dy:dy + h, dx:dx + w]
            keep = (z_p[q] != 1.0) & (np.abs(lin_p[q] - lin) <= tolerance * lin)
            weight = np.where(keep, taps[dy] * taps[dx], 0.0)
            acc, wsum = acc + weight * ao_p[q], wsum + weight
    with np.errstate(invalid="ignore"):
        return np.where(z == 1.0, 1.0, acc / wsum).astype(np.float32)


def test_tables_match_the_spec_transcription():
    for samples, seed in [(16, 0), (8, 12345), (2, 2**63 - 1)]:
        assert ssao_kernel(samples, seed=seed).tobytes() == spec_kernel(samples, seed).tobytes()
    for tile, seed in [(4, 0), (1, 3), (3, 2**40 + 1)]:
        assert dither_rotations(tile=tile, seed=seed).tobytes() == spec_rotations(tile, seed).tobytes()
    # test vectors quoted in docs/ssao.md
    assert ssao_kernel(16)[0].view(np.uint32).tolist() == [0x3C50BC21, 0xBE5C5A58, 0x3D57A489]
    assert dither_rotations()[0, 0, 0].view(np.uint32).tolist() == [0x3F4FE28B, 0xBF0BADF1, 0xBE5404E5]


def test_compute_ssao_matches_the_spec_transcription(stepped_crease):
    camera, depth, ao_raw = stepped_crease
    assert ao_raw.tobytes() == spec_ssao(depth, camera, 16, 1.0, 0.02, 4, 0).tobytes()
    small = camera.with_size(64, 48)
    d = convex_region_depth(small, [FLOOR, WALL])
    d[:, :20] = np.minimum(d[:, :20], 3.0)
    d[:4] = np.inf  # some background
    depth = ndc_depth(small, d)
    got = compute_ssao(depth, small, samples=32, radius=0.7, bias=0.001, tile=3, seed=9)
    assert got.tobytes() == spec_ssao(depth, small, 32, 0.7, 0.001, 3, 9).tobytes()


def test_filter_ao_matches_the_spec_transcription(stepped_crease):
    camera, depth, ao_raw = stepped_crease
    for tile, tolerance in [(4, 0.05), (3, 0.01), (1, 0.05), (8, 0.2)]:
        got = filter_ao(ao_raw, depth, camera, tile=tile, depth_tolerance=tolerance)
        assert got.tobytes() == spec_filter(ao_raw, depth, camera, tile, tolerance).tobytes()


# ---------------------------------------------------------------------------- reconstruction


def test_view_positions_match_analytic_plane_points():
    camera = floor_camera(15.0, width=160, height=120, near=0.5, far=50.0)
    d = convex_region_depth(camera, [FLOOR])
    depth = ndc_depth(camera, d)
    fg = depth < 1.0
    pos = view_positions(depth, camera)
    assert pos.shape == (120, 160, 3) and pos.dtype == np.float32
    expected = d[..., None] * view_rays(camera)
    # error budget: half a float32 ulp of z through dd/dz = d^2 (f - n) / (n f), plus rounding
    n, f = camera.near, camera.far
    zulp = np.spacing(depth).astype(np.float64)
    budget = d * d * (f - n) / (n * f) * zulp + 2e-7 * np.abs(expected).max(axis=-1)
    err = np.abs(pos.astype(np.float64) - expected).max(axis=-1)
    assert np.all(err[fg] <= budget[fg])
    # the linear depth is the camera module's formula, bit for bit (float32 of the float64)
    assert np.array_equal(-pos[..., 2][fg], view_depth_from_ndc(depth, n, f).astype(np.float32)[fg])
    # background is pinned to the far plane
    assert (~fg).any() and np.all(pos[..., 2][~fg] == np.float32(-f))


# ---------------------------------------------------------------------------- SSAO kernel by hand


def test_ao_values_are_the_float32_quotient_of_the_counts():
    """docs/ssao.md: ``ao_raw = min(2 (K - hits) / K, 1)`` (float64, then float32) with ``hits``
    counted over all K samples.  On a random depth buffer, which gives a wide spread of counts,
    for even K that are powers of two and others: every value of the kernel is one of the K + 1
    quotients (not so if it divided by K - 1), and each pixel's is that of the count of the spec
    transcription above (not so if it skipped a sample), as the float32 quotient that the docs
    promise a GPU counting in integers -- which, for every even K <= 256 and every count, is
    the float64 quotient rounded (checked exhaustively last)."""
    camera = Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), fov_y=50.0, width=40, height=30, near=0.5, far=50.0)
    rng = np.random.default_rng(5)
    d = 4.0 + rng.random((30, 40))
    d[rng.random((30, 40)) < 0.1] = np.inf  # some background
    depth = ndc_depth(camera, d)
    fg = depth != 1.0
    for samples in (2, 6, 10, 16, 26, 64):
        ao_raw = compute_ssao(depth, camera, samples=samples, radius=1.0, bias=0.01, tile=4, seed=3)
        quotients = np.minimum(2.0 * (samples - np.arange(samples + 1)) / samples, 1.0).astype(np.float32)
        strays = np.unique(ao_raw[fg][~np.isin(ao_raw[fg], quotients)])
        assert strays.size == 0, f"K = {samples}: values {strays[:4].tolist()} are not 2 (K - hits) / K"
        hits = spec_hits(depth, camera, samples, 1.0, 0.01, 4, 3)
        occluded = np.unique(hits[fg][hits[fg] > samples // 2])
        assert len(occluded) >= min(samples // 2, 5), (samples, occluded)  # many counts below 1
        narrow = np.minimum(np.float32(2 * (samples - hits)) / np.float32(samples), np.float32(1.0))
        expected = np.where(fg, narrow, np.float32(1.0))
        bad = np.flatnonzero(ao_raw != expected)
        count = bad.size
        assert count == 0, (f"K = {samples}: {count} pixels differ from the counted hits, e.g. "
                            f"{ao_raw.flat[bad[0]]} for {hits.flat[bad[0]]} hits")
        if samples <= 10:
            assert (hits[fg] == samples).any() and (ao_raw[fg] == 0.0).any()  # every sample occluded
    for samples in range(2, 257, 2):
        numerator = 2 * (samples - np.arange(samples + 1))
        wide = (numerator / samples).astype(np.float32)
        narrow = numerator.astype(np.float32) / np.float32(samples)
        assert np.array_equal(wide, narrow)


def test_occlusion_kernel_on_hand_built_row():
    """1 x 3 image, 2 samples one pixel apart left/right: hit, range check, background, near."""
    camera = Camera(eye=(0, 0, 0), target=(0, 0, -1), fov_y=10.0, width=3, height=1, near=0.1, far=100.0)
    proj = camera.projection_matrix
    d, radius, bias = 10.0, 3.5, 0.07
    spacing = 2.0 * d / (3 * proj[0, 0])  # view-space x distance between pixel centres at depth d
    kernel = np.array([[spacing / radius, 0, 0], [-spacing / radius, 0, 0]], np.float32)
    identity = np.eye(3, dtype=np.float32).reshape(1, 1, 3, 3)

    def run(depths):
        depth = ndc_depth(camera, np.array([depths], np.float64))
        out = np.full((1, 3), np.nan, np.float32)
        kernels.estimate_occlusion(depth, kernel, identity, camera.near, camera.far,
                                   proj[0, 0], proj[1, 1], radius, bias, out)
        return out[0].tolist()

    # centre pixel: both samples land on neighbours 0.5 r nearer -> 2 hits -> 2 (1 - 1) = 0;
    # the side pixels' samples land on the far-behind centre (diff < 0) or off screen -> 1
    assert run([d - 0.5 * radius, d, d - 0.5 * radius]) == [1.0, 0.0, 1.0]
    # one neighbour occludes: f = 1/2 -> 1 (the flat-surface case)
    assert run([d - 0.5 * radius, d, d]) == [1.0, 1.0, 1.0]
    # neighbours 2 r nearer: outside the range check, not occluders
    assert run([d - 2 * radius, d, d - 2 * radius]) == [1.0, 1.0, 1.0]
    # background neighbour never occludes; background pixel itself is 1
    assert run([np.inf, d, d - 0.5 * radius]) == [1.0, 1.0, 1.0]


# ---------------------------------------------------------------------------- SSAO on scenes


def test_unoccluded_plane_is_exactly_one(floor_scene):
    camera, depth = floor_scene
    for samples, tile, seed in [(16, 4, 0), (64, 4, 5), (32, 1, 2), (16, 3, 9)]:
        ao_raw = compute_ssao(depth, camera, samples=samples, radius=0.5, tile=tile, seed=seed)
        assert ao_raw.dtype == np.float32 and ao_raw.shape == camera.shape
        assert np.all(ao_raw == 1.0)  # border pixels too: off-screen samples are unoccluded
        assert np.all(filter_ao(ao_raw, depth, camera, tile=tile) == 1.0)


def test_plane_failures_need_point_sampling_error_above_bias():
    """The documented limitation: a plane whose depth varies by more than ``bias`` within half a
    pixel (coarse pixels, small radius) can lose 'exactly 1' (docs/ssao.md, "Known limitation")."""
    camera = floor_camera(45.0, distance=1.0, fov_y=60.0, width=160, height=120, near=0.05, far=500.0)
    depth = ndc_depth(camera, convex_region_depth(camera, [FLOOR]))
    radius = 0.06
    ao_raw = compute_ssao(depth, camera, radius=radius, seed=2)
    bad = ao_raw < 1.0
    assert 0 < bad.sum() < 0.02 * bad.size  # measured: 270 of 19200 pixels
    assert ao_raw.min() >= np.float32(0.75)  # one or two of the 8 pairs flipped
    lin = view_depth_from_ndc(depth, camera.near, camera.far)
    half_step = np.zeros_like(lin)
    half_step[:, :-1] = np.abs(np.diff(lin, axis=1)) / 2
    half_step[:-1, :] += np.abs(np.diff(lin, axis=0)) / 2
    proj = camera.projection_matrix
    reach_px = math.ceil(radius * max(proj[0, 0] * camera.width, proj[1, 1] * camera.height) / 2
                         / (lin.min() - radius)) + 1  # the sphere's largest screen radius
    reach = ndimage.maximum_filter(half_step, size=2 * reach_px + 1)
    bias = DEFAULT_BIAS_FRACTION * radius
    assert np.all(reach[bad] > bias)
    # with a bias above every half-pixel step (and the depth quantisation) it is guaranteed
    wide = 1.5
    assert DEFAULT_BIAS_FRACTION * wide > half_step[:-1, :-1].max() + 1e-3
    for seed in range(6):
        assert np.all(compute_ssao(depth, camera, radius=wide, seed=seed) == 1.0)


def predict_crease_hits(camera, p_view, radius, bias, samples):
    """Occluded-sample count at view point p for the floor/wall crease, from exact geometry.

    Each sample S is tested against the surface where the ray from the eye through S itself
    leaves the free quadrant {y > 0, z > 0} (not the surface at a pixel centre).
    """
    s_view = p_view + radius * ssao_kernel(samples).astype(np.float64)
    eye = np.asarray(camera.eye)
    step = s_view @ camera.view_matrix[:3, :3]  # world vector from the eye to S
    with np.errstate(divide="ignore"):
        exits = [np.where(step[:, a] < 0, -eye[a] / step[:, a], np.inf) for a in (1, 2)]
    exit_fraction = np.minimum(*exits)  # fraction of the way from the eye to S
    diff = -s_view[:, 2] * (1.0 - exit_fraction)  # d_s - d_surface along S's own ray
    return int(np.sum((diff > bias) & (diff < radius)))


def test_concave_crease_darkens_to_the_predicted_fraction(crease_scene):
    camera, depth, points = crease_scene
    radius, samples = 0.5, 256
    crease_distance = np.hypot(points[..., 1], points[..., 2])
    row, col = camera.height // 2 - 1, camera.width // 2  # the pixel just above the crease
    assert crease_distance[row, col] < 0.02 * radius
    p = view_positions(depth, camera)[row, col].astype(np.float64)
    # An ideal 90-degree inner edge has 3/4 of the ball in solid space: f = 3/4, AO = 1/2.
    # The bias ignores samples closer than ~bias to the surface and the range check samples
    # deeper than the radius, so the prediction from exact geometry lies above 1/2.
    for bias, ideal_gap in [(0.0, 0.15), (DEFAULT_BIAS_FRACTION * radius, 0.4)]:
        ao_raw = compute_ssao(depth, camera, samples=samples, radius=radius, bias=bias, tile=1)
        hits = predict_crease_hits(camera, p, radius, bias, samples)
        predicted = min(1.0, 2.0 * (samples - hits) / samples)
        # samples near the kink see the pixel centre's depth, not their own ray's: <= 10 differ
        assert abs(ao_raw[row, col] - predicted) <= 10.0 / samples
        assert 0.5 <= predicted < 0.5 + ideal_gap
        assert ao_raw[row, col] < 1.0
        # farther than the radius from the crease every pixel sees a plain plane: exactly 1
        assert np.all(ao_raw[crease_distance > 1.05 * radius] == 1.0) or bias == 0.0
    ao_raw = compute_ssao(depth, camera, samples=samples, radius=radius, tile=1)
    on_screen = np.zeros(camera.shape, bool)
    on_screen[:, 32:-32] = True  # the sphere (< 30 px here) stays inside the image
    assert np.all(ao_raw[(crease_distance < 0.04 * radius) & on_screen] < 1.0)
    assert np.all(ao_raw[crease_distance > 1.05 * radius] == 1.0)


def test_background_pixels_are_one():
    camera = floor_camera(12.0, width=96, height=72)
    depth = ndc_depth(camera, convex_region_depth(camera, [FLOOR]))  # sky above the horizon
    background = depth == 1.0
    assert background.any() and (~background).any()
    ao_raw = compute_ssao(depth, camera)
    assert np.all(ao_raw[background] == 1.0)
    assert np.all(filter_ao(ao_raw, depth, camera)[background] == 1.0)
    empty = np.ones(camera.shape, np.float32)
    assert np.all(compute_ssao(empty, camera) == 1.0)
    assert np.all(filter_ao(compute_ssao(empty, camera), empty, camera) == 1.0)


@pytest.fixture(scope="module")
def stepped_crease():
    """Left half: the crease scene; right half: the same scene 0.42 farther along the view axis,
    so column 160 is a 10 % depth step (the near half occludes the far one within range)."""
    camera = Camera(eye=(0.0, 3.0, 3.0), target=(0.0, 0.0, 0.0), width=320, height=240, near=0.5, far=50.0)
    d = convex_region_depth(camera, [FLOOR, WALL])
    d[:, 160:] = convex_region_depth(camera, [((0, 1, 0), -0.3), ((0, 0, 1), -0.3)])[:, 160:]
    depth = ndc_depth(camera, d)
    return camera, depth, compute_ssao(depth, camera, samples=16, radius=1.0, tile=4)


def test_dither_makes_a_period_four_pattern(stepped_crease):
    camera, depth, ao_raw = stepped_crease
    band = ao_raw[119:122, 20:140]  # along the crease, where the geometry barely changes
    assert band.mean() < 0.95
    assert (band[:, 4:] == band[:, :-4]).mean() > 0.95  # repeats every 4 columns ...
    assert (band[:, 1:] == band[:, :-1]).mean() < 0.5  # ... but not every column
    undithered = compute_ssao(depth, camera, samples=16, radius=1.0, tile=1)[119:122, 20:140]
    assert (undithered[:, 1:] == undithered[:, :-1]).mean() > 0.95


def tent_mean(image, tile):
    """The plain (not edge-aware) normalised tent average: each tile phase weighs the same."""
    taps = filter_taps(tile)
    window = np.outer(taps, taps)
    total = ndimage.correlate(image.astype(np.float64), window, mode="constant", cval=0.0)
    return total / ndimage.correlate(np.ones(image.shape), window, mode="constant", cval=0.0)


def near_depth_edge(depth, camera, tolerance=0.05, half=2):
    """Pixels whose (2 half + 1)^2 window holds an in-image neighbour beyond the tolerance."""
    lin = view_depth_from_ndc(depth, camera.near, camera.far)
    padded = np.pad(lin, half, constant_values=np.nan)
    edge = np.zeros(lin.shape, bool)
    h, w = lin.shape
    for dy in range(2 * half + 1):
        for dx in range(2 * half + 1):
            with np.errstate(invalid="ignore"):
                edge |= np.abs(padded[dy:dy + h, dx:dx + w] - lin) > tolerance * lin
    return edge


def test_filter_removes_the_dither_except_at_depth_edges(stepped_crease):
    camera, depth, ao_raw = stepped_crease
    ao = filter_ao(ao_raw, depth, camera, tile=4)
    plain = tent_mean(ao_raw, 4)
    edge = near_depth_edge(depth, camera)
    assert edge[:, 158:162].all() and edge.mean() < 0.02
    # away from depth edges the filter is the tile mean (image borders truncate both alike)
    np.testing.assert_allclose(ao[~edge], plain[~edge], rtol=0, atol=1e-6)
    assert np.abs(ao[edge] - plain[edge]).max() > 0.05
    # along the crease the period-4 pattern is gone
    band, raw_band = ao[117:124, 20:140], ao_raw[117:124, 20:140]
    assert np.abs(np.diff(band, axis=1)).max() < 0.1 * np.abs(np.diff(raw_band, axis=1)).max()
    # the far half is dark right at the step (occluded by the near half); none of that leaks
    # onto the unoccluded near side, which the plain mean would darken
    assert ao_raw[110:115, 160].mean() < 0.9 and np.all(ao_raw[110:115, 154:160] == 1.0)
    assert np.all(ao[110:113, 156:160] == 1.0) and plain[110:113, 158:160].max() < 1.0


# ---------------------------------------------------------------------------- filter


def flat_camera(width, height):
    return Camera(eye=(0, 0, 0), target=(0, 0, -1), width=width, height=height, near=0.1, far=100.0)


def test_filter_on_hand_built_row():
    camera = flat_camera(6, 1)
    depth = ndc_depth(camera, np.full((1, 6), 3.0))
    ao_raw = np.array([[0, 0, 0, 1, 1, 1]], np.float32)
    out = filter_ao(ao_raw, depth, camera, tile=4)
    # taps [1, 2, 2, 2, 1] truncated at the ends (the row factor 2 cancels)
    expected = np.array([[0, 1 / 7, 3 / 8, 5 / 8, 6 / 7, 1]], np.float32)
    assert np.array_equal(out, expected)
    assert np.array_equal(filter_ao(ao_raw, depth, camera, tile=1), ao_raw)


@pytest.mark.parametrize("tile", [2, 3, 4, 7])
def test_filter_averages_a_periodic_pattern_exactly(tile):
    camera = flat_camera(40, 30)
    rays = view_rays(camera)
    depth = ndc_depth(camera, 5.0 + 0.01 * rays[..., 0] * 5.0)  # gently tilted plane
    pattern = np.random.default_rng(tile).uniform(0.1, 1.0, (tile, tile)).astype(np.float32)
    ao_raw = np.tile(pattern, (30 // tile + 1, 40 // tile + 1))[:30, :40]
    out = filter_ao(ao_raw, depth, camera, tile=tile)
    h = tile // 2
    mean = np.float32(math.fsum(pattern.astype(np.float64).ravel()) / tile**2)
    assert np.all(out[h:-h, h:-h] == mean)


def test_filter_does_not_cross_a_depth_step():
    camera = flat_camera(32, 24)
    d = np.full((24, 32), 4.0)
    d[:, 16:] = 6.0  # 50 % step, far above the 5 % tolerance
    depth = ndc_depth(camera, d)
    rng = np.random.default_rng(0)
    ao_raw = np.where(d < 5.0, rng.uniform(0, 1, d.shape), 0.625).astype(np.float32)
    out = filter_ao(ao_raw, depth, camera, tile=4)
    assert np.all(out[:, 16:] == np.float32(0.625))  # the noisy side does not leak in
    assert not np.array_equal(out[:, :16], ao_raw[:, :16])  # but is smoothed on its own side
    # with a tolerance wider than the step the sides mix
    mixed = filter_ao(ao_raw, depth, camera, tile=4, depth_tolerance=1.0)
    assert not np.all(mixed[:, 16:18] == np.float32(0.625))


@settings(max_examples=25, deadline=None)
@given(value=st.floats(0.0, 1.0, width=32), seed=st.integers(0, 2**32 - 1),
       tolerance=st.floats(0.0, 0.5), tile=st.integers(1, 16))
def test_filter_is_exact_on_a_constant_image(value, seed, tolerance, tile):
    camera = flat_camera(13, 9)
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.0, 1.0, camera.shape).astype(np.float32)
    depth[rng.uniform(size=camera.shape) < 0.2] = 1.0
    out = filter_ao(np.full(camera.shape, value, np.float32), depth, camera, tile=tile,
                    depth_tolerance=tolerance)
    assert np.all(out[depth < 1.0] == np.float32(value)) and np.all(out[depth == 1.0] == 1.0)


# ---------------------------------------------------------------------------- reproducibility


def test_bits_do_not_depend_on_calls_or_threads(crease_scene):
    camera, depth, _ = crease_scene
    first = compute_ssao(depth, camera, seed=4)
    assert np.array_equal(first, compute_ssao(depth, camera, seed=4))
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 Numba threads")
    before = numba.get_num_threads()
    try:
        results = []
        for threads in (1, 2):
            numba.set_num_threads(threads)
            ao_raw = compute_ssao(depth, camera, seed=4)
            results.append((ao_raw, filter_ao(ao_raw, depth, camera), view_positions(depth, camera)))
    finally:
        numba.set_num_threads(before)
    for a, b in zip(*results):
        assert a.tobytes() == b.tobytes()
    assert first.tobytes() == results[0][0].tobytes()


def test_input_dtype_and_layout_are_converted(floor_scene):
    camera, depth = floor_scene
    reference = compute_ssao(depth, camera)
    assert np.array_equal(compute_ssao(np.asfortranarray(depth.astype(np.float64)), camera), reference)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize("change, message", [
    (dict(depth=np.zeros((3, 4), np.float32)), "shape"),
    (dict(depth=np.full((4, 6), np.nan, np.float32)), "NaN"),
    (dict(depth=np.full((4, 6), 1.5, np.float32)), r"\[0, 1\]"),
    (dict(depth=np.zeros((4, 6), np.int32)), "floating"),
    (dict(camera="camera"), "Camera"),
    (dict(samples=15), "even"),
    (dict(samples=0), "samples"),
    (dict(samples=258), "samples"),
    (dict(samples=16.0), "integer"),
    (dict(radius=0.0), "radius"),
    (dict(radius=-1.0), "radius"),
    (dict(radius=float("inf")), "radius"),
    (dict(bias=0.6), "bias"),
    (dict(bias=-0.1), "bias"),
    (dict(tile=0), "tile"),
    (dict(tile=17), "tile"),
    (dict(tile=True), "tile"),
    (dict(seed=-1), "seed"),
    (dict(seed=2**63), "seed"),
])
def test_bad_input_raises_parameter_error(change, message):
    args = dict(depth=np.full((4, 6), 0.5, np.float32), camera=flat_camera(6, 4))
    args.update(change)
    depth, camera = args.pop("depth"), args.pop("camera")
    with pytest.raises(ParameterError, match=message):
        compute_ssao(depth, camera, **args)


def test_bad_filter_input_raises_parameter_error():
    camera = flat_camera(6, 4)
    depth = np.full((4, 6), 0.5, np.float32)
    ao_raw = np.ones((4, 6), np.float32)
    with pytest.raises(ParameterError, match="ao_raw"):
        filter_ao(ao_raw[:, :5], depth, camera)
    with pytest.raises(ParameterError, match="NaN"):
        filter_ao(np.full((4, 6), np.nan, np.float32), depth, camera)
    with pytest.raises(ParameterError, match="depth_tolerance"):
        filter_ao(ao_raw, depth, camera, depth_tolerance=-0.1)
    with pytest.raises(ParameterError, match="tile"):
        filter_ao(ao_raw, depth, camera, tile=0)
    with pytest.raises(ParameterError):
        ssao_kernel(3)
    with pytest.raises(ParameterError):
        dither_rotations(tile=20)
