"""What the position tolerance may not forgive (alignment test, over-threshold cap), depth in view
depth, and uninformative references (docs/oracle.md, "Comparing")."""
import json
import warnings

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.errors import ParameterError, UninformativeReferenceWarning
from hybridocc.oracle.compare import DEFAULT_TOLERANCES, compare, diff_image, view_depth

from helpers import SMALL  # noqa: E402

F32 = np.float32
DIRECTIONS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]


def moved(image, dy, dx):
    """Content moved by (dy, dx); the vacated row and column replicate the border."""
    h, w = image.shape[:2]
    return image[np.clip(np.arange(h) - dy, 0, h - 1)][:, np.clip(np.arange(w) - dx, 0, w - 1)]


@pytest.fixture(scope="module")
def default_small():
    """The "default-ao" preset's render: 96 x 72, every layer informative (SMALL's ao is all ones)."""
    from hybridocc.testing import CONFIGURATIONS

    return ho.render("default", **CONFIGURATIONS["default-ao"]["settings"])


# ----------------------------------------------------------------------- alignment test


@pytest.mark.parametrize("layer", [n for n in ho.LAYERS if n != "depth"])  # depth: in view depth, below
@pytest.mark.parametrize("direction", DIRECTIONS)
def test_a_one_pixel_shift_fails_the_default_and_is_named(default_small, layer, direction):
    ref = default_small[layer]
    result = compare(ref, moved(ref, *direction), layer=layer)
    assert not result and result.shifted == direction, result.summary()
    assert f"looks shifted by {direction}" in result.summary()
    assert compare(ref, ref.copy(), layer=layer).shifted is None


def test_alignment_counts_are_those_of_every_offset_counted_by_hand():
    rng = np.random.default_rng(7)
    a = rng.random((11, 13, 2))
    b = moved(a, 1, -1) + rng.normal(0, 0.02, a.shape)
    b[rng.random(a.shape[:2]) < 0.1] = 3.0
    result = compare(a, b, max_abs=0.05, position_tolerance=1, max_failing_fraction=0.05)
    h, w = a.shape[:2]

    def over(p, q):
        return bool(np.any(np.abs(b[q] - a[p]) > 0.05))

    identity = sum(over((r, c), (r, c)) for r in range(2, h - 2) for c in range(2, w - 2))
    by_hand = {(dy, dx): sum(over((r, c), (r + dy, c + dx)) for r in range(1, h - 1) for c in range(1, w - 1))
               for dy, dx in DIRECTIONS}
    assert result.alignment["identity"] == identity and result.alignment["counts"] == by_hand
    assert result.shifted == (1, -1) == result.alignment["best_offset"] and not result


@pytest.mark.parametrize("row, col", [(1, 1), (1, 5), (9, 9), (5, 9), (2, 2), (2, 6), (8, 2), (5, 5)])
def test_a_lone_wrong_pixel_never_looks_like_a_shift(row, col):
    """A pixel the identity counts is counted by every other offset too, wherever it lies."""
    ref = np.full((11, 11), 0.5, F32)
    cand = ref.copy()
    cand[row, col] = 1.0
    result = compare(ref, cand, max_abs=0.01, position_tolerance=1, max_failing_fraction=0.05)
    assert result and result.shifted is None, result.summary()
    assert min(result.alignment["counts"].values()) >= result.alignment["identity"]


def test_the_alignment_test_can_be_turned_off_and_skips_small_images(default_small):
    ref = default_small["albedo"]
    cand = moved(ref, 0, 1)
    free = dict(shift_test=False, max_over_threshold_fraction=1.0)
    assert compare(ref, cand, layer="albedo", **free)  # what the position tolerance alone forgives
    assert compare(ref, cand, layer="albedo", **free).alignment is None
    assert not compare(ref, moved(ref, 0, 2), layer="albedo", **free)
    assert compare(ref, moved(ref, 0, 2), layer="albedo", position_tolerance=2, **free)
    tiny = np.arange(16, dtype=F32).reshape(4, 4)
    assert compare(tiny, tiny, position_tolerance=1).alignment is None  # below 4R + 1 = 5 pixels


def test_the_cap_fails_a_displacement_no_single_offset_explains(default_small):
    """Half the image shifted by one column, half not: the identity and the offset explain it
    equally, but far more pixels are over the threshold than edge ties give."""
    ref = default_small["final"]
    cand = ref.copy()
    cand[:, 48:] = moved(ref, 0, 1)[:, 48:]
    result = compare(ref, cand, layer="final")
    assert result.shifted is None and result.over_threshold_capped and not result, result.summary()
    assert result.failing <= 0.001 * result.pixels  # the position tolerance alone would pass it
    assert "more than the 1% it may forgive" in result.summary()
    assert compare(ref, cand, layer="final", max_over_threshold_fraction=1.0)


def test_new_figures_are_in_the_dict_and_the_heat_map_still_draws(default_small):
    ref = default_small["final"]
    result = compare(ref, moved(ref, -1, 0), layer="final")
    data = json.loads(json.dumps(result.to_dict()))
    assert data["shifted"] == [-1, 0] and data["alignment"]["best_offset"] == [-1, 0]
    assert data["alignment"]["best"] == 0 < data["alignment"]["identity"] and len(data["alignment"]["counts"]) == 8
    assert data["over_threshold_capped"] is True and data["tolerance"]["shift_test"] is True
    assert diff_image(result).shape == ref.shape[:2] + (3,)


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_over_threshold_fraction=1.5), "max_over_threshold_fraction"), (dict(shift_test=1), "shift_test"),
    (dict(near_far=(0.0, 1.0)), "near"), (dict(near_far=(2.0, 1.0)), "far"), (dict(near_far=3.0), "pair"),
    (dict(near_far=(1.0, float("inf"))), "finite"),
])
def test_bad_new_parameters_are_refused(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        compare(np.zeros((2, 2), F32), np.zeros((2, 2), F32), layer="depth", **kwargs)


# ---------------------------------------------------------------------- view depth


def test_view_depth_inverts_the_cameras_projection():
    camera = ho.Camera(eye=(0, 0, 5), target=(0, 0, 0), fov_y=45, near=0.5, far=200, width=8, height=6)
    distances = np.array([0.5, 1.0, 7.25, 50.0, 199.0, 200.0])
    clip = camera.projection_matrix @ np.stack([0 * distances, 0 * distances, -distances, 1 + 0 * distances])
    ndc = clip[2] / clip[3]
    np.testing.assert_allclose(view_depth(ndc, 0.5, 200.0), distances, rtol=1e-12)
    assert view_depth(np.array([1.0, 1.5]), 0.5, 200.0).tolist() == [200.0, 200.0]


def ndc_of(z, near, far):
    return (far * (z - near) / (z * (far - near))).astype(F32)


def test_depth_is_tested_relative_to_view_depth_at_every_distance():
    near, far = 1.0, 1000.0
    z = np.geomspace(1.5, 900.0, 64).reshape(8, 8)
    ref = ndc_of(z, near, far)
    rel = DEFAULT_TOLERANCES["depth"].max_rel
    ok = ndc_of(z * (1 + 0.5 * rel), near, far)
    bad = ndc_of(z * (1 + 3 * rel), near, far)
    strict = dict(position_tolerance=0, max_failing_fraction=0, shift_test=False)
    assert compare(ref, ok, layer="depth", near_far=(near, far), **strict)
    result = compare(ref, bad, layer="depth", near_far=(near, far), **strict)
    assert result.failing == 64 and result.depth_space == "view"
    assert result.max_abs_error == pytest.approx(3 * rel * 900.0, rel=0.05)  # view-depth units (float32 NDC)
    ndc = compare(ref, bad, layer="depth", **strict)  # NDC 5e-4: blind far from the camera
    assert ndc.depth_space == "ndc" and ndc.failing < 16 and "depth compared in NDC" in ndc.summary()


def test_background_is_compared_exactly():
    near, far = 1.0, 10.0
    ref = np.full((8, 8), 1.0, F32)
    ref[2:6, 2:6] = ndc_of(np.full((4, 4), 9.999), near, far)
    cand = ref.copy()
    cand[0, 0] = np.nextafter(F32(1), F32(0))  # background pulled just in front of the far plane
    cand[3, 3] = 1.0  # a scene pixel turned background
    result = compare(ref, cand, layer="depth", near_far=(near, far), position_tolerance=0, max_failing_fraction=0)
    assert result.failing_positions == [(0, 0), (3, 3)] and result.worst_values[0][0] <= far
    assert compare(ref, ref.copy(), layer="depth", near_far=(near, far))


def test_a_shifted_depth_fails_in_view_depth(default_small):
    ref = default_small["depth"]
    planes = (default_small.camera.near, default_small.camera.far)
    for direction in DIRECTIONS:
        result = compare(ref, moved(ref, *direction), layer="depth", near_far=planes)
        assert not result and result.shifted == direction


# -------------------------------------------------------------- uninformative references


def test_a_constant_reference_is_flagged_and_a_real_ao_is_not():
    from hybridocc.testing import CONFIGURATIONS

    ones = np.ones((48, 64), F32)
    flagged = compare(ones, ones.copy(), layer="ao")
    assert flagged and "single value 1" in flagged.uninformative
    assert "WARNING: uninformative reference" in flagged.summary() and flagged.to_dict()["uninformative"]
    nearly = ones.copy()
    nearly[:3, :5] = 0.5  # 15 of 3072 pixels: 0.5 %
    assert "0.488%" in compare(nearly, nearly, layer="ao").uninformative
    nearly[:3, :15] = 0.5  # 45 pixels: 1.5 %
    assert compare(nearly, nearly, layer="ao").uninformative is None
    ao = ho.render("default", **CONFIGURATIONS["default-ao"]["settings"])["ao"]
    assert compare(ao, ao.copy(), layer="ao").uninformative is None
    small_ao = ho.render("default", **SMALL)["ao"]  # the "default-small" preset: ao is 1 everywhere
    assert "single value 1" in compare(small_ao, small_ao, layer="ao").uninformative


def test_the_helper_warns_on_a_constant_reference_and_not_on_an_informative_one(default_small, tmp_path):
    from hybridocc.testing import assert_matches_reference

    ones = np.ones((48, 64), F32)
    with pytest.warns(UninformativeReferenceWarning, match="'ao' is uninformative: it takes the single value 1"):
        assert_matches_reference(ones.copy(), ones, layer="ao", artifacts_dir=tmp_path)
    ao = default_small["ao"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UninformativeReferenceWarning)
        assert assert_matches_reference(ao.copy(), ao, layer="ao", artifacts_dir=tmp_path)
    assert issubclass(UninformativeReferenceWarning, ho.HybridoccWarning)


# ------------------------------------------------------------ review round (issue 26)


def ramp(lo, hi, channels=1):
    image = np.tile(np.linspace(lo, hi, 64, dtype=F32), (48, 1))
    return image if channels == 1 else np.repeat(image[..., None], channels, axis=2)


@pytest.mark.parametrize("wrong", [[(20, 30, 1.25)], [(10, 10, 1.25), (30, 40, 1.4), (40, 50, 1.1)]])
@pytest.mark.parametrize("layer, image, unit", [("ao", ramp(0.3, 0.9), 0.02), ("global", ramp(1, 1.5, 3), 0.01),
                                                ("final", ramp(1, 2, 3), 0.02)])
def test_wrong_pixels_on_a_ramp_within_the_allowance_do_not_look_shifted(layer, image, unit, wrong):
    """Each ramp rises by under half its layer's threshold per column; a pixel wrong by 1.1 to 1.4
    thresholds, read one column over, matches its neighbour's reference, so the offset counts
    fewer pixels than the identity: the failing allowance, not a shift, decides."""
    cand = image.copy()
    for r, c, times in wrong:
        cand[r, c] = cand[r, c] + F32(times * unit) if layer == "ao" else cand[r, c] * F32(1 + times * unit)
    result = compare(image, cand, layer=layer)
    assert result and result.shifted is None, result.summary()
    assert result.over_threshold == len(wrong) and result.failing <= len(wrong)
    assert 2 * result.alignment["best"] < result.alignment["identity"]  # what the former rule called a shift
    # (a shift of the ramp itself is within the threshold everywhere: the same image, to the test)


def test_a_band_of_shifted_columns_under_the_cap_passes_as_documented():
    """docs/oracle.md: a partial shift is bounded only by the 1 % cap (what /tmp/r6 measured)."""
    rng = np.random.default_rng(1)
    ref = np.zeros((72, 96, 3), F32)
    for _ in range(12):
        r, c, h, w = rng.integers(0, 72), rng.integers(0, 96), rng.integers(4, 20), rng.integers(4, 20)
        ref[r:r + h, c:c + w] = rng.random(3)
    cand = ref.copy()
    cand[:, 84:] = moved(ref, 0, 1)[:, 84:]
    result = compare(ref, cand, layer="final")
    assert result and result.shifted is None and result.over_threshold_fraction < 0.01


def test_a_view_depth_tolerance_needs_the_planes_and_the_bare_default_falls_back_to_ndc(tmp_path):
    from hybridocc.oracle.compare import NDC_DEPTH_TOLERANCE, default_tolerance
    from hybridocc.oracle.fed import fed_tolerance_of
    from hybridocc.testing import assert_matches_reference

    ref = np.linspace(0.9, 0.99, 48 * 64, dtype=F32).reshape(48, 64)
    cand = (ref + F32(9e-4)).astype(F32)  # within 1e-3 of |d|, not within NDC's 5e-4
    assert default_tolerance("depth").view_depth and not NDC_DEPTH_TOLERANCE.view_depth
    for tolerance in (default_tolerance("depth"), fed_tolerance_of({"depth": ref}, "depth")):
        with pytest.raises(ParameterError, match=r"view depth.*near_far"):
            compare(ref, cand, layer="depth", tolerance=tolerance)
    with pytest.raises(ParameterError, match="layer='depth'"):
        compare(ref, cand, layer="final", tolerance=default_tolerance("depth"), near_far=(1, 10))
    with pytest.raises(ParameterError, match="fed=True compares 'depth' in view depth.*near_far"):
        assert_matches_reference(cand, {"depth": ref}, layer="depth", fed=True, artifacts_dir=tmp_path)
    bare = compare(ref, cand, layer="depth")
    assert not bare and bare.depth_space == "ndc" and bare.tolerance == NDC_DEPTH_TOLERANCE
    assert "depth compared in NDC: no near_far given" in bare.summary()
    viewed = compare(ref, cand, layer="depth", near_far=(1.0, 10.0))
    assert viewed.depth_space == "view" and "in view depth" in viewed.tolerance.describe()


def ndc_steps(d, k):
    for _ in range(k):
        d = np.nextafter(d, F32(0))
    return d


@pytest.mark.parametrize("near, far", [(0.1, 1000.0), (1.0, 10.0)])
def test_view_depth_never_asks_for_less_than_float32_ndc_resolves(near, far):
    z = np.linspace(near * 1.5, far * 0.9, 48 * 64).reshape(48, 64)
    ref = ndc_of(z, near, far)
    for k in (1, 2, 4, 8):
        result = compare(ref, ndc_steps(ref, k), layer="depth", near_far=(near, far))
        assert result and result.over_threshold == 0, (k, result.summary())
    shifted = compare(ref, moved(ref, 0, 1), layer="depth", near_far=(near, far))
    assert not shifted and shifted.shifted == (0, 1)
    wrong = compare(ref, ndc_of(z * 1.01, near, far), layer="depth", near_far=(near, far))
    assert not wrong and wrong.failing >= 0.9 * wrong.pixels, wrong.summary()


def test_ulp_keys_never_rescue_the_pixel_kind():
    ref = np.full((8, 8), 0.5, F32)
    ref[4, 4] = 1.0  # background
    cand = ref.copy()
    cand[4, 4] = np.nextafter(F32(1), F32(0))  # scene, 1 ULP in front of the far plane
    exact = dict(near_far=(1.0, 10.0), position_tolerance=0, max_failing_fraction=0)
    result = compare(ref, cand, layer="depth", max_ulp=1, **exact)
    assert not result and result.failing_positions == [(4, 4)], result.summary()
    assert result.max_ulp == 1  # the figure stays the NDC values' distance
    ref[4, 4] = cand[4, 4] = 0.75
    cand[4, 4] = np.nextafter(cand[4, 4], F32(1))
    assert compare(ref, cand, layer="depth", max_ulp=1, max_rel=0.0, **exact)  # within the kind, ULP still matches


def test_a_non_finite_depth_candidate_fails_and_stays_out_of_the_figures():
    ref = np.full((8, 8), 1.5, F32)  # beyond the far plane: an Inf candidate must not become z = f
    ref[:4] = 0.5
    cand = ref.copy()
    cand[6, 6] = np.inf
    cand[1, 1] = np.nan
    result = compare(ref, cand, layer="depth", near_far=(1.0, 10.0), nonfinite="fail")
    assert not result and result.failing_positions == [(1, 1), (6, 6)]
    assert result.nonfinite["pixels"] == 2 and result.max_abs_error == 0.0


@pytest.mark.parametrize("ref, kwargs, message", [
    (np.full((8, 8, 2), 0.5, F32), dict(layer="depth", near_far=(1, 10)), r"\(H, W\) or \(H, W, 1\)"),
    (np.zeros((8, 8), np.longdouble), {}, "float16, float32 or float64 only"),
    (np.full((8, 8), 2**60, np.int64), {}, r"beyond 2\*\*53"),
    (np.full((8, 8), 2**63, np.uint64), {}, r"beyond 2\*\*53"),
    (np.zeros((8, 8), F32), dict(layer="final", near_far=(2.0, 1.0)), "far"),  # validated for every layer
])
def test_more_bad_input_is_refused(ref, kwargs, message):
    with pytest.raises(ParameterError, match=message):
        compare(ref, ref.copy(), **kwargs)


def test_integers_up_to_2_53_are_compared_exactly():
    ref = np.full((8, 8), 2**53, np.int64)
    cand = ref.copy()
    cand[3, 3] -= 1
    result = compare(ref, cand, position_tolerance=0)
    assert not result and result.failing_positions == [(3, 3)]
