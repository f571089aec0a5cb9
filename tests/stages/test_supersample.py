"""Supersampling (docs/spec.md "Supersampling"): K = 1 is the plain render, the box filter is
the mean of the K x K render, an edge pixel gets its coverage fraction."""
import sys

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.errors import ParameterError
from hybridocc.stages.supersample import box_filter, reduce_buffers

from helpers import pixel_area_on_ground, same_array_bits, top_camera

SMALL = dict(lights=4, shadow_resolution=64, ssao_samples=4)


def spec_box_average(layer, k):
    """docs/spec.md "Supersampling", written out here rather than taken from the module: each
    output pixel's K x K samples summed in float64, i then j ascending, times 1 / K^2, float32."""
    acc = np.zeros((layer.shape[0] // k, layer.shape[1] // k) + layer.shape[2:])
    for i in range(k):
        for j in range(k):
            acc += layer[i::k, j::k].astype(np.float64)
    return (acc * (1.0 / (k * k))).astype(np.float32)


#: one frustum: cameras of several sizes are built from it here, not by the module's with_size
FRUSTUM = dict(eye=(2.0, 2.0, 3.0), target=(0.0, 0.3, 0.0), up=(0.0, 1.0, 0.0), fov_y=40.0, near=0.1, far=100.0)


def test_k1_is_bit_identical(monkeypatch):
    """K = 1 is the plain render, held to what does not run through the K = 1 branch:

    * the K = 1 render at W x H, reduced by the 2 x 2 box average written out above (and its
      triangle ids sampled at (1, 1)), is bit for bit the K = 2 render at W/2 x H/2 of a camera
      of the same frustum -- a K = 1 that moved, resized or filtered the picture would differ;
    * with the module's box filter made to fail, supersample=1 (given or by default) still
      renders ("K = 1 runs none of this") and returns its own camera.
    """
    cam = ho.Camera(**FRUSTUM, width=24, height=18)
    half = ho.Camera(**FRUSTUM, width=12, height=9)
    two = ho.render("default", camera=half, supersample=2, **SMALL)

    def no_box_filter(*args, **kwargs):
        raise AssertionError("supersample = 1 ran the box filter")

    monkeypatch.setattr(sys.modules[reduce_buffers.__module__], "box_filter", no_box_filter)
    one = ho.render("default", camera=cam, supersample=1, **SMALL)
    plain = ho.render("default", camera=cam, **SMALL)
    monkeypatch.undo()
    assert one.settings.supersample == plain.settings.supersample == 1
    assert one.camera == cam and two.camera == half
    assert one.buffers.keys() == plain.buffers.keys() == two.buffers.keys()
    for name, layer in one.buffers.items():
        assert layer.shape[:2] == (18, 24), name
        same = same_array_bits(layer, plain.buffers[name])
        assert same, f"{name}: supersample=1 differs from the render without the option"
        expected = layer[1::2, 1::2] if layer.dtype == np.int32 else spec_box_average(layer, 2)
        same = same_array_bits(two.buffers[name], expected)
        assert same, (f"{name}: the K = 2 render differs from the 2 x 2 box average of the K = 1 render at "
                      f"{np.count_nonzero(two.buffers[name] != expected)} values")
    assert len(np.unique(one.buffers["triangle_id"])) > 10 and np.ptp(one.buffers["final"]) > 0.1  # a real picture


def test_box_filter_is_the_row_major_float64_mean():
    rng = np.random.default_rng(1)
    a = rng.random((6, 9, 3)).astype(np.float32) * 1e3
    got = box_filter(a, 3)
    expect = np.zeros((2, 3, 3))
    for i in range(3):
        for j in range(3):
            expect += a[i::3, j::3].astype(np.float64)  # i then j ascending
    assert same_array_bits(got, (expect * (1.0 / 9)).astype(np.float32))
    assert box_filter(a[..., 0], 3).shape == (2, 3)
    with pytest.raises(ParameterError):
        box_filter(a, 4)
    ids = np.arange(36, dtype=np.int32).reshape(6, 6)
    assert reduce_buffers({"triangle_id": ids}, 2)["triangle_id"].tolist() == [[7, 9, 11], [19, 21, 23], [31, 33, 35]]


def test_supersampled_render_is_the_reduced_large_render():
    cam = ho.Camera((2.0, 2.0, 3.0), (0.0, 0.3, 0.0), width=12, height=9)
    ss = ho.render("default", camera=cam, supersample=2, **SMALL)
    big = ho.render("default", camera=cam.with_size(24, 18), **SMALL)
    assert ss.camera.shape == (9, 12)
    for name in ("final", "albedo", "depth", "ao"):
        assert same_array_bits(ss.buffers[name], box_filter(big.buffers[name], 2))
    assert same_array_bits(ss.buffers["triangle_id"], big.buffers["triangle_id"][1::2, 1::2])


def test_the_automatic_camera_at_k_times_the_size_gives_the_supersampled_render_samples():
    """What docs/spec.md tells an oracle: the high-resolution stages of a supersampled render
    with the automatic camera are those of a plain render at K W x K H (the framing depends on
    the aspect, not the size), so an export at that size holds them."""
    from hybridocc.model.camera_spec import parse_camera

    for camera in (None, parse_camera("3,2,5:0,0.5,0:35")):
        ss = ho.render("default", width=16, height=12, supersample=3, camera=camera, **SMALL)
        big = ho.render("default", width=48, height=36, camera=camera, **SMALL)
        assert big.camera == ss.camera.with_size(48, 36)
        for name in ("final", "global", "visibility", "ao", "ao_raw", "depth", "normal", "position"):
            assert same_array_bits(ss.buffers[name], box_filter(big.buffers[name], 3)), name
        assert same_array_bits(ss.buffers["triangle_id"], big.buffers["triangle_id"][1::3, 1::3])


@pytest.mark.parametrize("k", [2, 4])
def test_half_covered_edge_pixel_gets_its_coverage(k):
    """A quad on the ground whose edge x = e runs down the middle of one pixel column of a
    top-down camera: that column's albedo is 0.5 x the quad's albedo within 1 / K^2."""
    size = 16
    cam = top_camera(height=10.0, fov=40.0, size=size)
    pixel = np.sqrt(pixel_area_on_ground(cam))  # world width of a pixel on y = 0
    edge = 0.5 * pixel  # the middle of column size / 2
    v = np.array([[-5, 0, -5], [edge, 0, -5], [edge, 0, 5], [-5, 0, 5]], np.float32)
    scene = ho.Scene(v, [[0, 1, 2], [0, 2, 3]], np.tile([0.0, 1.0, 0.0], (4, 1)), np.full((4, 3), 0.8), "half")
    out = ho.render(scene, camera=cam, supersample=k, **SMALL).buffers["albedo"][..., 0]
    assert np.all(np.abs(out[:, : size // 2] - 0.8) < 1e-6)  # fully covered columns
    assert np.all(out[:, size // 2 + 1:] == 0)  # empty columns
    assert np.all(np.abs(out[:, size // 2] / 0.8 - 0.5) <= 1.0 / k**2)


def test_bad_supersample_refused():
    for bad in (0, 17, 2.0, True):
        with pytest.raises(ParameterError):
            ho.RenderSettings(supersample=bad)
