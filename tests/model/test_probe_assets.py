"""Probes users bring: Radiance RGBE and PFM files, and the probe rotation about +Y."""
import math

import numpy as np
import pytest

from hybridocc.errors import HybridoccError, InputFileError, ParameterError
from hybridocc.stages.sampling import sample_probe, texel_owners
from hybridocc.model.probe import (Probe, latlong_column_phi, load_probe, lookup, rotate_y, save_probe, texel_solid_angles,
                                   texel_directions)


def rgbe_encode(rgb):
    """Ward's RGBE encoding written out here (not the library's): shared exponent E with
    max < 2^E, mantissas floor(c * 256 / 2^E); black below 1e-32."""
    rgb = np.asarray(rgb, np.float64)
    out = np.zeros(rgb.shape[:-1] + (4,), np.uint8)
    top = rgb.max(axis=-1)
    for idx in np.ndindex(top.shape):
        if top[idx] < 1e-32:
            continue
        _, e = math.frexp(top[idx])  # top = m 2^e, m in [0.5, 1): top < 2^e
        out[idx + (slice(0, 3),)] = np.floor(rgb[idx] * 256.0 / 2.0 ** e).astype(np.uint8)
        out[idx + (3,)] = e + 128
    return out


def write_flat_rgbe(path, rgbe):
    """An uncompressed (flat) Radiance file of (H, W, 4) RGBE bytes, rows top first."""
    h, w = rgbe.shape[:2]
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode("ascii")
    with open(path, "wb") as f:
        f.write(header + np.ascontiguousarray(rgbe).tobytes())


def write_pfm(path, rgb, *, little_endian=True, grey=False):
    """A PFM file written out here: rows bottom first, scale < 0 means little-endian."""
    data = np.asarray(rgb, np.float32)
    data = data[..., 0] if grey else data
    h, w = data.shape[:2]
    dtype = "<f4" if little_endian else ">f4"
    head = f"{'Pf' if grey else 'PF'}\n{w} {h}\n{-1.0 if little_endian else 1.0}\n".encode("ascii")
    with open(path, "wb") as f:
        f.write(head + np.ascontiguousarray(data[::-1]).astype(dtype).tobytes())


def test_rgbe_file_decodes_to_mantissa_times_power_of_two(tmp_path):
    rng = np.random.default_rng(1)
    rad = (rng.random((8, 16, 3)) * 10.0 ** rng.uniform(-3, 3, (8, 16, 1))).astype(np.float32)
    rad[0, 0] = 0.0
    rgbe = rgbe_encode(rad)
    rgbe[0, :2] = (1, 3, 5, 130)  # never 2, 2 at a scanline start (that would read as RLE)
    write_flat_rgbe(tmp_path / "p.hdr", rgbe)
    got = load_probe(tmp_path / "p.hdr").radiance
    m, e = rgbe[..., :3].astype(np.float64), rgbe[..., 3].astype(np.float64)
    expected = np.where(e[..., None] > 0, m * 2.0 ** (e[..., None] - 136.0), 0.0).astype(np.float32)
    assert np.array_equal(got, expected)


def test_same_radiance_as_exr_and_rgbe_gives_the_same_lights_within_quantisation(tmp_path):
    """RGBE stores each channel c of a texel as floor(c 256 / 2^E) 2^(E-8) (or that plus half a
    unit), where 2^(E-1) <= max channel < 2^E: the error is below 2^(E-8) <= max / 128.  A light's
    irradiance is sum(radiance * omega) over its texels, which texel_owners fixes by the shape
    alone, so |E_rgbe - E_exr| <= sum over its texels of 2^(E-8) omega (plus float64 rounding)."""
    cv2 = pytest.importorskip("cv2", reason="opencv-python-headless writes the RLE .hdr file")
    rng = np.random.default_rng(2)
    rad = (rng.random((32, 64, 3)) * 10.0 ** rng.uniform(-2, 2, (32, 64, 1))).astype(np.float32)
    rad[5, 9] = (400.0, 300.0, 200.0)  # a sun
    exr, hdr = tmp_path / "p.exr", tmp_path / "p.hdr"
    save_probe(exr, Probe(rad))
    assert cv2.imwrite(str(hdr), np.ascontiguousarray(rad[..., ::-1]))  # OpenCV writes BGR
    a, b = load_probe(exr), load_probe(hdr)
    assert b.layout == "latlong" and b.shape == a.shape
    top = rad.astype(np.float64).max(axis=2)
    unit = 2.0 ** (np.floor(np.log2(top)) + 1.0 - 8.0)  # 2^(E-8)
    assert np.all(np.abs(b.radiance.astype(np.float64) - rad) <= unit[..., None])
    n = 32
    la, lb = sample_probe(a, n), sample_probe(b, n)
    assert np.array_equal(la.directions, lb.directions)
    owner = texel_owners(a, la.directions).ravel()
    omega = texel_solid_angles(a).ravel()
    bound = np.bincount(owner, weights=unit.ravel() * omega, minlength=n)
    diff = np.abs(la.irradiance - lb.irradiance)
    assert np.all(diff <= bound[:, None] * (1 + 1e-9) + 1e-12)
    assert diff.max() > 0  # the quantisation is really there (the test could fail)


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("grey", [False, True])
def test_pfm_is_read_exactly_top_row_first(tmp_path, little_endian, grey):
    rng = np.random.default_rng(3)
    rad = rng.random((4, 4, 3)).astype(np.float32) * 7
    if grey:
        rad[...] = rad[..., :1]
    write_pfm(tmp_path / "p.pfm", rad, little_endian=little_endian, grey=grey)
    probe = load_probe(tmp_path / "p.pfm")
    assert probe.layout == "angular"
    assert np.array_equal(probe.radiance, rad)


def test_rgbe_with_bad_header_is_one_clear_error(tmp_path):
    path = tmp_path / "bad.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=nonsense\n\n-Y 4 x\n")
    with pytest.raises(InputFileError, match="bad or truncated Radiance RGBE") as info:
        load_probe(path)
    assert "\n" not in str(info.value)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 64)
    with pytest.raises(InputFileError, match="not an OpenEXR, Radiance RGBE .* or PFM"):
        load_probe(path)


def test_truncated_pfm_is_an_error(tmp_path):
    write_pfm(tmp_path / "p.pfm", np.ones((4, 8, 3), np.float32))
    data = (tmp_path / "p.pfm").read_bytes()
    (tmp_path / "p.pfm").write_bytes(data[:-16])
    with pytest.raises(InputFileError, match="truncated PFM"):
        load_probe(tmp_path / "p.pfm")


# ---------------------------------------------------------------------------------------------
# rotation about +Y

def test_rotation_sense_is_mitsubas_to_world_rotate_y():
    """R_y(90) turns +X to -Z and -Z to -X (right-handed about +Y, as Mitsuba's rotate)."""
    assert np.allclose(rotate_y([1.0, 0.0, 0.0], 90.0), [0.0, 0.0, -1.0], atol=1e-15)
    assert np.allclose(rotate_y([0.0, 0.0, -1.0], 90.0), [-1.0, 0.0, 0.0], atol=1e-15)
    # a probe whose only light is at +X of its own frame (u = 0.25, equator) lights from -Z
    rad = np.zeros((32, 64, 3), np.float32)
    rad[15:17, 15:17] = 1.0
    lights = sample_probe(Probe(rad, rotation=90.0), 64)
    brightest = lights.directions[np.argmax(lights.irradiance[:, 0])]
    assert brightest[2] < -0.9


@pytest.mark.parametrize("k", [1, 5, -3, 64 + 7])
def test_latlong_rotation_by_whole_columns_is_the_rolled_image_exactly(k):
    rng = np.random.default_rng(4)
    rad = rng.random((32, 64, 3)).astype(np.float32)
    turned = Probe(rad, rotation=k * 360.0 / 64)
    rolled = Probe(np.roll(rad, -k, axis=1))
    d_turned = texel_directions(turned)
    assert np.array_equal(d_turned, np.roll(texel_directions(rolled), k, axis=1))  # bit for bit
    lights_t, lights_r = sample_probe(turned, 48), sample_probe(rolled, 48)
    assert np.array_equal(texel_owners(turned, lights_t.directions),
                          np.roll(texel_owners(rolled, lights_r.directions), k, axis=1))
    # the same texels with the same weights, summed in another order: float64 rounding apart
    assert np.allclose(lights_t.irradiance, lights_r.irradiance, rtol=1e-13, atol=0)
    centres = texel_directions(rolled).reshape(-1, 3)
    assert np.array_equal(lookup(turned, centres), lookup(rolled, centres))


def test_angular_rotation_turns_directions_and_lookup_consistently():
    rng = np.random.default_rng(5)
    rad = rng.random((16, 16, 3)).astype(np.float32)
    plain, turned = Probe(rad, "angular"), Probe(rad, "angular", rotation=37.0)
    d0 = texel_directions(plain)
    assert np.allclose(texel_directions(turned), rotate_y(d0, 37.0), rtol=0, atol=1e-15)
    inside = np.linalg.norm(np.stack(np.meshgrid(np.arange(16) + 0.5, np.arange(16) + 0.5), -1) / 8 - 1, axis=-1) < 0.9
    assert np.array_equal(lookup(turned, rotate_y(d0, 37.0)[inside]), rad[inside])


def test_rotation_zero_changes_nothing_and_bad_rotations_are_refused():
    rad = np.random.default_rng(6).random((8, 16, 3)).astype(np.float32)
    assert np.array_equal(texel_directions(Probe(rad)), texel_directions(Probe(rad, rotation=0.0)))
    phi = latlong_column_phi(16)
    assert np.array_equal(phi, 2.0 * np.pi * ((np.arange(16) + 0.5) / 16))
    for bad in (float("nan"), float("inf"), "90", True):
        with pytest.raises(ParameterError, match="probe rotation"):
            Probe(rad, rotation=bad)
    assert "rotation=30.0" in repr(Probe(rad).rotated(30))


def test_render_settings_probe_rotation_reaches_the_lights():
    import hybridocc as ho
    from hybridocc.inputs import resolve_lights
    probe, lights, info = resolve_lights(None, None, 16, rotation=45.0)
    assert info["rotation_deg"] == 45.0 and probe.rotation == 45.0
    assert np.array_equal(lights.irradiance, sample_probe(ho.default_probe().rotated(45.0), 16).irradiance)
    with pytest.raises(HybridoccError, match="probe_rotation"):
        ho.RenderSettings(probe_rotation=float("nan"))


def test_the_repository_hdr_probe_is_the_default_sky_within_rgbe_quantisation():
    from pathlib import Path

    from hybridocc.model.probe import default_probe
    probe = load_probe(Path(__file__).resolve().parents[2] / "data" / "sky.hdr")
    assert probe.layout == "latlong" and probe.shape == (64, 128)
    exact = default_probe(128).radiance.astype(np.float64)
    unit = 2.0 ** (np.floor(np.log2(exact.max(axis=2))) + 1.0 - 8.0)
    assert np.all(np.abs(probe.radiance - exact) <= unit[..., None])
