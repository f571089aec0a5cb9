"""Fed-stage tolerances (hybridocc.oracle.fed, docs/oracle.md "Fed stages").

The bounds hold where they are derived (float32 sums in any order), correct float32 ports fed
with the oracle's inputs pass, and the two bug classes of issue 26 -- an SSAO loop one sample
short and a float16 light accumulation -- fail the fed check although they pass the
whole-frame defaults.  The "ports" are the float32 NumPy stages of examples/gpu_oracle_test,
which do not import hybridocc; CPU only.
"""
import importlib.util
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from hybridocc.errors import ParameterError, UninformativeReferenceWarning
from hybridocc.oracle.compare import default_tolerance
from hybridocc.oracle.fed import (FED_LAYERS, FLIP_FRACTION, UNIT_ROUNDOFF, WEIGHT_FLOOR_MIN, fed_parameters,
                                  fed_tolerance, fed_tolerance_of, gamma)
from hybridocc.testing import ReferenceMismatch, assert_matches_reference, reference

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gpu_oracle_test"


def _example(name):
    spec = importlib.util.spec_from_file_location(f"fed_example_{name}", EXAMPLE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


numpy_ssao, numpy_global = _example("numpy_ssao"), _example("numpy_global")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("fed-cache")


@pytest.fixture(scope="module")
def small(cache):  # 64 x 48, 8 lights, K = 8
    return reference("default-small", cache_dir=cache, shadow_maps="all")


@pytest.fixture(scope="module")
def shadows(cache):  # 160 x 120, 32 lights, K = 16: 19 200 pixels, so the flip share allows one pixel
    return reference("default-shadows", cache_dir=cache, shadow_maps="all")


# ------------------------------------------------------------------- the derivations


def _filter_windows(k, rng, count=300):
    """Random filter windows of the spec (T = 4: 25 taps, weights taps[dy] taps[dx] in {1, 2, 4},
    some cut): float32 ao_raw values 2m/K and the weights."""
    taps = np.array([1, 2, 2, 2, 1])
    weights = np.outer(taps, taps).ravel()
    for _ in range(count):
        keep = rng.random(25) < 0.8
        keep[12] = True  # the centre always counts
        m = rng.integers(0, k // 2 + 1, 25)
        values = (np.float32(2) * m.astype(np.float32) / np.float32(k)).astype(np.float32)
        yield values[keep], weights[keep]


def _float32_mean(values, weights, order):
    total = np.float32(0)
    for i in order:
        total = np.float32(total + np.float32(weights[i]) * values[i])
    return np.float32(total / np.float32(weights.sum()))


def _exact_mean(values, weights):
    exact = sum(Fraction(float(v)) * int(w) for v, w in zip(values, weights)) / int(weights.sum())
    return np.float32(float(exact))  # Fraction -> float64 rounds once, then float32: innocuous double rounding


@pytest.mark.parametrize("k", [8, 16, 256])
def test_the_filter_in_float32_is_exact_in_any_order_when_k_is_a_power_of_two(k):
    """docs/ssao.md section 7 proves the oracle's filter order-independent; for K = 2^j every
    partial sum of float32 products is a multiple of 2/K below 2^24 of them, so a float32 port
    gets the same bits in any order, which is why the fed ao tolerance is exact."""
    rng = np.random.default_rng(k)
    assert fed_tolerance("ao", ssao_samples=k, ssao_tile=4).max_rel == 0
    for values, weights in _filter_windows(k, rng):
        exact = _exact_mean(values, weights)
        for _ in range(3):
            assert _float32_mean(values, weights, rng.permutation(len(values))) == exact


def test_the_filter_in_float32_is_within_the_bound_when_k_is_not_a_power_of_two():
    """K = 12: 2m/12 is not a binary fraction, the float32 sums round, and the port differs from
    the oracle in the last bits -- within gamma(25 + 5) relative, never beyond."""
    rng = np.random.default_rng(12)
    bound = fed_tolerance("ao", ssao_samples=12, ssao_tile=4).max_rel
    worst, differ = 0.0, 0
    for values, weights in _filter_windows(12, rng):
        exact = _exact_mean(values, weights)
        got = _float32_mean(values, weights, rng.permutation(len(values)))
        differ += got != exact
        worst = max(worst, abs(float(got) - float(exact)) / max(float(exact), 1e-30))
    assert differ > 0, "K = 12 should not be exact in float32 (else the bound is not needed)"
    assert 0 < worst <= bound


@pytest.mark.parametrize("n", [8, 32, 128])
def test_float32_sums_of_non_negative_terms_stay_within_the_light_loop_bound(n):
    """The light loop's relative bound starts from gamma(N - 1), the error of a float32 sum of N
    non-negative terms in any order (Higham, Accuracy and Stability, 2nd ed., section 4.2)."""
    rng = np.random.default_rng(n)
    bound = fed_tolerance("global", lights=n, irradiance_sum=0.0).max_rel
    assert bound >= gamma(n - 1)
    for _ in range(200):
        terms = (rng.random(n) * rng.random(n) ** 4).astype(np.float32)
        total = np.float32(0)
        for t in terms[rng.permutation(n)]:
            total = np.float32(total + t)
        exact = math.fsum(float(t) for t in terms)
        assert abs(float(total) - exact) <= gamma(n - 1) * exact


# ------------------------------------------------------------------- correct ports pass


def _float32_positions(ref, *, centre=0.5):
    """docs/spec.md, "Global pass" step 1, every operation in float32 (a shader's reconstruction)."""
    f, cam = np.float32, ref.inputs.camera
    z = ref["depth"]
    near, far = f(cam.near), f(cam.far)
    p00, p11 = f(cam.projection_matrix[0, 0]), f(cam.projection_matrix[1, 1])
    h, w = z.shape
    rows, cols = (a.astype(f) for a in np.mgrid[0:h, 0:w])
    d = np.where(z == 1, far, (near * far) / (far - z * (far - near))).astype(f)
    x = f(2) * (cols + f(centre)) / f(w) - f(1)
    y = f(1) - f(2) * (rows + f(centre)) / f(h)
    v = [(x * d) / p00, (y * d) / p11, -d]
    c = ref.inputs["camera_view_to_world"].astype(f)
    return np.stack([((v[0] * c[k, 0] + v[1] * c[k, 1]) + v[2] * c[k, 2]) + c[k, 3] for k in range(3)], axis=-1)


@pytest.mark.parametrize("which", ["small", "shadows"])
def test_float32_ports_fed_with_the_oracle_inputs_pass_the_fed_tolerances(which, request):
    ref = request.getfixturevalue(which)
    image, visibility = numpy_global.shade_global(numpy_global.load_inputs(ref.path))
    inputs = numpy_ssao.load_inputs(ref.path)
    candidates = {
        "position": _float32_positions(ref),
        "visibility": visibility, "global": image,
        "ao_raw": numpy_ssao.ssao(inputs, precision=np.float32),
        "ao": numpy_ssao.filter_ao(ref["ao_raw"], inputs, precision=np.float32),
        "final": ref["global"] * ref["ao"][..., None],  # float32 x float32: one correctly rounded product
    }
    assert set(candidates) == set(FED_LAYERS)
    for layer, candidate in candidates.items():
        result = ref.assert_matches(candidate, layer=layer, fed=True)
        assert result.failing == 0, result.summary()
    # the float32 light loop and positions are not bit-identical: the bounds are needed, and used
    assert (candidates["global"] != ref["global"]).any() and (candidates["position"] != ref["position"]).any()


def test_positions_at_the_pixel_corner_fail_the_fed_check(small):
    corner = _float32_positions(small, centre=0.0)  # the no_half_pixel class of examples/opengl
    with pytest.raises(ReferenceMismatch, match="fed-stage tolerance"):
        small.assert_matches(corner, layer="position", fed=True)


# ------------------------------------------------------------------- the bug classes fail


def _ssao_one_sample_short(inputs):
    """ao_raw of a loop over samples 0 .. K-2 that still divides by K (docs/ssao.md, section 6):
    the hits of K-1 samples come from the float64 port run on the first K-1 kernel points."""
    k = len(inputs["kernel"])
    short = numpy_ssao.ssao(dict(inputs, kernel=inputs["kernel"][:-1])).astype(np.float64)  # min(2 (K-1-h) / (K-1), 1)
    unoccluded = np.rint(short * (k - 1) / 2).astype(np.int64)  # K-1-h where short < 1
    buggy = np.float32(2) * unoccluded.astype(np.float32) / np.float32(k)
    # short == 1 means h <= K/2 - 1, so 2 (K-1-h) / K >= 1: the clamp gives 1 there too
    return np.where(short < 1, np.minimum(buggy, np.float32(1)), np.float32(1)).astype(np.float32)


@pytest.mark.parametrize("which", ["small", "shadows"])
def test_an_ssao_loop_one_sample_short_passes_the_default_and_fails_the_fed_check(which, request, tmp_path):
    ref = request.getfixturevalue(which)
    inputs = numpy_ssao.load_inputs(ref.path)
    assert np.array_equal(numpy_ssao.ssao(inputs), ref["ao_raw"])  # the float64 port is the oracle, bit for bit
    buggy = _ssao_one_sample_short(inputs)
    k = ref.settings.ssao_samples
    changed = buggy != ref["ao_raw"]
    assert changed.mean() > 0.01 and np.allclose(np.abs(buggy - ref["ao_raw"])[changed], 2 / k)  # one sample each
    ref.assert_matches(buggy, layer="ao_raw")  # the whole-frame default allows one sample: blind to it
    with pytest.raises(ReferenceMismatch, match="fed-stage tolerance") as info:
        ref.assert_matches(buggy, layer="ao_raw", fed=True)
    assert info.value.comparison.failing == changed.sum()


def test_a_float16_light_accumulation_passes_the_default_and_fails_the_fed_check(small):
    inputs = numpy_global.load_inputs(small.path)
    image, _ = numpy_global.shade_global(inputs, accumulate=np.float16)
    lit = small["global"] > 1e-3
    relative = (image - small["global"])[lit] / small["global"][lit]
    assert 1e-4 < np.abs(relative).max() < 0.01  # float16 rounding: 2^-12 relative per light, 8 lights
    small.assert_matches(image, layer="global")  # 1e-4 + 1 %: blind to it
    with pytest.raises(ReferenceMismatch, match="fed-stage tolerance") as info:
        small.assert_matches(image, layer="global", fed=True)
    assert info.value.comparison.failing_fraction > 0.05


# ------------------------------------------------------------------- the flip share


def _one_light_flipped(ref, pixels):
    """global 10 % darker at ``pixels`` covered pixels: one light of about ten whose shadow test flipped."""
    image = ref["global"].copy()
    rows, cols = np.nonzero(ref["triangle_id"] >= 0)
    picked = np.linspace(0, len(rows) - 1, pixels).astype(int)
    image[rows[picked], cols[picked]] *= np.float32(0.9)
    return image


def test_the_fed_light_loop_allows_single_flipped_pixels_up_to_the_flip_share(small, shadows, tmp_path):
    assert int(FLIP_FRACTION * shadows["global"].shape[0] * shadows["global"].shape[1]) == 1  # 19 200 pixels
    shadows.assert_matches(_one_light_flipped(shadows, 1), layer="global", fed=True)
    with pytest.raises(ReferenceMismatch):
        assert_matches_reference(_one_light_flipped(shadows, 2), shadows, layer="global", fed=True,
                                 artifacts_dir=tmp_path)
    with pytest.raises(ReferenceMismatch):  # 3072 pixels: no flip allowed
        assert_matches_reference(_one_light_flipped(small, 1), small, layer="global", fed=True, artifacts_dir=tmp_path)


# ------------------------------------------------------------------- the interface


def test_fed_tolerances_of_other_layers_and_bad_input(small, tmp_path):
    for layer in ("depth", "triangle_id", "normal", "albedo", "uv"):
        assert fed_tolerance(layer) == default_tolerance(layer)  # the G-buffer is always "fed"
    assert fed_tolerance_of(small, "final") == fed_tolerance("final")
    with pytest.raises(ParameterError, match="needs lights=, irradiance_sum="):
        fed_tolerance("global")
    with pytest.raises(ParameterError, match="fed tolerances need a reference export"):
        assert_matches_reference(small["global"], small["global"], layer="global", fed=True)
    with pytest.raises(ParameterError, match="fed=True or a tolerance, not both"):
        small.assert_matches(small["ao"], layer="ao", fed=True, tolerance=default_tolerance("ao"))
    with pytest.raises(ParameterError, match="fed must be True or False"):
        small.assert_matches(small["ao"], layer="ao", fed="yes")
    # keywords adjust the fed tolerance: an ULP allowance for hardware whose division is not
    # correctly rounded (docs/oracle.md) does not let a one-sample error through
    nudged = np.nextafter(small["ao"], np.float32(0))
    small.assert_matches(nudged, layer="ao", fed=True, max_ulp=3)
    with pytest.raises(ReferenceMismatch):
        assert_matches_reference(nudged, small, layer="ao", fed=True, artifacts_dir=tmp_path)


def _two_pixel_source(normals, irradiance=((1.0, 1.0, 1.0),), directions=((0.0, 1.0, 0.0),)):
    """A reference of covered pixels at the origin, seen from (0, 0, 5), with the given lights."""
    from types import SimpleNamespace as NS

    n = len(normals)
    camera = NS(eye=(0.0, 0.0, 5.0), near=1.0, far=10.0, projection_matrix=np.eye(4))
    return NS(settings=NS(ssao_samples=16, ssao_tile=4), camera=camera,
              lights=NS(irradiance=np.array(irradiance), directions=np.array(directions)),
              buffers={"triangle_id": np.arange(n), "normal": np.array(normals, np.float32),
                       "position": np.zeros((n, 3), np.float32), "visibility": np.ones(n, np.float32)[None]})


def test_a_pixel_no_light_reaches_is_left_out_of_rho():
    """One light from above; the second pixel faces away from it (w = 0: visibility is 1 by
    definition, spec.md step 5) and must not make rho 0."""
    source = _two_pixel_source([[0, 0.6, 0.8], [0, -0.6, 0.8]])
    assert fed_parameters(source, "visibility")["weight_floor"] == pytest.approx(0.6)
    tol = fed_tolerance_of(source, "visibility")
    assert tol.max_abs == pytest.approx(10 * UNIT_ROUNDOFF / 0.6)
    assert fed_parameters(_two_pixel_source([[0, -1, 0]]), "visibility")["weight_floor"] == 1.0  # no pixel lit
    ones = source.buffers["visibility"]
    with pytest.warns(UninformativeReferenceWarning):  # (a constant reference: here, on purpose)
        assert assert_matches_reference(ones.copy(), {"visibility": ones}, layer="visibility", tolerance=tol)


def test_a_tiny_rho_is_floored():
    grazing = _two_pixel_source([[0, 1e-9, 1.0], [0, 1, 0]])
    rho = fed_parameters(grazing, "visibility")["weight_floor"]
    assert 0 < rho < WEIGHT_FLOOR_MIN
    assert fed_tolerance_of(grazing, "visibility").max_abs == 10 * UNIT_ROUNDOFF / WEIGHT_FLOOR_MIN <= 6e-4
