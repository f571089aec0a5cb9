"""The command line: outputs, manifest digests, help text, and one-line errors with no output."""
import json
import subprocess
import sys

import numpy as np
import pytest

from hybridocc.cli import main
from hybridocc.io import buffer_digest, read_exr
from hybridocc.pipeline import LAYERS

SMALL = ["--width", "64", "--height", "48", "--lights", "8", "--shadow-res", "64", "--ssao-samples", "8", "--quiet"]


def test_render_writes_exr_png_and_a_manifest_whose_digests_match(tmp_path):
    out = tmp_path / "render"
    assert main(["render", "sphere", *SMALL, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["buffers.exr", "final.png", "manifest.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    layers = read_exr(out / "buffers.exr")
    assert set(layers) == set(LAYERS)
    for name in LAYERS:
        assert manifest["buffers"][name]["sha256"] == buffer_digest(layers[name]), name
        assert manifest["buffers"][name]["shape"] == list(layers[name].shape)
    assert manifest["settings"]["lights"] == 8 and manifest["settings"]["width"] == 64
    assert set(manifest["timings_s"]) >= {"gbuffer", "global", "local"}
    assert manifest["versions"]["numba"] and manifest["output_format_version"] >= 1
    np.testing.assert_array_equal(layers["final"], layers["global"] * layers["ao"][..., None])


def test_help_documents_every_option_and_its_default():
    result = subprocess.run([sys.executable, "-m", "hybridocc.cli", "render", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    for option in ("--probe", "--lights", "--shadow-res", "--width", "--height", "--ssao-samples",
                   "--ssao-radius", "--seed", "--out"):
        assert option in result.stdout
    assert "(default: 128)" in result.stdout and "(default: 512)" in result.stdout


@pytest.mark.parametrize("args, message", [
    (["missing.obj"], "scene file not found"),
    (["--probe", "missing.exr"], "missing.exr"),
    (["--lights", "0"], "lights"),
    (["--lights", "5000"], "lights"),
    (["--ssao-samples", "5"], "even"),
    (["--width", "-3"], "width"),
    (["--width", "16384", "--height", "16384", "--shadow-res", "8192", "--lights", "4096"], "GiB"),
])
def test_bad_input_prints_one_line_exits_2_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "never"
    result = subprocess.run([sys.executable, "-m", "hybridocc.cli", "render", *args, "--quiet", "--out", str(out)],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hybridocc: error:") and message in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_bad_probe_texels_are_reported(tmp_path):
    from hybridocc.model.probe import Probe, save_probe

    rad = np.ones((8, 16, 3), np.float32)
    path = tmp_path / "probe.exr"
    save_probe(path, Probe(rad, "latlong"))
    rad[2, 3, 1] = np.nan
    import OpenEXR

    channels = {c: np.ascontiguousarray(rad[..., i]) for i, c in enumerate("RGB")}
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, channels) as f:
        f.write(str(tmp_path / "nan.exr"))
    result = subprocess.run([sys.executable, "-m", "hybridocc.cli", "render", "plane", "--probe", "nan.exr", "--quiet",
                             "--out", "o"], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2 and "NaN" in result.stderr and not (tmp_path / "o").exists()


def test_top_level_help_imports_no_renderer():
    """`hybridocc --help` builds one-line entries only: numba, trimesh and the stages stay unloaded."""
    import subprocess
    import sys

    code = ("import sys; from hybridocc.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numba', 'trimesh', 'hybridocc.pipeline') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip().splitlines()[-1] == "[]"
    assert all(name in run.stdout for name in ("render", "export", "compare", "animate", "truth", "sweep"))
