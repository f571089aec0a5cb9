"""Another project's test suite: its NumPy stages checked against hybridocc with the pytest plugin.

``hybridocc_reference(name)`` renders and exports a named configuration once (then it comes
from the cache), and ``ref.assert_matches(candidate, layer=...)`` compares with the layer's
default tolerance, writing result / reference / diff images when it fails.
"""
import numpy as np

import numpy_global
import numpy_ssao


def test_ssao_and_filter_are_bit_identical(hybridocc_reference):
    ref = hybridocc_reference("default-ao")  # an export directory: ref.path
    inputs = numpy_ssao.load_inputs(ref.path)
    ao_raw = numpy_ssao.ssao(inputs)
    assert (ao_raw < 1).sum() > 50  # not a trivial image
    ref.assert_matches(ao_raw, layer="ao_raw", max_abs=0)  # equal values, every pixel
    ref.assert_matches(numpy_ssao.filter_ao(ao_raw, inputs), layer="ao", max_abs=0)


def test_float32_ssao_passes_the_default_tolerance(hybridocc_reference):
    ref = hybridocc_reference("default-ao")
    inputs = numpy_ssao.load_inputs(ref.path)
    ao_raw = numpy_ssao.ssao(inputs, precision=np.float32)
    ref.assert_matches(ao_raw, layer="ao_raw")  # up to one flipped sample (2 / K) in 0.1 % of the pixels
    ref.assert_matches(numpy_ssao.filter_ao(ao_raw, inputs, precision=np.float32), layer="ao")


def test_float32_stages_fed_with_the_oracle_inputs_pass_the_fed_tolerances(hybridocc_reference):
    """Each stage fed with the oracle's own inputs (its depth, its ao_raw, its shadow maps) is
    held to what that stage's arithmetic allows (fed=True, docs/oracle.md "Fed stages"): the
    same values for SSAO, filter and combination, a float32 error bound for the light loop."""
    ref = hybridocc_reference("default-ao", shadow_maps="all")
    inputs = numpy_ssao.load_inputs(ref.path)
    ref.assert_matches(numpy_ssao.ssao(inputs, precision=np.float32), layer="ao_raw", fed=True)
    ref.assert_matches(numpy_ssao.filter_ao(ref["ao_raw"], inputs, precision=np.float32), layer="ao", fed=True)
    image, visibility = numpy_global.shade_global(numpy_global.load_inputs(ref.path))
    ref.assert_matches(visibility, layer="visibility", fed=True)
    ref.assert_matches(image, layer="global", fed=True)
    ref.assert_matches(ref["global"] * ref["ao"][..., None], layer="final", fed=True)


def test_float32_global_pass_with_our_own_shadow_maps(hybridocc_reference):
    """Our shadow maps come from a rasterizer that owns the bottom and right edges (hybridocc draws
    such maps with fill_rule="bottom-right", standing in for the GPU's).  Texels on shared edges
    differ, so a pixel can land on the other side of a shadow edge: over the threshold where it
    is, but the reference has its value one pixel away.  The position tolerance (1 pixel, both
    directions) lets it pass even with no failing pixel allowed."""
    ref = hybridocc_reference("default-shadows")
    ours = hybridocc_reference("default-shadows", fill_rule="bottom-right", shadow_maps="all")
    image, visibility = numpy_global.shade_global(numpy_global.load_inputs(ref.path, maps_from=ours.path))
    strict = dict(max_failing_fraction=0)
    result = ref.assert_matches(visibility, layer="visibility", **strict)
    print(result.summary())  # shown with pytest -s / -rP: "over threshold ... before the position tolerance, 0 after"
    ref.assert_matches(image, layer="global", **strict)
    ref.assert_matches(image * ref["ao"][..., None], layer="final", **strict)
