"""The oracle must reject wrong implementations: every seeded bug of the client fails a layer.

Each bug of ``hybridocc_gl.BUGS`` is one switch (``Renderer(bugs={name})`` or
``HYBRIDOCC_GL_BUG=name``).  At the tolerances of tests/checks.py (hybridocc's defaults for
every layer the oracle renders, plus coverage, shadow maps and lights) the correct client
passes every check on every configuration, and every bug fails at least one layer it
touches and none it does not.  ``DETECTED_ON`` is the first configuration (in the order of
measure.py's sweep) on which the bug fails; the full table is in README.md and
docs/oracle.md (``python examples/opengl/measure.py --bugs-only`` regenerates it).
"""
import pytest

import checks
from configurations import CONFIGS
from hybridocc_gl import BUGS

DETECTED_ON = {bug: "default-96x72" for bug in BUGS}
DETECTED_ON["fill_bottom_right"] = "edges"      # needs edges through pixel centres (coverage)
DETECTED_ON["no_face_camera"] = "courtyard-96x72"  # the only scene here seen from behind its normals


@pytest.mark.parametrize("name", [*CONFIGS, "edges"])
def test_correct_client_passes_every_check(name, frame):
    ref, _, out, maps = frame(name)
    results = checks.all_layers(ref, out, maps)
    assert not checks.failing(results), "\n".join(r.summary() for r in results.values() if not r)


def test_the_catalogue_has_at_least_twelve_bugs():
    assert len(BUGS) >= 12


@pytest.mark.parametrize("bug", BUGS)
def test_seeded_bug_fails_a_layer_it_touches(bug, frame):
    ref, _, out, maps = frame(DETECTED_ON[bug], bugs={bug})
    failing = set(checks.failing(checks.all_layers(ref, out, maps)))
    touched = set(BUGS[bug][1])
    assert failing & touched, f"{bug}: no layer fails"
    assert failing <= touched, f"{bug}: fails layers it does not touch: {sorted(failing - touched)}"
