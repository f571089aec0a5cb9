"""The pytest plugin, run in inner pytest sessions (pytester), and the example in examples/."""
import shutil
from pathlib import Path

import pytest

# In-process pytester runs remove the modules first imported inside them; numpy (and other
# extension modules) cannot be imported twice, so import everything the inner runs use here.
import hybridocc.oracle.compare  # noqa: F401
import hybridocc.formats.export  # noqa: F401
import hybridocc.oracle.pytest_plugin  # noqa: F401
import imageio.v3  # noqa: F401
import numpy  # noqa: F401
import skimage.metrics  # noqa: F401

pytest_plugins = ["pytester"]

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gpu_oracle_test"
# the plugin was imported above, before the inner sessions' assertion rewriting: silence that warning
PLUGIN = ["-p", "hybridocc.oracle.pytest_plugin", "-W", "ignore::pytest.PytestAssertRewriteWarning"]


@pytest.fixture
def inner(pytester, monkeypatch):
    """pytester with only the plugin under test (no entry-point plugins: -p works before and after
    hybridocc's pytest11 entry point is installed)."""
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")
    return pytester


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("hybridocc-cache")


PASSING = """
    import numpy as np
    from hybridocc.pipeline import RenderSettings

    def test_named(hybridocc_reference):
        ref = hybridocc_reference("plane-small")
        assert ref["final"].shape == (48, 64, 3) and ref.settings.lights == 8
        ref.assert_matches(ref["final"].copy(), layer="final")

    def test_custom(hybridocc_reference):
        ref = hybridocc_reference(RenderSettings(width=32, height=24, lights=2, shadow_resolution=32,
                                                 ssao_samples=4), scene="plane")
        assert ref["ao"].shape == (24, 32) and ref.inputs["ssao_kernel"].shape == (4, 3)
        assert ref.path.name.startswith("custom-")
"""


def oracle_files(cache):
    return sorted(Path(cache).glob("v*/*/oracle.json"))


def test_references_are_rendered_once_then_cached_and_updated_on_request(inner):
    inner.makepyfile(PASSING)
    inner.runpytest(*PLUGIN).assert_outcomes(passed=2)
    files = oracle_files(inner.path / ".pytest_cache" / "d" / "hybridocc")  # the default cache
    assert [f.parent.name.split("-")[0] for f in files] == ["custom", "plane"]
    stamps = [f.stat().st_mtime_ns for f in files]
    inner.runpytest(*PLUGIN).assert_outcomes(passed=2)
    assert [f.stat().st_mtime_ns for f in files] == stamps
    result = inner.runpytest(*PLUGIN, "--hybridocc-update")
    result.assert_outcomes(passed=2)
    assert all(a != b for a, b in zip(stamps, (f.stat().st_mtime_ns for f in files)))
    assert any("hybridocc: reference cache" in line for line in result.outlines)


def test_update_renders_each_reference_once_per_session(inner, shared_cache):
    inner.makepyfile("""
        import importlib
        import pytest

        module = importlib.import_module("hybridocc.oracle.testing")  # where the fixture calls export
        CALLS = []

        @pytest.fixture(autouse=True, scope="module")
        def count_exports():
            original = module.export
            module.export = lambda *a, **k: (CALLS.append(1), original(*a, **k))[1]
            yield
            module.export = original

        @pytest.mark.parametrize("i", range(3))
        def test_again(hybridocc_reference, i):
            assert hybridocc_reference("plane-small")["depth"].shape == (48, 64)

        def test_zz_count():
            print("EXPORTS", len(CALLS))
    """)
    cache = f"--hybridocc-cache={shared_cache}"
    inner.runpytest(*PLUGIN, cache).assert_outcomes(passed=4)  # renders, unless another test did
    inner.runpytest(*PLUGIN, cache, "-s").stdout.fnmatch_lines(["*EXPORTS 0*"])
    inner.runpytest(*PLUGIN, cache, "-s", "--hybridocc-update").stdout.fnmatch_lines(["*EXPORTS 1*"])


def test_a_failing_comparison_writes_artifacts_and_reports_them(inner, shared_cache, tmp_path):
    inner.makepyfile(test_gpu="""
        def test_broken_ao(hybridocc_reference, hybridocc_artifacts):
            ref = hybridocc_reference("plane-small")
            ref.assert_matches(ref["ao"] * 0.5, layer="ao")
    """)
    artifacts = tmp_path / "art"
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={shared_cache}", f"--hybridocc-artifacts={artifacts}")
    result.assert_outcomes(failed=1)
    folder = artifacts / "test_gpu.py_test_broken_ao"
    assert sorted(p.name for p in folder.iterdir()) == ["ao.diff.png", "ao.exr", "ao.reference.png", "ao.result.png"]
    text = result.stdout.str()
    assert "ReferenceMismatch" in text and "FAIL: layer 'ao'" in text and "max abs error 0.5" in text
    assert "hybridocc artifacts" in text and "hybridocc comparison artifacts" in text
    assert str(folder / "ao.diff.png") in text


def test_bad_configurations_fail_the_test_with_a_clear_message(inner, shared_cache):
    inner.makepyfile("""
        def test_typo(hybridocc_reference):
            hybridocc_reference("defualt-small")
    """)
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={shared_cache}")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*ParameterError: unknown hybridocc configuration 'defualt-small'; named ones:*"])


def test_an_uninformative_comparison_warns_in_the_report(inner, shared_cache):
    inner.makepyfile("""
        def test_plane_ao(hybridocc_reference):
            ref = hybridocc_reference("plane-small")
            ref.assert_matches(ref["ao"], layer="ao")
    """)
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={shared_cache}")
    result.assert_outcomes(passed=1, warnings=1)
    result.stdout.fnmatch_lines(["*UninformativeReferenceWarning: hybridocc reference layer 'ao' is uninformative: it "
                                 "takes the single value 1*(plane-small is an unoccluded plane by design*"])


def test_options_are_documented(inner):
    result = inner.runpytest(*PLUGIN, "--help")
    result.stdout.fnmatch_lines(["*--hybridocc-cache=DIR*", "*--hybridocc-update*", "*--hybridocc-verify*",
                                 "*--hybridocc-artifacts=DIR*"])


def test_an_edited_cached_reference_is_rendered_again_and_verify_re_renders(inner, tmp_path):
    """The fixture's cache: an oracle.json edited to 16 lights is not used (rendered again, with
    a warning); --hybridocc-verify renders again and compares even what passes the checks."""
    import json

    inner.makepyfile("""
        def test_lights(hybridocc_reference):
            assert hybridocc_reference("plane-small").settings.lights == 8
    """)
    cache = tmp_path / "cache"
    inner.runpytest(*PLUGIN, f"--hybridocc-cache={cache}").assert_outcomes(passed=1)
    (oracle,) = oracle_files(cache)
    meta = json.loads(oracle.read_text())
    meta["settings"]["lights"] = 16
    oracle.write_text(json.dumps(meta))
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={cache}")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["*HybridoccWarning: hybridocc reference cache * rendered again, its oracle.json "
                                 "records other settings than asked: lights 16 (asked 8)*"])
    stamp = oracle.stat().st_mtime_ns
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={cache}", "--hybridocc-verify")
    result.assert_outcomes(passed=1)
    assert oracle.stat().st_mtime_ns != stamp and "HybridoccWarning" not in result.stdout.str()  # same bits


def test_the_example_project_passes(inner, shared_cache):
    for file in EXAMPLE.glob("*.py"):
        shutil.copy(file, inner.path / file.name)
    result = inner.runpytest(*PLUGIN, f"--hybridocc-cache={shared_cache}", "-rP")
    result.assert_outcomes(passed=4)
    # the global-pass test prints its summary: some pixel over the threshold (a number >= 1, so
    # that this does not also match "0 pixels"), none failing after the position tolerance
    import re

    assert re.search(r"over threshold [1-9][0-9]* pixels? .*before the position tolerance, 0 after",
                     result.stdout.str()), result.stdout.str()


@pytest.mark.parametrize("how", ["-p", "pytest_plugins", "entry point alone"])
def test_the_installed_plugin_also_loads_by_its_module_name(pytester, monkeypatch, how):
    """With hybridocc installed (its pytest11 entry point autoloads, as in a user's project),
    ``-p hybridocc.oracle.pytest_plugin`` and ``pytest_plugins = [...]`` as docs/oracle.md shows
    them must not register the plugin a second time (pytest refuses a module registered under
    two names: the entry point is named after the module)."""
    from importlib.metadata import entry_points

    names = [e.name for e in entry_points(group="pytest11") if e.value == "hybridocc.oracle.pytest_plugin"]
    assert names == ["hybridocc.oracle.pytest_plugin"], names
    monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)  # what an installed user has
    pytester.makepyfile(test_fixture="def test_fixture(hybridocc_cache_dir):\n    assert hybridocc_cache_dir\n")
    if how == "pytest_plugins":
        pytester.makeconftest('pytest_plugins = ["hybridocc.oracle.pytest_plugin"]\n')
    result = pytester.runpytest_subprocess(*(["-p", "hybridocc.oracle.pytest_plugin"] if how == "-p" else []))
    result.assert_outcomes(passed=1)
