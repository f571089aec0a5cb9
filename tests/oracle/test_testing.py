"""hybridocc.testing: assert_matches_reference, configurations, the reference cache."""
import warnings

import numpy as np
import pytest

from hybridocc.errors import HybridoccWarning, ParameterError
from hybridocc.io import read_exr
from hybridocc.testing import CONFIGURATIONS, Reference, ReferenceMismatch, assert_matches_reference, configuration, reference


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def sphere(cache):
    return reference("sphere-small", cache_dir=cache)


def test_a_passing_candidate_returns_the_comparison_and_writes_nothing(sphere, tmp_path):
    result = assert_matches_reference(sphere["final"].copy(), sphere, layer="final", artifacts_dir=tmp_path / "a")
    assert result.passed and result.layer == "final"
    assert not (tmp_path / "a").exists()


def test_a_failing_candidate_raises_with_figures_and_artifact_paths(sphere, tmp_path):
    candidate = sphere["ao"].copy()
    candidate[10:14, 20:30] = 0.5
    candidate[2, 3] = np.nan
    with pytest.raises(ReferenceMismatch) as info:
        assert_matches_reference(candidate, sphere, layer="ao", artifacts_dir=tmp_path, name="my_ao")
    error = info.value
    assert isinstance(error, AssertionError)
    message = str(error)
    assert "FAIL: layer 'ao'" in message and "41 of 3072 pixels fail" in message
    assert "candidate holds 1 NaN and 0 Inf values" in message and "max abs error 0.5" in message
    assert f"artifacts in {tmp_path}" in message
    names = ["my_ao.result.png", "my_ao.reference.png", "my_ao.diff.png", "my_ao.exr"]
    assert all(name in message for name in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    arrays = read_exr(tmp_path / "my_ao.exr")
    assert np.array_equal(arrays["result"], candidate, equal_nan=True)
    assert np.array_equal(arrays["reference"], sphere["ao"])
    assert error.comparison.failing == 41 and error.artifacts["diff"] == tmp_path / "my_ao.diff.png"


def test_overrides_and_mappings(sphere, tmp_path):
    shifted = {"final": np.roll(sphere["final"], 1, axis=0)}
    with pytest.raises(ReferenceMismatch):  # a whole image one row down is not a raster tie (compare's alignment test)
        assert_matches_reference(shifted, sphere.buffers, layer="final", artifacts_dir=tmp_path)
    # with the alignment test and the over-threshold cap off, the position tolerance forgives it
    assert_matches_reference(shifted, sphere.buffers, layer="final", max_failing_fraction=0, shift_test=False,
                             max_over_threshold_fraction=1)
    with pytest.raises(ReferenceMismatch):
        assert_matches_reference(shifted, sphere, layer="final", position_tolerance=0, max_failing_fraction=0,
                                 shift_test=False, max_over_threshold_fraction=1, artifacts_dir=tmp_path)


@pytest.mark.filterwarnings("ignore::hybridocc.errors.UninformativeReferenceWarning")  # a trivial reference on purpose
def test_ao_raw_tolerance_follows_the_references_sample_count(sphere, tmp_path):
    assert sphere.settings.ssao_samples == 8
    candidate = sphere["ao_raw"].copy()
    candidate[20, 30] -= 0.25  # one flipped sample of 8
    sphere.assert_matches(candidate, layer="ao_raw")  # 1 pixel of 3072 is within 0.1 %
    with pytest.raises(ReferenceMismatch, match=r"\|error\| <= 0.125"):
        assert_matches_reference(candidate, sphere["ao_raw"], layer="ao_raw", max_failing_fraction=0,
                                 artifacts_dir=tmp_path)  # a bare array: K = 16 assumed


@pytest.mark.filterwarnings("ignore::hybridocc.errors.UninformativeReferenceWarning")  # a trivial reference on purpose
def test_other_dtypes_get_npz_artifacts(tmp_path):
    ref = np.zeros((4, 4))
    with pytest.raises(ReferenceMismatch):
        assert_matches_reference(ref + 1, ref, layer="depth", artifacts_dir=tmp_path)
    assert (tmp_path / "depth.npz").is_file() and np.load(tmp_path / "depth.npz")["result"][0, 0] == 1


def test_bad_input_is_a_parameter_error(sphere, tmp_path):
    with pytest.raises(ParameterError, match="shapes differ"):
        assert_matches_reference(sphere["final"][:10], sphere, layer="final", artifacts_dir=tmp_path)
    with pytest.raises(ParameterError, match="no layer 'beauty'"):
        assert_matches_reference(np.zeros((48, 64, 3), np.float32), sphere, layer="beauty")
    with pytest.raises(ParameterError, match="artifact name"):
        assert_matches_reference(sphere["ao"] + 1, sphere, layer="ao", name="../x", artifacts_dir=tmp_path)


def test_default_artifacts_dir_is_the_environment_or_a_temporary(sphere, tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDOCC_ARTIFACTS", str(tmp_path / "env"))
    with pytest.raises(ReferenceMismatch, match="env"):
        assert_matches_reference(sphere["ao"] * 0.5, sphere, layer="ao")
    assert (tmp_path / "env" / "ao.diff.png").is_file()


# ------------------------------------------------------------------- configurations


def test_configurations_and_their_keys():
    from hybridocc.pipeline import RenderSettings

    small = configuration("sphere-small")
    assert small.name == "sphere-small" and small.scene == "sphere" and small.settings.width == 64
    assert configuration("sphere-small").key() == small.key()
    assert configuration("sphere-small", seed=1).key() != small.key()
    assert configuration("sphere-small", seed=1).name == "sphere-small-custom"
    assert configuration("sphere-small", shadow_batch_size=1).key() == small.key()  # changes no bit
    assert configuration("sphere-small", shadow_maps="all").key() != small.key()
    assert configuration(RenderSettings(width=8, height=8), scene="plane").name == "custom"
    assert set(CONFIGURATIONS) >= {"default-small", "default-ao", "sphere-small", "plane-small", "default"}
    with pytest.raises(ParameterError, match="unknown hybridocc configuration"):
        configuration("nope")
    with pytest.raises(ParameterError, match="bad configuration"):
        configuration("sphere-small", colour="red")
    with pytest.raises(ParameterError, match="none of these"):
        configuration(scene="missing.obj").key()


def test_the_key_follows_the_output_format_version(monkeypatch, tmp_path):
    import hybridocc.pipeline

    before = configuration("plane-small").key()
    monkeypatch.setattr(hybridocc.pipeline, "OUTPUT_FORMAT_VERSION", hybridocc.pipeline.OUTPUT_FORMAT_VERSION + 1)
    assert configuration("plane-small").key() != before
    ref = reference("plane-small", cache_dir=tmp_path)
    assert ref.path.parent.name == f"v{hybridocc.pipeline.OUTPUT_FORMAT_VERSION}"


def test_file_scenes_are_keyed_by_content(tmp_path):
    import trimesh

    path = tmp_path / "tri.obj"
    trimesh.creation.box().export(path)
    first = configuration(scene=str(path), width=8, height=8).key()
    trimesh.creation.box(extents=(2, 1, 1)).export(path)
    assert configuration(scene=str(path), width=8, height=8).key() != first


def test_reference_is_cached_and_updated(cache):
    ref = reference("plane-small", cache_dir=cache)
    oracle = ref.path / "oracle.json"
    stamp = oracle.stat().st_mtime_ns
    again = reference("plane-small", cache_dir=cache)
    assert isinstance(again, Reference) and again.path == ref.path and oracle.stat().st_mtime_ns == stamp
    assert np.array_equal(again["depth"], ref["depth"]) and again.inputs["ssao_kernel"].shape == (8, 3)
    updated = reference("plane-small", cache_dir=cache, update=True)
    assert oracle.stat().st_mtime_ns != stamp and np.array_equal(updated["final"], ref["final"])
    with pytest.raises(ParameterError, match="no layer"):
        ref["beauty"]


def test_a_damaged_cache_entry_is_rendered_again(cache):
    ref = reference("plane-small", cache_dir=cache)
    (ref.path / "oracle.json").write_text("{}")
    with pytest.warns(HybridoccWarning, match="rendered again, its oracle.json is unreadable"):
        assert reference("plane-small", cache_dir=cache)["final"].shape == (48, 64, 3)


def test_a_cache_entry_the_index_has_no_record_of_is_rendered_again(cache):
    from hybridocc.oracle.testing import CACHE_INDEX_DIR

    ref = reference("plane-small", cache_dir=cache)
    for record in (ref.path.parent / CACHE_INDEX_DIR).glob("*.json"):
        record.unlink()  # as a cache written before the index existed
    with pytest.warns(HybridoccWarning, match="the cache's index has no record of it"):
        again = reference("plane-small", cache_dir=cache)
    assert again.path == ref.path
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        reference("plane-small", cache_dir=cache)  # recorded now: used without a word


@pytest.mark.parametrize("damage", ["flip a byte of an .npy", "truncate a .bin", "delete an .npy"])
def test_a_cache_entry_with_a_damaged_array_is_rendered_again(cache, damage):
    ref = reference("plane-small", cache_dir=cache)
    good = np.array(ref["final"])
    entry = ref.inputs.meta["arrays"][next(n for n in ref.inputs.names if n.endswith("final"))]
    npy, binary = ref.path / entry["npy"], ref.path / entry["bin"]
    if damage.startswith("flip"):
        data = bytearray(npy.read_bytes())
        data[-3] ^= 0xFF
        npy.write_bytes(bytes(data))
    elif damage.startswith("truncate"):
        binary.write_bytes(binary.read_bytes()[:-8])
    else:
        npy.unlink()
    with pytest.warns(HybridoccWarning, match="rendered again, a file differs from oracle.json"):
        again = reference("plane-small", cache_dir=cache)
    assert np.array_equal(again["final"], good)
    again.inputs.verify()  # the cache entry is whole again


# ------------------------------------------------------------------- informative presets

#: a constant candidate must be over the default threshold on 10 x the 0.1 % the defaults allow to fail
INFORMATIVE_SHARE = 0.01


def _constant_candidate_share(ref, layer):
    """Share of the pixels where the image holding ``layer``'s most common value everywhere is over
    the layer's default threshold (depth in view depth, docs/oracle.md): what a constant
    candidate -- an SSAO returning ones, a light loop that never shadows -- would fail by."""
    from hybridocc.oracle.compare import default_tolerance

    image = ref[layer]
    flat = image.reshape(image.shape[0] * image.shape[1], -1).astype(np.float64)
    values, counts = np.unique(flat, axis=0, return_counts=True)
    mode = values[np.argmax(counts)]
    tol = default_tolerance(layer, ssao_samples=ref.settings.ssao_samples)
    if layer == "depth":
        n, f = ref.inputs.camera.near, ref.inputs.camera.far
        flat, mode = (n * f / (f - np.minimum(x, 1) * (f - n)) for x in (flat, mode))
    return float((np.abs(flat - mode) > tol.max_abs + tol.max_rel * np.abs(flat)).any(axis=1).mean())


def _uninformative_layers(ref):
    return {layer for layer in ref.buffers if _constant_candidate_share(ref, layer) < INFORMATIVE_SHARE}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "default" else n
                                  for n in CONFIGURATIONS])
def test_every_preset_exercises_every_layer_it_does_not_declare_trivial(name, tmp_path):
    """AO below 1, shadows, ids and silhouettes on enough pixels that a constant candidate fails
    every layer's default check by ten times its allowance; a layer trivial by design (the
    unoccluded plane) is declared, with its reason, in CONFIGURATIONS."""
    ref = reference(name, cache_dir=tmp_path)  # its own cache: other tests here tamper with theirs
    declared = set(CONFIGURATIONS[name].get("trivial", {}))
    assert _uninformative_layers(ref) == declared, {n: _constant_candidate_share(ref, n) for n in ref.buffers}
    covered = (ref["triangle_id"] >= 0).mean()
    assert INFORMATIVE_SHARE < covered < 1 - INFORMATIVE_SHARE  # silhouettes against the background
    assert CONFIGURATIONS[name]["description"]


def test_the_former_default_small_tested_nothing_in_ao(cache):
    """default-small before issue 26: the SSAO radius 3 % of the diagonal, about a pixel at 64 x 48."""
    ref = reference("default-small", cache_dir=cache, ssao_radius=None)
    assert np.all(ref["ao"] == 1) and {"ao", "ao_raw"} <= _uninformative_layers(ref)


def test_an_uninformative_comparison_warns_and_says_why(cache, sphere):
    from hybridocc.errors import UninformativeReferenceWarning

    plane = reference("plane-small", cache_dir=cache)
    with pytest.warns(UninformativeReferenceWarning, match=r"reference layer 'ao' is uninformative: it takes the "
                      r"single value 1.*cannot tell a right implementation from a wrong one \(plane-small is an "
                      r"unoccluded plane by design") as record:
        plane.assert_matches(np.ones_like(plane["ao"]), layer="ao")
    with pytest.warns(UninformativeReferenceWarning, match="reference layer 'visibility'") as direct:
        assert_matches_reference(plane["visibility"], plane, layer="visibility")
    assert record[0].filename == direct[0].filename == __file__  # pointed at the test's own line
    small = reference("default-small", cache_dir=cache)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        small.assert_matches(small["ao"], layer="ao")
        sphere.assert_matches(sphere["visibility"], layer="visibility")


def test_depth_is_compared_in_view_depth_with_the_references_planes(sphere):
    camera = sphere.inputs.camera
    result = sphere.assert_matches(sphere["depth"], layer="depth")
    assert result.near_far is not None and tuple(result.near_far) == (camera.near, camera.far), result.near_far
    assert assert_matches_reference(sphere["depth"], sphere["depth"], layer="depth").near_far is None  # no camera
