"""The picture: the preview operator and --exposure, the optional probe background layer."""
import json

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.errors import ParameterError
from hybridocc.io import encode_srgb8, preview_srgb, read_exr, tonemap_srgb
from hybridocc.model.probe import Probe
from hybridocc.pipeline import LAYERS

SMALL = dict(width=33, height=33, lights=4, shadow_resolution=32, ssao_samples=4)


def test_preview_is_radiance_times_two_to_the_ev_clipped_then_srgb():
    rgb = np.array([[[0.0, 0.25, 0.5], [1.0, 2.0, -1.0]]], np.float32)
    assert np.array_equal(preview_srgb(rgb), encode_srgb8(np.clip(rgb.astype(np.float64), 0, 1)))
    assert np.array_equal(preview_srgb(rgb, 1), encode_srgb8(np.clip(rgb.astype(np.float64) * 2, 0, 1)))
    assert np.array_equal(preview_srgb(rgb, -2), encode_srgb8(np.clip(rgb.astype(np.float64) / 4, 0, 1)))
    assert preview_srgb(rgb, 0)[0, 1].tolist() == [255, 255, 0]
    assert np.array_equal(preview_srgb(rgb, None), tonemap_srgb(rgb))
    for bad in (float("nan"), 100.0, "1", True):
        with pytest.raises(ParameterError, match="exposure"):
            preview_srgb(rgb, bad)


@pytest.mark.parametrize("flag, expected", [([], 0.0), (["--exposure", "1.5"], 1.5), (["--exposure", "auto"], None)])
def test_render_writes_the_preview_at_the_asked_exposure(tmp_path, flag, expected):
    import imageio.v3 as iio
    out = tmp_path / "r"
    assert main(["render", "sphere", "--width", "32", "--height", "24", "--lights", "4", "--shadow-res", "32",
                 "--ssao-samples", "4", "--quiet", *flag, "--out", str(out)]) == 0
    final = read_exr(out / "buffers.exr")["final"]
    assert np.array_equal(iio.imread(out / "final.png"), preview_srgb(final, expected))
    assert json.loads((out / "manifest.json").read_text())["preview"]["exposure_ev"] == expected


def test_bad_exposure_is_one_line_exit_2(tmp_path, capsys):
    assert main(["render", "sphere", "--exposure", "bright", "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.strip().count("\n") == 0
    assert not (tmp_path / "r").exists()


def index_probe(height=16, width=32):
    k = np.arange(height * width, dtype=np.float32).reshape(height, width)
    return Probe(np.repeat(k[..., None], 3, axis=2))


@pytest.mark.parametrize("rotation, column", [(0.0, 0), (90.0, 8)])
def test_background_layer_shows_the_probe_and_keeps_every_other_bit(rotation, column):
    """A camera at height 1 looking down -Z over the plane y = 0: the centre pixel's ray is
    exactly -Z, the lat-long seam (u = 0, v = 0.5: row 8, column 0); turned 90 deg (+X of the
    image goes to world -Z), it sees u = 0.25, column 8."""
    probe = index_probe()
    cam = ho.Camera((0.0, 1.0, 5.0), (0.0, 1.0, 0.0), fov_y=40.0, near=0.1, far=50.0, width=33, height=33)
    plain = ho.render("plane", probe, camera=cam, probe_rotation=rotation, **SMALL)
    shown = ho.render("plane", probe, camera=cam, probe_rotation=rotation, background=True, **SMALL)
    for name in LAYERS:
        assert shown[name].tobytes() == plain[name].tobytes(), name
    background = shown["background"]
    assert background.dtype == np.float32 and background.shape == (33, 33, 3)
    seen = shown["triangle_id"] >= 0
    assert seen.any() and not seen[16, 16] and np.all(background[seen] == 0)
    assert background[16, 16].tolist() == [8 * 32 + column] * 3
    with pytest.raises(ParameterError, match="background needs a probe"):
        ho.render("plane", light_list=plain.lights, background=True, **SMALL)
    # explicit lights and the probe to show: the same bits, the probe turned once
    given = ho.render("plane", probe, light_list=plain.lights, camera=cam, probe_rotation=rotation, background=True,
                      **SMALL)
    for name in (*LAYERS, "background"):
        assert given[name].tobytes() == shown[name].tobytes(), name
    assert given.inputs["probe"]["source"] == "explicit light list"
    assert given.inputs["probe"]["background_probe"]["rotation_deg"] == rotation


def test_background_is_written_as_its_own_layer_and_in_the_preview(tmp_path):
    import imageio.v3 as iio
    out = tmp_path / "r"
    assert main(["render", "sphere", "--width", "32", "--height", "24", "--lights", "4", "--shadow-res", "32",
                 "--ssao-samples", "4", "--quiet", "--background", "--out", str(out)]) == 0
    layers = read_exr(out / "buffers.exr")
    assert set(layers) == set(LAYERS) | {"background"}
    png = iio.imread(out / "final.png")
    assert np.array_equal(png, preview_srgb(layers["final"] + layers["background"], 0.0))
    assert main(["render", "--verify", str(out / "manifest.json"), "--quiet"]) == 0
