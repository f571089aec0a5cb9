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
    result = compare(a, b, max_abs=0.05, position_tolerance=1, max_failing_fraction=1.0)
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


def test_the_warning_class_is_a_hybridocc_warning():
    assert issubclass(UninformativeReferenceWarning, ho.HybridoccWarning)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.warn("x", UninformativeReferenceWarning)
    assert caught[0].category is UninformativeReferenceWarning
