"""The probe rotation in the truth's sampling table (level "probe")."""
import json

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.formats.export import export
from hybridocc.stages.sampling import sample_probe
from hybridocc.model.probe import Probe, rotate_y
from hybridocc.truth import render_truth
from hybridocc.truth import _kernels as K
from hybridocc.truth.probe_level import _probe_table


@pytest.mark.parametrize("layout,shape", [("latlong", (8, 16)), ("angular", (9, 9))])
def test_sampled_directions_turn_with_the_probe(layout, shape):
    rad = np.random.default_rng(0).random(shape + (3,)).astype(np.float32) + 0.1
    plain, turned = _probe_table(Probe(rad, layout)), _probe_table(Probe(rad, layout, rotation=-63.0))
    for t in (0, 4, shape[1] * shape[0] // 2, shape[0] * shape[1] - 3):
        for xi1, xi2 in ((0.5, 0.5), (0.1, 0.9), (0.99, 0.01)):
            d0 = np.array(K.sample_direction(t, xi1, xi2, plain))
            d1 = np.array(K.sample_direction(t, xi1, xi2, turned))
            assert np.allclose(d1, rotate_y(d0, -63.0), rtol=0, atol=1e-12)


def test_truth_and_export_see_the_turned_probe(tmp_path):
    expected = sample_probe(ho.default_probe().rotated(30.0), 4)
    truth = render_truth("plane", level="lights", lights=4, width=8, height=6, probe_rotation=30.0)
    assert np.array_equal(truth.lights.irradiance, expected.irradiance)
    assert truth.inputs["probe"]["rotation_deg"] == 30.0
    assert repr(truth).startswith("TruthResult(8x6, buffers=['final'") and "array(" not in repr(truth)
    export(tmp_path / "e", "plane", width=8, height=6, lights=4, shadow_resolution=16, ssao_samples=2,
              probe_rotation=30.0)
    oracle = json.loads((tmp_path / "e" / "oracle.json").read_text())
    assert oracle["settings"]["probe_rotation"] == 30.0
    assert np.array_equal(np.load(tmp_path / "e" / "light_irradiance.npy"), expected.irradiance)
