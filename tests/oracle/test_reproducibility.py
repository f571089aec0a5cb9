"""Bit-reproducibility: golden digests, processes, thread counts, JIT cache, performance knobs."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.pipeline import OUTPUT_FORMAT_VERSION
from hybridocc.oracle.reproducibility import render_digests, verify_manifest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "golden"))
from configs import CONFIGS, DIGESTS, compute  # noqa: E402

GOLDEN = json.loads(DIGESTS.read_text())
REGENERATE = "regenerate with `.venv/bin/python tests/golden/configs.py --update`, bump OUTPUT_FORMAT_VERSION and describe it in CHANGELOG.md"

SMALL = dict(width=80, height=60, lights=24, shadow_resolution=96, ssao_samples=8, seed=3)
DIGEST_SCRIPT = """
import json, sys
import hybridocc as ho
from hybridocc.oracle.reproducibility import render_digests
print(json.dumps(render_digests(ho.render("default", **json.loads(sys.argv[1])))))
"""


def test_golden_file_matches_the_output_format_version():
    assert GOLDEN["output_format_version"] == OUTPUT_FORMAT_VERSION, REGENERATE
    assert set(GOLDEN["configs"]) == set(CONFIGS)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if c["slow"] else n
                                  for n, c in CONFIGS.items()])
def test_golden_digests(name):
    expected = GOLDEN["configs"][name]["digests"]
    got = compute(name)
    changed = sorted(k for k in expected if got.get(k) != expected[k])
    assert set(got) == set(expected) and not changed, f"{name}: buffers {changed} changed bits; {REGENERATE}"


def small_digests():
    return render_digests(ho.render("default", **SMALL))


def test_repeated_renders_in_one_process_give_the_same_bits():
    assert small_digests() == small_digests()


def test_performance_knobs_change_no_bit():
    reference = small_digests()
    threads = numba.get_num_threads()
    try:
        for batch, nthreads in ((1, 1), (5, threads), (24, 1)):
            numba.set_num_threads(nthreads)
            result = ho.render("default", shadow_batch_size=batch, **SMALL)
            assert render_digests(result) == reference, (batch, nthreads)
    finally:
        numba.set_num_threads(threads)


def run_digest_process(env_overrides):
    env = dict(os.environ, **env_overrides)
    out = subprocess.run([sys.executable, "-c", DIGEST_SCRIPT, json.dumps(SMALL)], capture_output=True, text=True,
                         env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_separate_processes_thread_counts_and_a_cold_jit_cache_give_the_same_bits(tmp_path):
    reference = small_digests()
    cold = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    runs = {
        "cold cache, 1 thread": dict(cold, NUMBA_NUM_THREADS="1"),
        "warm cache, 2 threads": dict(cold, NUMBA_NUM_THREADS="2"),
        "warm cache, 1 thread": dict(cold, NUMBA_NUM_THREADS="1"),
        "default cache, 2 threads": {"NUMBA_NUM_THREADS": "2"},
    }
    for label, env in runs.items():
        assert run_digest_process(env) == reference, label
    assert any((tmp_path / "numba-cache").rglob("*.nbi")), "the cold run should have filled its cache"


def test_render_verify_reports_match_and_mismatch_buffer_by_buffer(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = ["render", "sphere", "--width", "48", "--height", "36", "--lights", "8", "--shadow-res", "64",
            "--ssao-samples", "8", "--quiet", "--out", "run"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(["render", "--verify", "run/manifest.json", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "10 of 10 buffers match bit for bit" in out and "MISMATCH" not in out
    manifest = json.loads(Path("run/manifest.json").read_text())
    manifest["buffers"]["ao"]["sha256"] = "0" * 64  # as if an older build had made other bits
    Path("run/manifest.json").write_text(json.dumps(manifest))
    assert main(["render", "--verify", "run/manifest.json", "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "ao           MISMATCH" in out and "9 of 10 buffers match" in out


def test_verify_refuses_what_it_cannot_re_render(tmp_path):
    result = ho.render(ho.scenes.plane_scene(), width=16, height=12, lights=2, shadow_resolution=16, ssao_samples=2)
    ho.write_render(result, tmp_path)
    with pytest.raises(ho.InputFileError, match="in memory"):
        verify_manifest(tmp_path / "manifest.json")
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(ho.InputFileError, match="not a hybridocc render manifest"):
        verify_manifest(tmp_path / "other.json")


def test_verify_re_renders_a_frame_of_a_builtin_animation(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", "tube", "--frames", "2", "--width", "40", "--height", "30", "--lights", "6",
                 "--shadow-res", "48", "--ssao-samples", "4", "--quiet", "--out", "anim"]) == 0
    capsys.readouterr()
    assert main(["render", "--verify", "anim/frame_0001/manifest.json", "--quiet"]) == 0
    assert "10 of 10 buffers match bit for bit" in capsys.readouterr().out
