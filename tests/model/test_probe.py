"""Tests of hybridocc.probe: conventions, quadrature, built-in probes, validation, EXR files."""
import hashlib
import math
import os

import numpy as np
import OpenEXR
import pytest

from hybridocc import probe_integral
from hybridocc.model import probe as P
from hybridocc.errors import InputFileError, ParameterError, ProbeError
from hybridocc.model.probe import Probe, default_probe, load_probe, lookup, save_probe, sun_direction, texel_directions, texel_solid_angles, uniform_probe

FOUR_PI = 4.0 * np.pi


def index_probe(height, width, layout="latlong"):
    """A probe whose texel (row, col) holds (k, k, k), k = row * width + col (exact in float32)."""
    k = np.arange(height * width, dtype=np.float32).reshape(height, width)
    return Probe(np.repeat(k[..., None], 3, axis=2), layout)


def texel_of(probe, direction):
    k = int(lookup(probe, np.asarray(direction, np.float64))[0])
    return divmod(k, probe.width)


def write_exr(path, channels):
    # OpenEXR 3.5's File() reads a strided array as if it were contiguous: always pass copies
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {k: np.ascontiguousarray(v) for k, v in channels.items()}).write(str(path))


# ---------------------------------------------------------------------------------------------
# lat-long convention (Mitsuba 3 envmap)

@pytest.mark.parametrize("height,width", [(8, 16), (5, 12), (64, 128)])
def test_latlong_hand_checked_directions(height, width):
    probe = index_probe(height, width)
    eps = 1e-3  # off the equator / the seam, so the containing texel is unambiguous
    assert texel_of(probe, (0, 1, 0))[0] == 0                      # +Y: top row
    assert texel_of(probe, (0, -1, 0))[0] == height - 1            # -Y: bottom row
    row_below_equator = height // 2
    assert texel_of(probe, (eps, -eps, -1)) == (row_below_equator, 0)       # -Z: u = 0+, seam
    assert texel_of(probe, (-eps, -eps, -1)) == (row_below_equator, width - 1)  # -Z: u = 1-
    assert texel_of(probe, (1, -eps, eps))[1] == width // 4        # +X: u = 0.25
    assert texel_of(probe, (-eps, -eps, 1))[1] == width // 2       # +Z: u = 0.5
    assert texel_of(probe, (-1, -eps, -eps))[1] == (3 * width) // 4  # -X: u = 0.75


def test_latlong_texel_directions_match_mitsuba_formula():
    height, width = 6, 10
    d = texel_directions(Probe(np.zeros((height, width, 3)), "latlong"))
    assert d.shape == (height, width, 3) and d.dtype == np.float64
    u = np.arctan2(d[..., 0], -d[..., 2]) / (2 * np.pi)
    u = np.where(u < 0, u + 1, u)
    v = np.arccos(d[..., 1]) / np.pi
    cols, rows = np.meshgrid(np.arange(width), np.arange(height))
    np.testing.assert_allclose(u, (cols + 0.5) / width, atol=1e-14)
    np.testing.assert_allclose(v, (rows + 0.5) / height, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-15)
    assert np.all(d[0, :, 1] > 0.9)  # row 0 is next to +Y


@pytest.mark.parametrize("height,width", [(1, 1), (1, 2), (3, 5), (256, 512), (1000, 2000)])
def test_latlong_solid_angles_sum_to_4pi(height, width):
    omega = texel_solid_angles(Probe(np.zeros((height, width, 3), np.float32), "latlong"))
    assert omega.shape == (height, width) and np.all(omega > 0)
    assert abs(omega.sum() / FOUR_PI - 1.0) < 1e-12


def test_latlong_solid_angle_is_the_exact_band_area():
    height, width = 7, 9
    omega = texel_solid_angles(Probe(np.zeros((height, width, 3)), "latlong"))
    edges = np.pi * np.arange(height + 1) / height
    exact = (2 * np.pi / width) * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    np.testing.assert_allclose(omega, np.broadcast_to(exact[:, None], omega.shape), rtol=1e-13)


@pytest.mark.parametrize("height,width", [(4, 8), (5, 7), (32, 64)])
def test_latlong_lookup_round_trips_texel_directions(height, width):
    probe = index_probe(height, width)
    np.testing.assert_array_equal(lookup(probe, texel_directions(probe)), probe.radiance)


def test_lookup_normalises_and_keeps_leading_shape():
    probe = index_probe(8, 16)
    d = texel_directions(probe)[:3, :4] * 7.5
    out = lookup(probe, d)
    assert out.shape == (3, 4, 3) and out.dtype == np.float32
    np.testing.assert_array_equal(out, probe.radiance[:3, :4])


@pytest.mark.parametrize("bad", [np.zeros(3), [[1.0, np.nan, 0.0]], np.ones((2, 2)), [[0.0, 0.0, 0.0]]])
def test_lookup_rejects_bad_directions(bad):
    with pytest.raises(ParameterError):
        lookup(uniform_probe(), bad if np.asarray(bad).ndim else [bad])


def test_lookup_rejects_zero_vector():
    with pytest.raises(ParameterError, match="non-zero"):
        lookup(uniform_probe(), np.zeros(3))


# ---------------------------------------------------------------------------------------------
# angular map convention (Debevec)

def test_angular_centre_edges_and_axes():
    side = 9  # odd: a texel sits on the exact centre and on the middle row / column
    d = texel_directions(Probe(np.zeros((side, side, 3)), "angular"))
    mid = side // 2
    np.testing.assert_array_equal(d[mid, mid], [0.0, 0.0, -1.0])        # centre = -Z
    right, left, top, bottom = d[mid, side - 1], d[mid, 0], d[0, mid], d[side - 1, mid]
    # the outermost texel of the middle row has r = 8/9: theta = 160 deg from -Z, towards +X
    theta = np.pi * (1 - 1 / side)
    np.testing.assert_allclose(right, [np.sin(theta), 0, -np.cos(theta)], atol=1e-15)
    assert right[0] > 0 and right[2] > 0.9                            # +X hemisphere, near +Z
    assert left[0] < 0 and left[2] > 0.9
    assert top[1] > 0 and top[2] > 0.9 and bottom[1] < 0              # row 0 is v = +1 (up)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-15)


def test_angular_quarter_radius_is_plus_x():
    # W = 10: column 7 has u = 0.5, i.e. theta = pi/2; on the two middle rows v = +-0.1
    side = 10
    d = texel_directions(Probe(np.zeros((side, side, 3)), "angular"))
    for row in (4, 5):
        x, y, z = d[row, 7]
        u, v = 0.5, (0.1 if row == 4 else -0.1)
        r = np.hypot(u, v)
        np.testing.assert_allclose([x, y, z], [u / r * np.sin(np.pi * r), v / r * np.sin(np.pi * r),
                                               -np.cos(np.pi * r)], atol=1e-15)
        assert x > 0.95


def test_angular_solid_angles():
    side = 7
    omega = texel_solid_angles(Probe(np.zeros((side, side, 3)), "angular"))
    assert omega[0, 0] == 0.0 and omega[0, side - 1] == 0.0        # corners are outside the disc
    assert omega[side // 2, side // 2] == pytest.approx(np.pi ** 2 * (2 / side) ** 2, rel=1e-15)
    assert np.all(omega >= 0)


@pytest.mark.parametrize("side,bound", [(8, 6e-3), (16, 6e-4), (64, 3e-6), (256, 4e-7), (512, 4e-8)])
def test_angular_quadrature_close_to_4pi(side, bound):
    # the midpoint rule over-estimates 4 pi by the measured amounts documented in the docstring
    omega = texel_solid_angles(Probe(np.zeros((side, side, 3), np.float32), "angular"))
    excess = omega.sum() / FOUR_PI - 1.0
    assert 0.0 < excess < bound


def test_angular_lookup_round_trips_inside_texels():
    for side in (7, 16):
        probe = index_probe(side, side, "angular")
        inside = texel_solid_angles(probe) > 0
        got = lookup(probe, texel_directions(probe))
        np.testing.assert_array_equal(got[inside], probe.radiance[inside])


def test_angular_lookup_hand_checked():
    probe = index_probe(9, 9, "angular")
    assert texel_of(probe, (0, 0, -1)) == (4, 4)
    assert texel_of(probe, (1, 0, 0)) == (4, 6)    # u = 0.5 lies in column floor(0.75 * 9) = 6
    assert texel_of(probe, (0, 1, 0)) == (2, 4)    # v = 0.5 lies in row floor(0.25 * 9) = 2
    assert texel_of(probe, (0, 0, 1)) == (4, 8)    # the rim point (1, 0)


# ---------------------------------------------------------------------------------------------
# integral and built-in probes

@pytest.mark.parametrize("width", [2, 64, 512])
def test_uniform_probe_integral(width):
    probe = uniform_probe((0.5, 1.0, 2.0), width=width)
    assert probe.shape == (width // 2, width) and probe.layout == "latlong"
    np.testing.assert_allclose(probe_integral(probe), FOUR_PI * np.array([0.5, 1.0, 2.0]), rtol=1e-14)


def test_integral_matches_plain_sum():
    rng = np.random.default_rng(3)
    for probe in (Probe(rng.random((16, 32, 3)) * 5), Probe(rng.random((15, 15, 3)), "angular")):
        plain = (probe.radiance.astype(np.float64) * texel_solid_angles(probe)[..., None]).sum(axis=(0, 1))
        np.testing.assert_allclose(probe_integral(probe), plain, rtol=1e-13)


def test_angular_outside_texels_do_not_count():
    rad = np.ones((6, 6, 3), np.float32)
    outside = texel_solid_angles(Probe(rad, "angular")) == 0
    rad2 = rad.copy()
    rad2[outside] = 1e6
    assert outside.any()
    np.testing.assert_array_equal(probe_integral(Probe(rad, "angular")), probe_integral(Probe(rad2, "angular")))


def test_default_probe_parameters():
    probe = default_probe(256)
    assert probe.shape == (128, 256) and probe.layout == "latlong" and probe.radiance.dtype == np.float32
    d, omega = texel_directions(probe), texel_solid_angles(probe)
    rad = probe.radiance.astype(np.float64)
    ground = d[..., 1] < 0
    np.testing.assert_array_equal(rad[ground], np.broadcast_to(np.float32(P.GROUND), rad[ground].shape))
    top = rad[0, 0]
    horizon = rad[probe.height // 2 - 1, 0]
    assert top[2] > top[0] and horizon.sum() > top.sum()            # bluish, brighter at the horizon
    # every sky texel is the documented blend, with the documented colours (probe_and_lights.md):
    # (1 - w) horizon + w zenith, w = sqrt(y), zenith (0.2, 0.36, 0.72), horizon (1.08, 1.14, 1.2)
    sky = (d[..., 1] >= 0) & (rad[..., 0] < 50)
    w = np.sqrt(d[..., 1][sky])[:, None]
    expected = (1 - w) * np.array([1.08, 1.14, 1.2]) + w * np.array([0.2, 0.36, 0.72])
    np.testing.assert_allclose(rad[sky], expected, rtol=1e-6)
    # the sun: brightest texels, around the sun direction, integral independent of resolution
    sun = rad[..., 0] > 50
    s = sun_direction()
    np.testing.assert_allclose(s, [np.sin(np.radians(40)) * np.cos(np.radians(50)), np.sin(np.radians(50)),
                                   -np.cos(np.radians(40)) * np.cos(np.radians(50))])
    assert np.all(d[sun] @ s >= np.cos(np.radians(2.5)))
    assert np.argmax(rad[..., 0]) in np.flatnonzero(sun.ravel())
    disc = 2 * np.pi * (1 - np.cos(np.radians(2.5)))
    np.testing.assert_allclose((rad[sun] * omega[sun][:, None]).sum(axis=0), 360 * np.array([1.0, 0.93, 0.82]) * disc,
                               rtol=1e-6)
    # on an upward plane the sun gives very roughly half the irradiance
    up = omega * np.maximum(d[..., 1], 0)
    e_sun = (rad[sun] * up[sun][:, None]).sum(axis=0)
    e_all = (rad * up[..., None]).sum(axis=(0, 1))
    assert np.all((0.3 < e_sun / e_all) & (e_sun / e_all < 0.65))


def test_default_probe_small_width_still_has_a_sun_and_is_deterministic():
    a, b = default_probe(8), default_probe(8)
    np.testing.assert_array_equal(a.radiance, b.radiance)
    d = texel_directions(a).reshape(-1, 3)
    brightest = np.argmax(a.radiance[..., 0].ravel())
    assert brightest == np.argmax(d @ sun_direction())


@pytest.mark.parametrize("width", [3, 2, 0, 7.0, True, "512", 16386])
def test_default_probe_width_validation(width):
    with pytest.raises(ParameterError):
        default_probe(width)


@pytest.mark.parametrize("radiance,width", [(-1.0, 8), (np.nan, 8), ((1, 2), 8), (1.0, 5), (1.0, 0)])
def test_uniform_probe_validation(radiance, width):
    with pytest.raises(ParameterError):
        uniform_probe(radiance, width=width)


# ---------------------------------------------------------------------------------------------
# Probe validation

def test_probe_stores_read_only_float32_copy():
    src = np.ones((2, 4, 3), np.float64)
    probe = Probe(src)
    src[0, 0, 0] = 5
    assert probe.radiance.dtype == np.float32 and probe.radiance.flags.c_contiguous
    assert probe.radiance[0, 0, 0] == 1.0
    with pytest.raises(ValueError):
        probe.radiance[0, 0, 0] = 2.0
    assert "latlong" in repr(probe)


def test_bad_texels_are_counted_and_located():
    rad = np.ones((4, 6, 3), np.float32)
    rad[1, 2, 0] = np.nan
    rad[3, 0, 1] = -0.5
    rad[3, 1, 2] = -1.0
    rad[2, 5] = np.inf
    with pytest.raises(ProbeError) as info:
        Probe(rad)
    msg = str(info.value)
    assert "1 NaN" in msg and "1 Inf" in msg and "2 negative" in msg
    assert "row 1, col 2" in msg


@pytest.mark.parametrize("value,word", [(np.nan, "NaN"), (np.inf, "Inf"), (-np.inf, "Inf"), (-1e-30, "negative")])
def test_each_kind_of_bad_texel(value, word):
    rad = np.zeros((2, 2, 3))
    rad[1, 1, 2] = value
    with pytest.raises(ProbeError, match=f"1 {word}"):
        Probe(rad)


def test_float64_overflowing_float32_is_inf():
    with pytest.raises(ProbeError, match="2 Inf"):
        Probe(np.full((1, 2, 3), 1e300))


def test_negative_zero_is_fine():
    Probe(np.full((1, 2, 3), -0.0))


@pytest.mark.parametrize("shape", [(4, 8), (4, 8, 4), (4, 8, 1), (0, 8, 3), (4, 0, 3), (2, 4, 3, 1)])
def test_wrong_shapes(shape):
    with pytest.raises(ProbeError, match="shape|sides"):
        Probe(np.zeros(shape))


def test_angular_must_be_square_and_layout_must_be_known():
    with pytest.raises(ProbeError, match="square"):
        Probe(np.zeros((4, 8, 3)), "angular")
    with pytest.raises(ParameterError, match="layout"):
        Probe(np.zeros((4, 8, 3)), "cubemap")
    with pytest.raises(ProbeError, match="dtype"):
        Probe(np.full((1, 2, 3), "a"))


def test_functions_want_a_probe():
    for fn in (texel_directions, texel_solid_angles, probe_integral):
        with pytest.raises(ProbeError):
            fn(np.zeros((4, 8, 3)))


# ---------------------------------------------------------------------------------------------
# EXR files

def test_exr_round_trip_is_bit_exact(tmp_path):
    rng = np.random.default_rng(7)
    rad = (rng.random((16, 32, 3)) * 10.0 ** rng.integers(-30, 30, (16, 32, 3))).astype(np.float32)
    rad[0, 0] = [0.0, np.finfo(np.float32).tiny, np.finfo(np.float32).max]
    probe = Probe(rad)
    path = tmp_path / "probe.exr"
    save_probe(path, probe)
    back = load_probe(path)
    assert back.layout == "latlong"
    assert back.radiance.dtype == np.float32
    np.testing.assert_array_equal(back.radiance.view(np.uint32), probe.radiance.view(np.uint32))
    header = OpenEXR.File(str(path), header_only=True).header()
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    assert sorted(os.listdir(tmp_path)) == ["probe.exr"]          # no temporary file left


def test_save_overwrites_atomically_and_angular_round_trip(tmp_path):
    path = str(tmp_path / "a.exr")
    save_probe(path, uniform_probe(1.0, width=8))
    probe = Probe(np.random.default_rng(1).random((9, 9, 3)), "angular")
    save_probe(path, probe)
    back = load_probe(path)
    assert back.layout == "angular"
    np.testing.assert_array_equal(back.radiance, probe.radiance)
    assert os.listdir(tmp_path) == ["a.exr"]


def test_half_float_rgba_exr_loads(tmp_path):
    rng = np.random.default_rng(2)
    half = (rng.random((4, 8, 3)) * 100).astype(np.float16)
    path = tmp_path / "half.exr"
    write_exr(path, {"R": half[..., 0], "G": half[..., 1], "B": half[..., 2],
                     "A": np.full((4, 8), -1.0, np.float16)})  # alpha is ignored, even if negative
    probe = load_probe(path)
    assert probe.radiance.dtype == np.float32
    np.testing.assert_array_equal(probe.radiance, half.astype(np.float32))


def test_grouped_rgb_channels_load(tmp_path):
    rgb = np.random.default_rng(5).random((8, 8, 3)).astype(np.float32)
    path = tmp_path / "grouped.exr"
    write_exr(path, {"RGB": rgb})
    np.testing.assert_array_equal(load_probe(path, layout="angular").radiance, rgb)


def test_layout_auto_and_explicit(tmp_path):
    path = tmp_path / "odd.exr"
    save_probe(path, Probe(np.ones((4, 12, 3))))
    with pytest.raises(ProbeError, match="layout="):
        load_probe(path)
    assert load_probe(path, layout="latlong").shape == (4, 12)
    with pytest.raises(ProbeError, match="square"):
        load_probe(path, layout="angular")
    with pytest.raises(ParameterError):
        load_probe(path, layout="cube")


def test_missing_and_non_exr_files(tmp_path):
    missing = tmp_path / "nope.exr"
    with pytest.raises(InputFileError, match="nope.exr"):
        load_probe(missing)
    with pytest.raises(InputFileError, match="is a directory"):
        load_probe(tmp_path)                                        # a folder is not a file, and says so
    text = tmp_path / "probe.exr"
    text.write_text("this is not an image")
    with pytest.raises(InputFileError, match="not an OpenEXR"):
        load_probe(text)
    truncated = tmp_path / "cut.exr"
    save_probe(tmp_path / "full.exr", uniform_probe(1.0, width=64))
    truncated.write_bytes((tmp_path / "full.exr").read_bytes()[:40])
    with pytest.raises(InputFileError, match="cut.exr"):
        load_probe(truncated)


def test_exr_without_rgb_channels(tmp_path):
    path = tmp_path / "y.exr"
    write_exr(path, {"Y": np.ones((4, 8), np.float32)})
    with pytest.raises(InputFileError, match="channel"):
        load_probe(path)


def test_exr_with_nan_names_the_file(tmp_path):
    path = tmp_path / "nan.exr"
    rgb = np.ones((4, 8, 3), np.float32)
    rgb[2, 3, 1] = np.nan
    write_exr(path, {"RGB": rgb})
    with pytest.raises(ProbeError, match=r"nan\.exr.*1 NaN.*row 2, col 3"):
        load_probe(path)


def test_save_into_missing_folder(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        save_probe(tmp_path / "no" / "p.exr", uniform_probe())


def test_radiance_digest_is_the_sha256_of_the_little_endian_texels_and_kept():
    radiance = np.random.default_rng(5).random((4, 8, 3)).astype(np.float32)
    probe = Probe(radiance)
    want = hashlib.sha256(radiance.astype("<f4").tobytes()).hexdigest()
    assert probe.radiance_digest() == want and probe.radiance_digest() is probe.radiance_digest()
    assert probe.rotated(30.0).radiance_digest() == want  # the same texels, turned
    assert Probe(radiance * 2).radiance_digest() != want


# ---------------------------------------------------------------------------------------------
# rotations of any size (issue 29: 1e307 degrees made NaN directions, then a crash in sampling)

HUGE_ROTATIONS = [1e307, -1e307, 1e300, 2.5e305, 7.2e5 + 33.25, -1e20, 360.0, -720.0, 1e16 + 2.0]


@pytest.mark.parametrize("rotation", HUGE_ROTATIONS)
@pytest.mark.parametrize("layout,shape", [("latlong", (8, 16)), ("angular", (9, 9))])
def test_a_huge_rotation_is_the_same_angle_reduced_mod_360(rotation, layout, shape):
    """|rotation| >= 360 turns the probe exactly as math.fmod(rotation, 360) does (fmod is exact),
    with finite directions; probe.rotation keeps the value given."""
    rad = np.random.default_rng(3).random(shape + (3,)).astype(np.float32)
    reduced = math.fmod(rotation, 360.0)
    turned, same = Probe(rad, layout, rotation=rotation), Probe(rad, layout, rotation=reduced)
    directions = texel_directions(turned)
    assert np.isfinite(directions).all()
    assert np.array_equal(directions, texel_directions(same))
    rays = np.random.default_rng(4).normal(size=(64, 3))
    assert np.array_equal(lookup(turned, rays), lookup(same, rays))
    assert turned.rotation == rotation and P.reduced_degrees(rotation) == reduced


@pytest.mark.parametrize("rotation", [0.0, -0.0, 1e-300, 0.5, 33.0, -63.0, 359.9999999999999, -359.99, 180.0])
def test_a_rotation_within_360_is_used_as_given(rotation):
    """The bits of every rotation that was already in range are today's: reduced_degrees is the
    identity there (the golden and rotation tests hold the rendered bits)."""
    reduced = P.reduced_degrees(rotation)
    assert reduced == rotation and math.copysign(1.0, reduced) == math.copysign(1.0, rotation)


def test_turning_a_probe_past_float64_is_one_clear_line():
    probe = uniform_probe(1.0, 8).rotated(1e308)
    with pytest.raises(ParameterError, match="overflows float64") as info:
        probe.rotated(1e308)
    assert "\n" not in str(info.value)
