"""The OpenGL client against the oracle, stage by stage, at hybridocc's default tolerances.

Two ways of feeding each stage: **fed**, with the oracle's own inputs (its G-buffer, its
shadow maps, the exported lights), so a failure is that stage's; and the **whole frame**,
every stage fed by the client's previous one (lights sampled from the probe on the host).
Configurations: tests/configurations.py (default, fins and courtyard scenes at 96 x 72 and
160 x 120, and the "edges" scene for the fill rule).
"""
import numpy as np
import pytest

import checks
from configurations import CONFIGS

LAYERS = ("depth", "triangle_id", "normal", "albedo", "position", "visibility", "global", "ao_raw", "ao", "final")


@pytest.mark.parametrize("name", CONFIGS)
def test_gbuffer(name, frame):
    ref, inp, out, _ = frame(name)
    assert checks.coverage(ref["triangle_id"], out["triangle_id"]), "covered pixels differ"
    # ids: the same coverage, and a pixel may go to another triangle where two triangles'
    # depths are within float32 interpolation error of each other (measured: 0 to 2 pixels)
    differ = int((out["triangle_id"] != ref["triangle_id"]).sum())
    assert differ <= 0.0005 * out["triangle_id"].size, f"{differ} pixels with another triangle id"
    for layer in ("triangle_id", "depth", "normal", "albedo"):
        ref.assert_matches(out[layer], layer=layer, name=f"{name}-{layer}")


def test_coverage_on_pixel_centre_edges(frame):
    """Squares whose silhouettes run through 20 pixel centres each: the fill rule decides
    those pixels, and the client (top-left, like the oracle) gets every one of them."""
    ref, _, out, _ = frame("edges")
    covered = ref["triangle_id"] >= 0
    assert covered.sum() == 6 * 25  # 5 x 5 of each 6 x 6 block of centres: top and left edges owned
    assert np.array_equal(out["triangle_id"], ref["triangle_id"])


@pytest.mark.parametrize("name", CONFIGS)
def test_shadow_maps(name, frame):
    ref, _, _, maps = frame(name)
    ref_maps = ref.inputs["shadow_maps"]
    covered = checks.map_coverage(ref_maps, maps)
    assert covered, f"shadow-map coverage differs: {covered.summary()}"
    result = checks.shadow_maps(ref_maps, maps)
    assert result, result.summary()


@pytest.mark.parametrize("name", CONFIGS)
def test_lights_from_the_probe(name, frame):
    ref, _, out, _ = frame(name)
    assert np.array_equal(out["light_directions"], ref.inputs["light_directions"])
    result = checks.lights(ref.inputs["light_irradiance"], out["light_irradiance"])
    assert result, result.summary()


@pytest.mark.parametrize("name", CONFIGS)
def test_global_pass_fed_with_the_oracle_inputs(name, config_reference, renderer):
    ref = config_reference(name)
    from hybridocc_gl import Inputs
    inp = Inputs.from_export(ref.inputs)
    out = renderer(config=name).global_pass(inp, ref.buffers, inp.light_directions, inp.light_irradiance,
                                 maps=ref.inputs["shadow_maps"])
    for layer in ("position", "visibility", "global"):  # within the float32 bounds of hybridocc.oracle.fed
        ref.assert_matches(out[layer], layer=layer, fed=True, name=f"{name}-fed-{layer}")


@pytest.mark.parametrize("name", CONFIGS)
def test_local_pass_and_combination_fed_with_the_oracle_inputs(name, config_reference, renderer):
    ref = config_reference(name)
    from hybridocc_gl import Inputs
    inp = Inputs.from_export(ref.inputs)
    r = renderer(config=name)
    ao_raw = r.ssao(inp, ref["depth"])
    assert (ref["ao_raw"] < 1).sum() > 20, "a trivial AO image would test nothing"
    # the fed tolerances: exact (ao_raw, final; ao when K is a power of two, else a float32 bound)
    ref.assert_matches(ao_raw, layer="ao_raw", fed=True, name=f"{name}-fed-ao_raw")
    ref.assert_matches(r.filter(inp, ref["ao_raw"], ref["depth"]), layer="ao", fed=True, name=f"{name}-fed-ao")
    ref.assert_matches(r.combine(inp, ref["global"], ref["ao"]), layer="final", fed=True, name=f"{name}-fed-final")


@pytest.mark.parametrize("name", CONFIGS)
def test_whole_frame(name, frame):
    ref, _, out, _ = frame(name)
    for layer in LAYERS:
        ref.assert_matches(out[layer], layer=layer, name=f"{name}-{layer}")
