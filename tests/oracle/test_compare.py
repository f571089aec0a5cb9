"""hybridocc.compare: figures, ULP distances, the position-tolerant test, heat map, CLI."""
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hybridocc.oracle.compare import DEFAULT_TOLERANCES, Tolerance, compare, default_tolerance, diff_image, ulp_distance
from hybridocc.oracle.pictures import FAILING_COLOUR, NONFINITE_COLOUR, TOLERATED_COLOUR, VIRIDIS, layer_preview
from hybridocc.errors import NonFiniteError
from hybridocc.errors import ParameterError
from hybridocc.pipeline import LAYERS

from helpers import SMALL  # noqa: E402
F32 = np.float32


@pytest.fixture(scope="module")
def sphere():
    import hybridocc as ho

    return ho.render("sphere", **SMALL)


# ----------------------------------------------------------------------------- figures


def test_identical_images_pass_with_perfect_figures(sphere):
    result = compare(sphere["final"], sphere["final"].copy(), layer="final")
    assert result and result.passed and result.failing == 0 and result.over_threshold == 0
    assert result.max_abs_error == result.mean_abs_error == result.rmse == result.relative_rmse == 0
    assert result.psnr == float("inf") and result.ssim == pytest.approx(1.0) and result.max_ulp == 0
    assert "PASS" in result.summary() and "data range" in result.summary()


def test_figures_match_their_definitions_and_scikit_image(sphere):
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    ref = sphere["final"]
    rng = np.random.default_rng(1)
    cand = (ref + rng.normal(0, 0.01, ref.shape)).astype(F32)
    result = compare(ref, cand, layer="final")
    err = np.abs(cand.astype(float) - ref.astype(float))
    assert result.max_abs_error == err.max() and result.mean_abs_error == pytest.approx(err.mean())
    assert result.rmse == pytest.approx(np.sqrt((err**2).mean()))
    assert result.relative_rmse == pytest.approx(result.rmse / np.sqrt((ref.astype(float) ** 2).mean()))
    data_range = float(ref.max()) - float(ref.min())
    assert result.data_range == data_range and "reference max - min" in result.data_range_rule
    assert result.psnr == pytest.approx(peak_signal_noise_ratio(ref.astype(float), cand.astype(float),
                                                                data_range=data_range))
    assert result.ssim == pytest.approx(structural_similarity(
        ref.astype(float), cand.astype(float), data_range=data_range, channel_axis=-1, gaussian_weights=True,
        sigma=1.5, use_sample_covariance=False))
    r, c = result.worst
    assert err[r, c].max() == err.max()


def test_data_range_rules():
    ref = np.linspace(0, 100, 400, dtype=F32).reshape(20, 20)
    cand = ref + F32(1)
    assert compare(ref, cand, data_range="p50").data_range == pytest.approx(50.0, rel=1e-3)
    assert compare(ref, cand, data_range=7).data_range_rule.startswith("7 (given)")
    flat = np.full((20, 20), 3, F32)
    constant = compare(flat, flat + F32(0.5))
    assert constant.data_range == 1.0 and "constant" in constant.data_range_rule
    assert compare(ref[:5, :5], cand[:5, :5]).ssim is None  # smaller than the 11 x 11 window


def test_threshold_is_absolute_plus_relative_to_the_reference():
    ref = np.array([[1.0, 10.0, 100.0]])
    cand = ref + np.array([[0.05, 0.25, 1.0]])  # thresholds 0.11, 0.2, 1.1
    result = compare(ref, cand, max_abs=0.1, max_rel=0.01)
    assert result.failing_positions == [(0, 1)] and result.over_threshold == 1 and not result


def test_ulp_criterion_is_an_alternative_to_the_threshold():
    ref = np.array([[1.0, 1e-30, 0.0]], F32)
    cand = np.array([[np.nextafter(F32(1), F32(2)), np.nextafter(F32(1e-30), F32(1)), -0.0]], F32)
    assert not compare(ref, cand)  # exact: the two neighbours differ
    assert compare(ref, cand, max_ulp=1) and compare(ref, cand, max_ulp=1).max_ulp == 1
    assert compare(ref[:, 2:], cand[:, 2:])  # -0.0 == +0.0


def test_ulp_distance_handles_sign_zero_denormals_inf_and_nan():
    tiny = np.finfo(F32).smallest_subnormal
    a = np.array([0.0, -0.0, tiny, -tiny, np.finfo(F32).max, 1.0, np.nan, np.inf], F32)
    b = np.array([-0.0, tiny, -tiny, tiny, np.inf, -1.0, 1.0, np.inf], F32)
    assert ulp_distance(a, b).tolist() == [0, 1, 2, 2, 1, 2 * 0x3F800000, -1, 0]
    for dtype in (np.float16, np.float64):
        one = np.array([1.0], dtype)
        assert ulp_distance(one, np.nextafter(one, dtype(2))).tolist() == [1]
    big = np.finfo(np.float64).max
    assert ulp_distance(np.array([big]), np.array([-big])).tolist() == [2**63 - 1]  # saturates
    with pytest.raises(ParameterError):
        ulp_distance(np.zeros(2, F32), np.zeros(2))


@settings(max_examples=200, deadline=None)
@given(st.floats(width=32, allow_nan=False, allow_infinity=False),
       st.floats(width=32, allow_nan=False, allow_infinity=False))
def test_ulp_distance_counts_the_floats_in_between(x, y):
    a, b = np.array([x], F32), np.array([y], F32)
    d = int(ulp_distance(a, b)[0])
    assert d == int(ulp_distance(b, a)[0]) and (d == 0) == (a[0] == b[0])
    with np.errstate(over="ignore"):
        up = np.nextafter(a, F32(np.inf))  # max -> inf is one step too
    assert int(ulp_distance(a, up)[0]) == 1
    lo, hi = sorted((x, y))
    mid = np.array([np.float32(lo) / 2 + np.float32(hi) / 2], F32)
    if np.isfinite(mid[0]) and lo <= mid[0] <= hi:
        lo_a, hi_a = np.array([lo], F32), np.array([hi], F32)
        total = int(ulp_distance(lo_a, hi_a)[0])
        assert int(ulp_distance(lo_a, mid)[0]) + int(ulp_distance(mid, hi_a)[0]) == total


# --------------------------------------------------------------- position tolerance


def test_a_one_pixel_shift_passes_the_position_tolerance_alone_not_the_default(sphere):
    ref = sphere["albedo"]
    shifted = np.roll(ref, 1, axis=1)
    alone = dict(shift_test=False, max_over_threshold_fraction=1.0)  # the dEQP test without its bounds
    assert not compare(ref, shifted, layer="albedo", position_tolerance=0, max_failing_fraction=0, **alone)
    assert compare(ref, shifted, layer="albedo", position_tolerance=1, max_failing_fraction=0, **alone)
    twice = np.roll(ref, 2, axis=1)
    assert not compare(ref, twice, layer="albedo", position_tolerance=1, max_failing_fraction=0, **alone)
    assert compare(ref, twice, layer="albedo", position_tolerance=2, max_failing_fraction=0, **alone)
    default = compare(ref, shifted, layer="albedo")  # the alignment test names the shift
    assert not default and default.shifted == (0, 1) and default.failing == 0


def test_both_directions_are_checked():
    dark = np.zeros((9, 9), F32)
    spot = dark.copy()
    spot[4, 4] = 1  # a spurious pixel in the candidate: every reference pixel finds a dark match nearby
    result = compare(dark, spot, max_abs=0.1, position_tolerance=1)
    assert not result and result.failing_positions == [(4, 4)]
    line = dark.copy()
    line[:, 4] = 1  # a thin line missing from the candidate: every candidate pixel finds a dark match
    result = compare(line, dark, max_abs=0.1, position_tolerance=1)
    assert not result and result.failing_positions == [(r, 4) for r in range(9)]


def test_shadow_maps_of_another_fill_rule_pass_the_default_tolerance():
    """Shadow maps rasterized with the other fill rule (as a GPU's might be) move single pixels to
    the other side of a shadow edge; the position tolerance finds their values one pixel away."""
    import hybridocc as ho
    from hybridocc.testing import CONFIGURATIONS

    settings = ho.RenderSettings(**CONFIGURATIONS["default-shadows"]["settings"])
    scene = ho.get_scene("default")
    camera = ho.frame_bounds(scene.bounds, settings.width, settings.height)
    lights = ho.sample_probe(ho.default_probe(), settings.lights)
    gbuffer = ho.rasterize(scene, camera)
    passes = {rule: ho.shade_global(scene, gbuffer, camera, lights, shadow_resolution=settings.shadow_resolution,
                                    fill_rule=rule) for rule in ("top-left", "bottom-right")}
    frames = ho.fit_light_frames(lights.directions, scene.bounds, settings.shadow_resolution)
    maps = {rule: ho.render_shadow_maps(scene, frames, fill_rule=rule) for rule in ("top-left", "bottom-right")}
    assert (maps["top-left"] != maps["bottom-right"]).any()  # the premise: the rule changes some texels
    for layer, attribute in (("visibility", "visibility"), ("global", "image")):
        ref, other = (getattr(passes[rule], attribute) for rule in ("top-left", "bottom-right"))
        differ = np.argwhere((ref != other).reshape(ref.shape[:2] + (-1,)).any(axis=-1))
        assert len(differ) >= 1, "the other rule's maps must change a shaded pixel, or this tests nothing"
        strict = compare(ref, other, layer=layer, position_tolerance=0, max_failing_fraction=0)
        assert not strict  # without the position tolerance those pixels fail (1 of 19200 when written)
        tolerant = compare(ref, other, layer=layer, max_failing_fraction=0)
        assert tolerant, (strict.summary(), tolerant.summary())
        assert tolerant.failing == 0 and tolerant.over_threshold == strict.failing >= 1


def test_failing_fraction_decides():
    ref = np.zeros((10, 10), F32)
    cand = ref.copy()
    cand[0, :3] = 1
    assert not compare(ref, cand, max_failing_fraction=0.02)
    assert compare(ref, cand, max_failing_fraction=0.03).failing == 3


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(F32, (6, 7), elements=st.sampled_from([0.0, 0.25, 0.5, 1.0])),
       hnp.arrays(F32, (6, 7), elements=st.sampled_from([0.0, 0.25, 0.5, 1.0])),
       st.integers(0, 2))
def test_position_tolerance_is_symmetric_and_monotonic(a, b, d):
    ab = compare(a, b, max_abs=0.3, position_tolerance=d)
    ba = compare(b, a, max_abs=0.3, position_tolerance=d)
    assert np.array_equal(ab.failing_mask, ba.failing_mask)  # absolute thresholds: symmetric
    wider = compare(a, b, max_abs=0.3, position_tolerance=d + 1)
    assert not (wider.failing_mask & ~ab.failing_mask).any()  # a wider window never fails more
    assert not (ab.failing_mask & ~ab.over_threshold_mask).any()
    assert compare(a, a.copy(), position_tolerance=d)


# ---------------------------------------------------------------- non-finite and bad input


def test_nan_in_the_candidate_is_reported_with_counts_and_positions(sphere):
    ref = sphere["final"]
    cand = ref.copy()
    cand[3, 5, 1] = np.nan
    cand[7, 2] = np.inf
    with pytest.raises(NonFiniteError, match=r"1 NaN and 3 Inf values in 2 of 3072 pixels.*\(3, 5\), \(7, 2\)") as info:
        compare(ref, cand, layer="final")
    assert info.value.counts == {"nan": 1, "inf": 3, "pixels": 2} and isinstance(info.value, ParameterError)
    result = compare(ref, cand, layer="final", nonfinite="fail", max_failing_fraction=1.0)
    assert not result and result.nonfinite["nan"] == 1 and result.nonfinite["positions"] == [(3, 5), (7, 2)]
    assert np.isfinite(result.mean_abs_error) and result.psnr is None and result.ssim is None
    assert result.summary().splitlines()[1].startswith("  candidate holds 1 NaN and 3 Inf")
    assert (diff_image(result)[[3, 7], [5, 2]] == NONFINITE_COLOUR).all()


@pytest.mark.parametrize("reference, candidate, message", [
    (np.zeros((4, 5), F32), np.zeros((5, 4), F32), "shapes differ"),
    (np.zeros((4, 5, 3), F32), np.zeros((4, 5), F32), "shapes differ"),
    (np.zeros((4, 5), F32), np.zeros((4, 5)), "dtypes differ.*astype"),
    (np.zeros(5, F32), np.zeros(5, F32), "non-empty"),
    (np.zeros((0, 5), F32), np.zeros((0, 5), F32), "non-empty"),
    (np.array([["a"]]), np.array([["a"]]), "numeric"),
    (np.full((2, 2), np.nan, F32), np.zeros((2, 2), F32), "reference holds 4 NaN"),
])
def test_bad_input_raises_parameter_error(reference, candidate, message):
    with pytest.raises(ParameterError, match=message):
        compare(reference, candidate)


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_abs=-1), "max_abs"), (dict(max_rel=float("nan")), "max_rel"), (dict(max_ulp=-1), "max_ulp"),
    (dict(position_tolerance=1.5), "position_tolerance"), (dict(max_failing_fraction=2), "max_failing_fraction"),
    (dict(data_range="q5"), "data_range"), (dict(data_range="p0"), "percentile"), (dict(data_range=0), "data_range"),
    (dict(nonfinite="ignore"), "nonfinite"), (dict(max_abs=True), "max_abs"),
])
def test_bad_tolerances_are_refused(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        compare(np.zeros((2, 2), F32), np.zeros((2, 2), F32), **kwargs)


def test_integer_layers_compare_exactly(sphere):
    ids = sphere["triangle_id"]
    assert compare(ids, ids.copy(), layer="triangle_id").max_ulp is None
    changed = ids.copy()
    changed[ids >= 0] += 1
    assert not compare(ids, changed, layer="triangle_id")


def test_every_layer_has_a_default_tolerance():
    assert set(DEFAULT_TOLERANCES) == set(LAYERS)
    assert default_tolerance("ao_raw", ssao_samples=8).max_abs == 0.25
    assert default_tolerance("beauty") == Tolerance() and default_tolerance(None).max_abs == 0
    assert Tolerance().replace(max_abs=None, position_tolerance=2) == Tolerance(position_tolerance=2)


# ---------------------------------------------------------------------------- images


def test_diff_image_colours():
    ref = np.zeros((3, 4), F32)
    cand = ref.copy()
    cand[0, 0] = 0.05  # half the threshold
    cand[2, 3] = 1.0  # isolated: fails
    cand[1, 1] = 0.3  # over the threshold, but rescued
    ref2 = ref.copy()
    ref2[1, 2] = 0.3
    result = compare(ref2, cand, max_abs=0.1, position_tolerance=1)
    image = diff_image(result)
    assert image.shape == (3, 4, 3) and image.dtype == np.uint8
    assert tuple(image[0, 3]) == tuple(VIRIDIS[0].astype(np.uint8))
    assert tuple(image[2, 3]) == FAILING_COLOUR and tuple(image[1, 1]) == TOLERATED_COLOUR
    assert tuple(image[0, 0]) == tuple(np.floor((VIRIDIS[4]) + 0.5).astype(np.uint8))


@pytest.mark.parametrize("layer", LAYERS)
def test_previews_of_every_layer(sphere, layer):
    image = layer_preview(sphere[layer], reference=sphere[layer], layer=layer)
    assert image.shape == sphere[layer].shape[:2] + (3,) and image.dtype == np.uint8


# ------------------------------------------------------------------------------- CLI


def cli(argv):
    """``hybridocc compare ARGV`` through the command line's in-process entry, hybridocc.cli.main."""
    from hybridocc.cli import main

    return main(["compare", *argv])


@pytest.fixture(scope="module")
def render_dirs(tmp_path_factory, sphere):
    from hybridocc.io import write_exr
    from hybridocc.formats.render import write_render

    root = tmp_path_factory.mktemp("cli")
    write_render(sphere, root / "ref")
    bad = dict(sphere.buffers)
    bad["final"] = sphere["final"] * F32(1.5)
    write_exr(root / "bad.exr", bad)
    small = {k: v[:24] for k, v in sphere.buffers.items()}
    write_exr(root / "small.exr", small)
    write_exr(root / "only_final.exr", {"final": sphere["final"]})
    nan = sphere["ao"].copy()
    nan[1, 2] = np.nan
    np.save(root / "ao_nan.npy", nan)
    np.save(root / "ao.npy", sphere["ao"])
    return root


def test_cli_pass_prints_the_figures_and_exits_0(render_dirs, capsys):
    assert cli([str(render_dirs / "ref"), str(render_dirs / "ref" / "buffers.exr")]) == 0
    out = capsys.readouterr().out
    assert "PASS: layer 'final'" in out and "PSNR inf" in out and out.strip().endswith("1 of 1 layers pass")


def test_cli_fail_exits_1_and_writes_diff_and_json(render_dirs, tmp_path, capsys):
    diff, report = tmp_path / "diff.png", tmp_path / "r.json"
    argv = [str(render_dirs / "ref"), str(render_dirs / "bad.exr"), "--diff", str(diff), "--json", str(report)]
    assert cli(argv) == 1
    assert "FAIL: layer 'final'" in capsys.readouterr().out
    import imageio.v3 as iio

    assert iio.imread(diff).shape == (48, 64, 3)
    data = json.loads(report.read_text())
    assert data["passed"] is False and data["layers"][0]["failing"] > 0
    assert cli([str(render_dirs / "ref"), str(render_dirs / "bad.exr"), "--max-rel", "0.6"]) == 0


def test_cli_several_layers(render_dirs, tmp_path, capsys):
    diff = tmp_path / "d.png"
    assert cli([str(render_dirs / "ref"), str(render_dirs / "bad.exr"), "--layer", "all", "--diff", str(diff)]) == 1
    out = capsys.readouterr().out
    assert "9 of 10 layers pass (failing: final)" in out
    assert (tmp_path / "d.final.png").is_file() and (tmp_path / "d.ao_raw.png").is_file()


def test_cli_npy_candidate_and_nonfinite(render_dirs, capsys):
    ref = str(render_dirs / "ref")
    assert cli([ref, str(render_dirs / "ao.npy"), "--layer", "ao"]) == 0
    assert cli([ref, str(render_dirs / "ao_nan.npy"), "--layer", "ao"]) == 2
    assert "1 NaN and 0 Inf values in 1 of 3072 pixels, first at (row, col) (1, 2)" in capsys.readouterr().err
    assert cli([ref, str(render_dirs / "ao_nan.npy"), "--layer", "ao", "--nonfinite", "fail"]) == 1


def test_cli_fails_a_shifted_candidate_unless_told_not_to_test_alignment(render_dirs, tmp_path, capsys):
    from hybridocc.io import read_exr, write_exr

    layers = read_exr(render_dirs / "ref" / "buffers.exr")
    moved = {k: np.ascontiguousarray(np.concatenate([v[:1], v[:-1]])) for k, v in layers.items()}
    write_exr(tmp_path / "moved.exr", moved)
    ref, cand = str(render_dirs / "ref"), str(tmp_path / "moved.exr")
    assert cli([ref, cand, "--layer", "global"]) == 1
    assert "looks shifted by (1, 0)" in capsys.readouterr().out
    assert cli([ref, cand, "--layer", "global", "--no-shift-test", "--max-over-threshold-fraction", "1"]) == 0


def test_cli_compares_depth_in_view_depth_with_the_manifests_camera(render_dirs, sphere, tmp_path, capsys):
    ref = str(render_dirs / "ref")
    assert cli([ref, ref, "--layer", "depth"]) == 0
    out = capsys.readouterr().out
    near, far = sphere.camera.near, sphere.camera.far
    assert f"view depth z = n f / (f - d (f - n)), n = {near:.7g}, f = {far:.7g}" in out
    np.save(tmp_path / "depth.npy", sphere["depth"])
    assert cli([str(tmp_path / "depth.npy"), ref, "--layer", "depth"]) == 0  # no manifest: NDC, said so
    assert "depth compared in NDC" in capsys.readouterr().out
    assert cli([str(tmp_path / "depth.npy"), ref, "--layer", "depth", "--near-far", "1", "30"]) == 0
    assert "n = 1, f = 30" in capsys.readouterr().out


def test_cli_warns_of_an_uninformative_reference(render_dirs, tmp_path, capsys):
    np.save(tmp_path / "ones.npy", np.ones((48, 64), F32))
    assert cli([str(tmp_path / "ones.npy"), str(tmp_path / "ones.npy"), "--layer", "ao"]) == 0
    captured = capsys.readouterr()
    assert "WARNING: uninformative reference: it takes the single value 1" in captured.out
    assert "hybridocc: warning: layer 'ao': uninformative reference" in captured.err


@pytest.mark.parametrize("candidate, extra, message", [
    ("small.exr", [], "shapes differ: reference (48, 64, 3), candidate (24, 64, 3)"),
    ("only_final.exr", ["--layer", "ao"], "has no layer 'ao' (it has: final)"),
    ("missing.exr", [], "no such file"),
    ("only_final.exr", ["--data-range", "x"], "data_range"),
])
def test_cli_bad_input_exits_2(render_dirs, capsys, candidate, extra, message):
    assert cli([str(render_dirs / "ref"), str(render_dirs / candidate), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hybridocc: error:") and message in err


@pytest.mark.parametrize("extra", [["--layer", "depth"], ["--layer", "final", "--near-far", "1", "10"]])
def test_cli_a_manifest_that_is_not_an_object_exits_2(render_dirs, tmp_path, capsys, extra):
    import shutil

    ref = tmp_path / "ref"
    shutil.copytree(render_dirs / "ref", ref)
    (ref / "manifest.json").write_text("[1, 2]")
    assert cli([str(ref), str(render_dirs / "ref"), *extra]) == 2
    err = capsys.readouterr().err
    assert "manifest.json: not a hybridocc manifest (a JSON object), got a JSON list" in err
