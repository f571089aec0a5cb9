"""The oracle must reject wrong implementations: every seeded bug of the client fails a layer.

Each bug of ``hybridocc_gl.BUGS`` is one switch (``Renderer(bugs={name})`` or
``HYBRIDOCC_GL_BUG=name``).  At the tolerances of tests/checks.py (hybridocc's defaults for
every layer the oracle renders, plus coverage, shadow maps and lights) the correct client
passes every check on every configuration, and every bug fails at least one layer it
touches and none it does not, in the whole frame or in a stage fed with the oracle's inputs.
``DETECTED_ON`` is the configuration the test runs it on (one where it fails); the full table
is in README.md and docs/oracle.md (``python examples/opengl/measure.py --bugs-only``
regenerates it).  The catalogue holds at least one bug of each class of issue 26
(:data:`REQUIRED_CLASSES`), and a fragment-coordinate bug in each full-screen pass.
"""
import pytest

import checks
from configurations import CONFIGS
from hybridocc_gl import BUG_CLASSES, BUGS

DETECTED_ON = {bug: "default-96x72" for bug in BUGS}
DETECTED_ON["fill_bottom_right"] = "edges"      # needs edges through pixel centres (coverage)
DETECTED_ON["no_face_camera"] = "courtyard-96x72"  # the only scene here seen from behind its normals
# 16 + 16 + 8 lights: lights 15, 31 and 39 lost (measured: the whole frame passes on 3 of the 7
# single-batch configurations, default-160x120, fins-160x120 and edges, and fails both boundary ones)
DETECTED_ON["lights_skip_last_of_batch"] = "default-40l-b16-k12"

#: bugs no default check catches yet, with what will: strict xfails, so that the mark goes the
#: day they fail.  Empty since the fed-stage tolerances (hybridocc.oracle.fed) caught
#: accumulate_float16 (within the whole-frame global tolerance, 1e-4 + 1 %, but not the fed bound).
UNDETECTED = {}

REQUIRED_CLASSES = {"fragment coordinates", "loop bounds", "accumulation precision", "shadow-map texels",
                    "face culling", "noise addressing"}
FULL_SCREEN_PASSES = ("global", "ssao", "filter", "combine")


@pytest.mark.parametrize("name", [*CONFIGS, "edges"])
def test_correct_client_passes_every_check(name, frame):
    ref, _, out, maps = frame(name)
    results = checks.all_layers(ref, out, maps)
    assert not checks.failing(results), "\n".join(r.summary() for r in results.values() if not r)


def test_the_catalogue_covers_every_class():
    assert set(BUG_CLASSES) == set(BUGS), "every seeded bug has a class"
    missing = REQUIRED_CLASSES - set(BUG_CLASSES.values())
    assert not missing, f"no seeded bug of class {sorted(missing)}"
    for stage in FULL_SCREEN_PASSES:
        assert f"{stage}_fragcoord_corner" in BUGS, f"no fragment-coordinate bug in the {stage} pass"
    assert set(UNDETECTED) <= set(BUGS)


def _params():
    for bug in BUGS:
        marks = [pytest.mark.xfail(strict=True, reason=UNDETECTED[bug])] if bug in UNDETECTED else []
        yield pytest.param(bug, marks=marks, id=bug)


@pytest.mark.parametrize("bug", list(_params()))
def test_seeded_bug_fails_a_layer_it_touches(bug, frame, renderer):
    name = DETECTED_ON[bug]
    ref, inp, out, maps = frame(name, bugs={bug})
    failing = set(checks.failing(checks.all_layers(ref, out, maps)))
    if name != "edges":  # its AO is trivial, and the fill rule has no fed stage
        fed = checks.fed_layers(ref, checks.fed_outputs(renderer({bug}, name), ref, inp))
        failing |= set(checks.failing(fed))
    touched = set(BUGS[bug][1])
    assert failing & touched, f"{bug}: no layer fails"
    assert failing <= touched, f"{bug}: fails layers it does not touch: {sorted(failing - touched)}"
