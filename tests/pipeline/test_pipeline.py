"""End to end: render(), its buffers, the combination, determinism and bad input."""
import numpy as np
import pytest

import hybridocc as ho
from hybridocc.errors import ParameterError, ResourceError, SceneError
from hybridocc.pipeline import LAYERS

SMALL = dict(width=160, height=120, lights=16, shadow_resolution=128, ssao_samples=8)


@pytest.fixture(scope="module")
def small_render():
    return ho.render("default", **SMALL)


def test_render_holds_every_layer_with_documented_shapes(small_render):
    b = small_render.buffers
    assert tuple(b) == LAYERS
    h, w = 120, 160
    for name in ("final", "global", "normal", "albedo", "position"):
        assert b[name].shape == (h, w, 3) and b[name].dtype == np.float32, name
    for name in ("visibility", "ao", "ao_raw", "depth"):
        assert b[name].shape == (h, w) and b[name].dtype == np.float32, name
    assert b["triangle_id"].dtype == np.int32
    for name, arr in b.items():
        assert np.isfinite(arr).all(), name
    assert ((b["visibility"] >= 0) & (b["visibility"] <= 1)).all()
    assert ((b["ao"] >= 0) & (b["ao"] <= 1)).all()
    # both effects are present: some pixels shadowed by the global part, some occluded locally
    covered = b["triangle_id"] >= 0
    assert (b["visibility"][covered] < 0.9).mean() > 0.01
    assert (b["ao"][covered] < 0.97).mean() > 0.03


def test_final_is_global_times_local_exactly(small_render):
    """final = global x ao (the paper's modulation), checked through its consequences: unchanged
    where ao is 1, darkened by exactly the factor ao (to float32 rounding, 2^-24 relative)
    elsewhere, black on the background."""
    b = small_render.buffers
    g, ao, final = (b[k].astype(np.float64) for k in ("global", "ao", "final"))
    covered = b["triangle_id"] >= 0
    unoccluded = covered & (ao == 1)
    occluded = covered & (ao < 1) & (g.min(axis=-1) > 0)
    assert unoccluded.sum() > 100 and occluded.sum() > 20  # both cases present
    assert np.array_equal(b["final"][unoccluded], b["global"][unoccluded])
    ratio = final[occluded] / g[occluded]
    assert np.abs(ratio - ao[occluded][:, None]).max() <= 2.0**-23 * ao[occluded].max()
    assert (final[occluded] < g[occluded]).all()
    assert not final[~covered].any()


def test_render_is_bit_reproducible_in_process(small_render):
    again = ho.render("default", **SMALL)
    for name in LAYERS:
        assert again.buffers[name].tobytes() == small_render.buffers[name].tobytes(), name


def test_shadow_batch_size_changes_no_bit(small_render):
    other = ho.render("default", shadow_batch_size=3, **SMALL)
    for name in LAYERS:
        assert other.buffers[name].tobytes() == small_render.buffers[name].tobytes(), name


def test_lights_energy_equals_the_probe_integral(small_render):
    probe = ho.default_probe()
    np.testing.assert_allclose(small_render.lights.irradiance.sum(axis=0), ho.probe_integral(probe), rtol=1e-12)


def test_timings_cover_every_stage(small_render):
    assert set(small_render.timings) == {"load", "lights", "gbuffer", "global", "global.shadow_maps",
                                         "global.shadow_lookup", "local", "combine"}
    t = small_render.timings
    assert t["global.shadow_maps"] + t["global.shadow_lookup"] <= t["global"]
    assert all(t >= 0 for t in small_render.timings.values())


def test_explicit_camera_and_lights_are_used():
    cam = ho.Camera((0.0, 5.0, 0.01), (0.0, 0.0, 0.0), fov_y=50.0, near=1.0, far=10.0, width=32, height=24)
    lights = ho.Lights.single((0.0, 1.0, 0.0), 3.0)
    result = ho.render("plane", camera=cam, light_list=lights, ssao_samples=8, shadow_resolution=64)
    assert result.camera is cam and result.lights is lights
    covered = result["triangle_id"] >= 0
    # a flat plane under one vertical light: albedo / pi x E, and AO exactly 1 away from borders
    np.testing.assert_allclose(result["global"][covered], 0.8 / np.pi * 3.0, rtol=1e-6)
    assert (result["ao"][6:-6, 6:-6][covered[6:-6, 6:-6]] == 1.0).all()


@pytest.mark.parametrize("overrides, match", [
    (dict(lights=0), "lights"), (dict(lights=4097), "lights"), (dict(lights=2.5), "lights"),
    (dict(width=0), "width"), (dict(height=20000), "height"), (dict(shadow_resolution=0), "shadow_resolution"),
    (dict(ssao_samples=7), "even"), (dict(ssao_radius=-1.0), "ssao_radius"), (dict(ssao_radius=float("nan")), "ssao_radius"),
    (dict(noise_radius=-1.0), "noise_radius"), (dict(shadow_bias=float("inf")), "shadow_bias"), (dict(seed=-1), "seed"),
    (dict(fill_rule="diamond"), "fill_rule"), (dict(no_such_option=1), "no_such_option"),
])
def test_bad_parameters_are_refused(overrides, match):
    with pytest.raises(ParameterError, match=match):
        ho.render("plane", **overrides)


def test_sizes_beyond_the_machine_are_refused_before_any_work():
    with pytest.raises(ResourceError, match="GiB"):
        ho.render("plane", width=16384, height=16384, shadow_resolution=8192, lights=4096)


def test_bad_scenes_are_refused():
    v = np.zeros((3, 3), np.float32)
    with pytest.raises(SceneError, match="degenerate"):
        ho.Scene(v, [[0, 1, 2]], v, np.full((3, 3), 0.5))
    v = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], np.float32)
    with pytest.raises(SceneError, match="NaN or Inf"):
        ho.Scene(v, [[0, 1, 2]], np.zeros((3, 3)), np.full((3, 3), 0.5))
    with pytest.raises(SceneError, match="no triangles"):
        ho.Scene(np.eye(3), np.zeros((0, 3)), np.zeros((3, 3)), np.full((3, 3), 0.5))
    with pytest.raises(SceneError, match="indices"):
        ho.Scene(np.eye(3), [[0, 1, 3]], np.zeros((3, 3)), np.full((3, 3), 0.5))
    with pytest.raises(ParameterError, match="camera"):
        ho.render("plane", camera="top")
