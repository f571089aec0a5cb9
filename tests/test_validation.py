"""One validation rule for every public entry (hybridocc/_validate.py), held by one table of bad values.

Integers refuse floats (even integral ones) and bools, reals refuse non-finite values, bools and
strings, seeds are integers in [0, 2**63 - 1]; every refusal is a ParameterError (a
HybridoccError, a ValueError) whose one-line message names the parameter and the value.
"""
import math

import numpy as np
import pytest

import hybridocc as ho
from hybridocc import _validate as V
from hybridocc.cli import main
from hybridocc.errors import HybridoccError, ParameterError
from hybridocc.stages.shading import noise_texture
from hybridocc.stages.ssao import dither_rotations, ssao_kernel

BAD_INTS = [2.0, True, "3", None, 1e3, np.float32(4.0)]
BAD_REALS = [math.nan, math.inf, -math.inf, True, "1.0", None]
BAD_SEEDS = [-1, 2**63, 2.0, None, True, "0"]


@pytest.mark.parametrize("value", BAD_INTS)
def test_check_int_refuses_non_integers(value):
    with pytest.raises(ParameterError, match=r"^n must be an integer"):
        V.check_int("n", value, 0, 10)


@pytest.mark.parametrize("value, lo, hi", [(-1, 0, 10), (11, 0, 10), (0, 1, None)])
def test_check_int_refuses_out_of_range(value, lo, hi):
    with pytest.raises(ParameterError, match=rf"got {value}$"):
        V.check_int("n", value, lo, hi)


def test_check_int_accepts_numpy_integers_and_returns_python_int():
    assert type(V.check_int("n", np.int64(3), 0, 10)) is int


@pytest.mark.parametrize("value", BAD_REALS)
def test_check_real_refuses_non_finite_and_non_numbers(value):
    with pytest.raises(ParameterError, match=r"^x must be a finite number"):
        V.check_real("x", value)


def test_check_real_open_and_closed_bounds():
    assert V.check_real("x", 0, 0.0) == 0.0
    with pytest.raises(ParameterError, match=r"> 0"):
        V.check_real("x", 0, 0.0, lo_open=True)


@pytest.mark.parametrize("value", BAD_SEEDS)
def test_check_seed(value):
    with pytest.raises(ParameterError, match=r"^seed must be an integer in \[0, 2\*\*63 - 1\]"):
        V.check_seed(value)


def test_check_seed_accepts_the_largest_seed():
    assert V.check_seed(2**63 - 1) == 2**63 - 1


CAM4 = ho.Camera((0, 3, 3), (0, 0, 0), width=4, height=4)


# every public entry that takes these parameters, each with one bad value per rule
ENTRIES = [
    ("RenderSettings(width)", lambda v: ho.RenderSettings(width=v), BAD_INTS),
    ("RenderSettings(lights)", lambda v: ho.RenderSettings(lights=v), BAD_INTS + [0, 4097]),
    ("RenderSettings(shadow_resolution)", lambda v: ho.RenderSettings(shadow_resolution=v), BAD_INTS + [0]),
    ("RenderSettings(ssao_samples)", lambda v: ho.RenderSettings(ssao_samples=v), BAD_INTS + [3, 0]),
    ("RenderSettings(shadow_bias)", lambda v: ho.RenderSettings(shadow_bias=v), BAD_REALS + [-1.0]),
    ("RenderSettings(noise_radius)", lambda v: ho.RenderSettings(noise_radius=v), BAD_REALS + [-0.5]),
    ("RenderSettings(ssao_radius)", lambda v: ho.RenderSettings(ssao_radius=v), [math.nan, 0.0, -1.0, "1", True]),
    ("RenderSettings(seed)", lambda v: ho.RenderSettings(seed=v), BAD_SEEDS),
    ("RenderSettings(fill_rule)", lambda v: ho.RenderSettings(fill_rule=v), ["left", None, 1]),
    ("RenderSettings(shadow_batch_size)", lambda v: ho.RenderSettings(shadow_batch_size=v), [0, 2.0, True]),
    ("TruthSettings(samples)", lambda v: ho.TruthSettings(samples=v), BAD_INTS + [0]),
    ("TruthSettings(repeats)", lambda v: ho.TruthSettings(repeats=v), BAD_INTS + [1]),
    ("TruthSettings(seed)", lambda v: ho.TruthSettings(seed=v), BAD_SEEDS),
    ("TruthSettings(level)", lambda v: ho.TruthSettings(level=v), ["exact", None]),
    ("Camera(eye)", lambda v: ho.Camera(eye=v, target=(0, 0, 0)), ["abc", (1, 2), (math.nan, 0, 0), None]),
    ("Camera(width)", lambda v: ho.Camera((0, 0, 5), (0, 0, 0), width=v), BAD_INTS + [0]),
    ("Camera(fov_y)", lambda v: ho.Camera((0, 0, 5), (0, 0, 0), fov_y=v), BAD_REALS + [0.0, 179.0]),
    ("fibonacci_directions(n)", ho.fibonacci_directions, BAD_INTS + [0]),
    ("sample_probe(n)", lambda v: ho.sample_probe(ho.uniform_probe(width=16), v), BAD_INTS + [0]),
    ("compute_ssao(samples)", lambda v: ho.compute_ssao(np.ones((4, 4), np.float32),
                                                         ho.Camera((0, 0, 5), (0, 0, 0), width=4, height=4),
                                                         samples=v), BAD_INTS + [3]),
    ("compute_ssao(seed)", lambda v: ho.compute_ssao(np.ones((4, 4), np.float32),
                                                      ho.Camera((0, 0, 5), (0, 0, 0), width=4, height=4), seed=v),
     BAD_SEEDS),
    ("compute_ssao(radius)", lambda v: ho.compute_ssao(np.ones((4, 4), np.float32), CAM4, radius=v), BAD_REALS),
    ("compute_ssao(tile)", lambda v: ho.compute_ssao(np.ones((4, 4), np.float32), CAM4, tile=v), BAD_INTS + [0, 17]),
    ("filter_ao(tile)", lambda v: ho.filter_ao(np.ones((4, 4), np.float32), np.ones((4, 4), np.float32), CAM4, tile=v),
     BAD_INTS + [0]),
    ("filter_ao(depth_tolerance)", lambda v: ho.filter_ao(np.ones((4, 4), np.float32), np.ones((4, 4), np.float32),
                                                          CAM4, depth_tolerance=v), BAD_REALS),
    ("rasterize(tile_size)", lambda v: ho.rasterize(ho.get_scene("plane"), CAM4, tile_size=v), [2.0, True, -1, "8"]),
    ("rasterize(fill_rule)", lambda v: ho.rasterize(ho.get_scene("plane"), CAM4, fill_rule=v), ["left", None]),
    ("fit_light_frames(resolution)", lambda v: ho.fit_light_frames(np.array([[0.0, 1.0, 0.0]]),
                                                                   np.array([[-1.0, -1, -1], [1, 1, 1]]), v),
     BAD_INTS + [0, 8193]),
    ("noise_texture(size)", lambda v: noise_texture(size=v), BAD_INTS + [0, 257]),
    ("noise_texture(seed)", lambda v: noise_texture(seed=v), BAD_SEEDS),
    ("ssao_kernel(samples)", lambda v: ssao_kernel(v), BAD_INTS + [1, 257]),
    ("dither_rotations(tile)", lambda v: dither_rotations(tile=v), BAD_INTS + [0]),
    ("dither_rotations(seed)", lambda v: dither_rotations(seed=v), BAD_SEEDS),
    ("frame_bounds(width)", lambda v: ho.frame_bounds(np.array([[-1.0, -1, -1], [1, 1, 1]]), v, 8), BAD_INTS + [0]),
    ("get_animation(fps)", lambda v: ho.get_animation("flag", fps=v), BAD_REALS + [0.0, -24.0, 1e6]),
    ("render_animation(frames)", lambda v: ho.render_animation("tube", frames=v, width=8, height=8), [-1, 2.5, True]),
    ("write_animation(exposure)", lambda v: ho.write_animation([], "unused", exposure=v),
     [v for v in BAD_REALS if v is not None] + [64.5, -65.0]),
    ("write_animation(fps)", lambda v: ho.write_animation([], "unused", fps=v), BAD_REALS + [0.0]),
    ("render_truth(**overrides)", lambda v: ho.render_truth("plane", **{v: 1}), ["no_such_parameter"]),
    ("render(settings)", lambda v: ho.render("plane", settings=v), ["x", 1, {}]),
    ("render(**overrides)", lambda v: ho.render("plane", **{v: 1}), ["no_such_parameter"]),
]


@pytest.mark.parametrize("entry, call, value", [(n, c, v) for n, c, values in ENTRIES for v in values],
                         ids=lambda x: repr(x) if not callable(x) else "")
def test_every_public_entry_refuses_bad_values_with_one_line(entry, call, value):
    with pytest.raises(HybridoccError) as info:
        call(value)
    message = str(info.value)
    assert "\n" not in message and message, entry
    assert isinstance(info.value, ValueError)


# every CLI option that reaches validation: argparse takes the value, the library refuses it
CLI_BAD = [
    (["render", "--lights", "0"], "lights"), (["render", "--lights", "5000"], "lights"),
    (["render", "--width", "0"], "width"), (["render", "--height", "20000"], "height"),
    (["render", "--shadow-res", "0"], "shadow_resolution"), (["render", "--ssao-samples", "3"], "ssao_samples"),
    (["render", "--ssao-radius", "0"], "ssao_radius"), (["render", "--shadow-bias", "nan"], "shadow_bias"),
    (["render", "--noise-radius", "-1"], "noise_radius"), (["render", "--seed", "-1"], "seed"),
    (["export", "--lights", "0"], "lights"), (["export", "--seed", str(2**63)], "seed"),
    (["export", "--shadow-maps", "x"], "shadow"),
    (["animate", "--fps", "0"], "fps"), (["animate", "--frames", "-2"], "frame"),
    (["truth", "--samples", "0"], "samples"), (["truth", "--repeats", "1"], "repeats"),
    (["truth", "--width", "0"], "width"), (["truth", "--seed", "-3"], "seed"),
    (["truth", "--tolerance", "-1"], "tolerance"), (["truth", "--ray-offset", "0"], "ray_offset"),
    (["compare", "a", "b", "--max-abs", "nan"], ""),
]


@pytest.mark.parametrize("argv, name", CLI_BAD, ids=lambda x: " ".join(x) if isinstance(x, list) else x)
def test_every_cli_option_refuses_bad_values_with_exit_2(argv, name, tmp_path, capsys):
    out = tmp_path / "out"
    status = main(argv + ["--quiet", "--out", str(out)] if argv[0] != "compare" else argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("hybridocc: error: ") and name in err[0], err
    assert not out.exists()


def test_frame_bounds_names_the_image_size_not_the_eye():
    with pytest.raises(ParameterError, match=r"^width must be an integer in \[1, 16384\], got 0$"):
        ho.frame_bounds(np.array([[-1.0, -1, -1], [1, 1, 1]]), 0, 8)
