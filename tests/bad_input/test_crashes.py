"""Issue 29, slice D: no crash, no hang, no traceback on hostile input (docs/errors.md).

* a probe rotation of any finite size renders as the same angle reduced mod 360 (1e307 degrees
  made NaN texel directions, a light index out of range in the sampling kernel and a segfault,
  or a black image with a false "all-zero probe?" warning);
* a FIFO given where a file is read (the ``--camera`` JSON, a ``compare`` .npy) is refused in
  one line instead of blocking forever;
* an empty or cut ``.npy``, a glTF whose camera is orthographic, a zero up vector, an eye at
  1e308 and near / far planes that float32 depth cannot resolve (1e-300, 1e308) are one line
  that says what is wrong, exit 2;
* an OSError that escapes a command (a full disk, ``ulimit -f``, a read-only file system, a
  permission refused) is one line with exit 2, not a traceback; other exceptions still propagate.

Everything that could crash or hang runs in a subprocess with a timeout, so a regression fails
the test instead of killing or blocking the suite.
"""
import base64
import errno
import json
import math
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hybridocc as ho
import hybridocc.cli as cli
from hybridocc.cli import main
from hybridocc.io import read_exr

#: the checkout whose hybridocc the tests import: the subprocesses run the same code
REPO = Path(ho.__file__).resolve().parents[1]
TINY = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]
#: a subprocess that imports hybridocc and loads the cached kernels takes a few seconds; a hang never ends
SECONDS = 240
HUGE = 1e307
REDUCED = math.fmod(HUGE, 360.0)  # exact: what 1e307 degrees is, within (-360, 360)


def run_cli(args, cwd, *, timeout=SECONDS, limit_file_bytes=None):
    """``python -m hybridocc.cli ARGS`` in a subprocess of the same checkout: (status, stderr)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))

    def limit():  # ulimit -f in the child only (Python ignores SIGXFSZ: a write gets EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_file_bytes, limit_file_bytes))

    done = subprocess.run([sys.executable, "-m", "hybridocc.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limit if limit_file_bytes is not None else None)
    return done.returncode, done.stderr


def assert_one_line_error(status, stderr, *words):
    """Exit 2, one line ``hybridocc: error: ...`` holding ``words``, no traceback."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert status == 2, (status, stderr)
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("hybridocc: error: "), stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def one_line_main(capsys, argv):
    """``main(argv)`` in this process: (status, the single stderr line)."""
    status = main(list(map(str, argv)))
    err = capsys.readouterr().err
    return status, err


# ---------------------------------------------------------------------------------------------
# 1. probe rotations of any size

def test_a_huge_probe_rotation_renders_as_the_reduced_angle(tmp_path):
    """render --probe-rotation 1e307: exit 0, no warning, the bits of --probe-rotation fmod(1e307, 360)."""
    outputs = {}
    for name, rotation in (("huge", HUGE), ("reduced", REDUCED), ("negative", -HUGE)):
        status, err = run_cli(["render", "sphere", *TINY, f"--probe-rotation={rotation!r}",
                               "--out", tmp_path / name], tmp_path)
        assert status == 0, (name, status, err)
        assert "warning" not in err, err  # HEAD: "every light has zero irradiance (an all-zero probe?)"
        outputs[name] = read_exr(tmp_path / name / "buffers.exr")
    assert outputs["huge"]["final"].max() > 0.0
    for layer, pixels in outputs["reduced"].items():
        assert np.array_equal(outputs["huge"][layer], pixels), layer
    manifest = json.loads((tmp_path / "huge" / "manifest.json").read_text())
    assert manifest["settings"]["probe_rotation"] == HUGE  # recorded as given


def test_a_huge_probe_rotation_samples_the_same_lights_as_its_reduced_angle(tmp_path):
    """sample_probe and the background at 1e307 degrees, in a subprocess (HEAD: NaN directions gave
    a light index past the end of the sums, a write out of bounds, usually a segfault)."""
    script = (
        "import math, numpy as np, hybridocc as ho\n"
        "from hybridocc.model.probe import Probe\n"
        "from hybridocc.stages.sampling import sample_probe\n"
        "rad = ho.default_probe(64).radiance\n"
        "for layout, image in (('latlong', rad), ('angular', rad[:, :32])):\n"
        "    for r in (1e307, -1e307, 1e300, 3.6e5 + 12.5):\n"
        "        a = sample_probe(Probe(image, layout, rotation=r), 16)\n"
        "        b = sample_probe(Probe(image, layout, rotation=math.fmod(r, 360.0)), 16)\n"
        "        assert np.isfinite(a.irradiance).all() and a.irradiance.sum() > 0, (layout, r)\n"
        "        assert np.array_equal(a.irradiance, b.irradiance), (layout, r)\n"
        "print('ok')\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(REPO)),
                          capture_output=True, text=True, timeout=SECONDS)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr[-2000:])


def test_a_huge_probe_rotation_gives_the_same_truth_and_animation(tmp_path):
    """truth (HEAD: exit 0 with a black truth) and animate (HEAD: a segfault after frame_0000/)."""
    truth = {}
    for name, rotation in (("huge", HUGE), ("reduced", REDUCED)):
        status, err = run_cli(["truth", "plane", "--level", "lights", "--lights", "4", "--width", "8", "--height", "6",
                               "--quiet", f"--probe-rotation={rotation!r}", "--out", tmp_path / f"truth_{name}"],
                              tmp_path)
        assert status == 0, (name, status, err)
        truth[name] = read_exr(tmp_path / f"truth_{name}" / "buffers.exr")["final"]
    assert truth["huge"].max() > 0.0 and np.array_equal(truth["huge"], truth["reduced"])
    status, err = run_cli(["animate", "flag", "--frames", "2", "--preview", "none", *TINY, f"--probe-rotation={HUGE!r}",
                           "--out", tmp_path / "anim"], tmp_path)
    assert status == 0, (status, err)
    assert (tmp_path / "anim" / "frame_0001" / "buffers.exr").is_file()


# ---------------------------------------------------------------------------------------------
# 2. FIFOs where a file is read: refused at once, never opened

@pytest.fixture
def fifo(tmp_path):
    def make(name):
        path = tmp_path / name
        os.mkfifo(path)
        return path
    return make


@pytest.mark.parametrize("name", ["camera.json", "camera"])
def test_a_fifo_as_camera_file_is_refused_not_waited_on(tmp_path, fifo, name):
    path = fifo(name)
    status, err = run_cli(["render", "sphere", *TINY, "--camera", path, "--out", tmp_path / "out"], tmp_path)
    assert_one_line_error(status, err, str(path), "is not a regular file (a FIFO)")
    assert not (tmp_path / "out").exists()


def test_a_fifo_as_compare_npy_is_refused_not_waited_on(tmp_path, fifo):
    path = fifo("layer.npy")
    good = tmp_path / "good.npy"
    np.save(good, np.zeros((2, 3), np.float32))
    status, err = run_cli(["compare", good, path], tmp_path)
    assert_one_line_error(status, err, str(path), "is not a regular file (a FIFO)")


@pytest.mark.parametrize("kind, words", [("fifo", "is not a regular file (a FIFO)"), ("folder", "is a directory"),
                                         ("device", "is not a regular file (a character device)")])
def test_a_probe_that_is_not_a_file_is_named_so_not_waited_on(tmp_path, fifo, kind, words):
    """--probe naming a FIFO (HEAD: blocked in the reader), a folder or /dev/zero (HEAD: "probe
    file not found")."""
    path = {"fifo": lambda: fifo("sky.exr"), "folder": lambda: tmp_path, "device": lambda: Path("/dev/zero")}[kind]()
    status, err = run_cli(["render", "sphere", *TINY, "--probe", path, "--out", tmp_path / "out"], tmp_path)
    assert_one_line_error(status, err, str(path), words)
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------
# 3. one line, exit 2, for what used to be a traceback or the wrong words

def npy_cases(folder):
    """Broken .npy files: (path, words the message must hold)."""
    np.save(folder / "good.npy", np.arange(12.0).reshape(3, 4))
    data = (folder / "good.npy").read_bytes()
    cases = {"empty.npy": (b"", "the file is empty"), "cut.npy": (data[:-8], "the file has 216 bytes"),
             "header.npy": (data[:20], "cannot read as .npy"), "magic.npy": (b"not numpy at all", "cannot read as .npy"),
             "lying.npy": (data.replace(b"(3, 4)", b"(9, 9)"), "announces (9, 9)")}
    for name, (content, _) in cases.items():
        (folder / name).write_bytes(content)
    np.save(folder / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    cases["objects.npy"] = (None, "Python objects")
    return {folder / name: words for name, (_, words) in cases.items()}


def test_broken_npy_files_to_compare_are_one_line(tmp_path, capsys):
    for path, words in npy_cases(tmp_path).items():
        status, err = one_line_main(capsys, ["compare", tmp_path / "good.npy", path])
        assert_one_line_error(status, err, str(path), words)


def gltf_with_camera(path, camera):
    """A one-triangle glTF whose only node besides the mesh holds ``camera``."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    tree = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"camera": 0, "translation": [0.3, 0.3, 3.0]}],
        "cameras": [camera],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}],
        "bufferViews": [{"buffer": 0, "byteLength": len(positions)}],
        "buffers": [{"byteLength": len(positions),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(positions).decode()}],
    }
    path.write_text(json.dumps(tree))
    return path


def test_an_orthographic_gltf_camera_is_named_as_such(tmp_path, capsys):
    ortho = gltf_with_camera(tmp_path / "ortho.gltf", {"type": "orthographic", "orthographic": {
        "xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}})
    status, err = one_line_main(capsys, ["render", ortho, *TINY, "--camera", "gltf", "--out", tmp_path / "out"])
    assert_one_line_error(status, err, "orthographic cameras are not supported")
    assert not (tmp_path / "out").exists()
    partial = gltf_with_camera(tmp_path / "partial.gltf", {"type": "perspective", "perspective": {
        "yfov": 0.8, "znear": 0.1}})  # no aspectRatio: optional in glTF, but trimesh passes it over
    status, err = one_line_main(capsys, ["render", partial, *TINY, "--camera", "gltf", "--out", tmp_path / "out"])
    assert_one_line_error(status, err, "'yfov', 'znear' and 'aspectRatio'")
    perspective = gltf_with_camera(tmp_path / "persp.gltf", {"type": "perspective", "perspective": {
        "yfov": 0.8, "znear": 0.1, "aspectRatio": 1.0}})
    assert main(["render", str(perspective), *TINY, "--camera", "gltf", "--out", str(tmp_path / "ok")]) == 0
    capsys.readouterr()


CAMERA_CASES = [
    ("zero-up", {"up": [0, 0, 0]}, ["up vector is (0, 0, 0)"]),
    ("huge-eye", {"eye": [1e308, 0, 0]}, ["eye", "overflows float64", "at most 1e+28"]),
    ("far-eye", {"eye": [1e29, 0, 0]}, ["eye", "beyond the supported magnitude 1e+28"]),
    ("tiny-near", {"near": 1e-300, "far": 100.0}, ["camera near", "1e-30"]),
    ("huge-far", {"near": 0.1, "far": 1e308}, ["camera far", "1e+30"]),
    ("deep-range", {"near": 1e-6, "far": 100.0}, ["far / near", "2^24", "raise near to at least 5.96046e-06"]),
    ("narrow-fov", {"fov_y": 5e-324}, ["fov_y", "1e-06"]),
]


@pytest.mark.parametrize("name,change,words", CAMERA_CASES, ids=[c[0] for c in CAMERA_CASES])
def test_degenerate_cameras_are_one_line_that_says_what_is_wrong(tmp_path, capsys, name, change, words):
    """HEAD: zero up was "parallel", an eye at 1e308 "not distinct", near 1e-300 an empty image
    (exit 0), far 1e308 inf in ``position`` (exit 0), fov 5e-324 a ZeroDivisionError traceback."""
    entry = dict({"eye": [0.0, 1.0, 5.0], "target": [0.0, 0.0, 0.0]}, **change)
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(entry))
    status, err = one_line_main(capsys, ["render", "sphere", *TINY, "--camera", path, "--out", tmp_path / "out"])
    line = assert_one_line_error(status, err, *words)
    assert "parallel" not in line and "distinct" not in line
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------
# 4. the last resort: an OSError that escapes a command

@pytest.mark.parametrize("code,words", [(errno.ENOSPC, "No space left on device (ENOSPC)"),
                                        (errno.EFBIG, "File too large (EFBIG)"),
                                        (errno.EROFS, "Read-only file system (EROFS)"),
                                        (errno.EACCES, "Permission denied (EACCES)")])
def test_an_oserror_escaping_a_command_is_one_line_exit_2(monkeypatch, capsys, tmp_path, code, words):
    import hybridocc.cli.render as command

    def fail(args):
        raise OSError(code, os.strerror(code), str(tmp_path / "out" / "buffers.exr"))

    monkeypatch.setattr(command, "run", fail)
    status, err = one_line_main(capsys, ["render", "sphere", "--out", tmp_path / "out"])
    assert_one_line_error(status, err, words, repr(str(tmp_path / "out" / "buffers.exr")))


def test_a_programming_error_still_propagates(monkeypatch, capsys):
    import hybridocc.cli.render as command

    def fail(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(command, "run", fail)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["render", "sphere"])


def test_describe_os_error_is_one_line_with_both_paths():
    exc = OSError(errno.EXDEV, "Invalid cross-device\nlink", "a", None, "b")
    assert cli.describe_os_error(exc) == "Invalid cross-device link (EXDEV): 'a' -> 'b'"
    assert cli.describe_os_error(OSError("plain")) == "plain"


def test_a_file_size_limit_is_one_line_not_a_traceback(tmp_path):
    """``ulimit -f``: the render's writes fail with EFBIG (HEAD: a traceback, exit 1)."""
    status, err = run_cli(["render", "sphere", *TINY, "--out", tmp_path / "out"], tmp_path,
                          limit_file_bytes=4096)
    assert_one_line_error(status, err)
    assert "File too large" in err or "EFBIG" in err or "too large" in err, err


# ---------------------------------------------------------------------------------------------
# 5. sizes in messages: enough precision to mean something

def test_an_export_that_cannot_fit_on_disk_names_real_sizes(monkeypatch, tmp_path):
    """HEAD: "writes about 0.0 GiB but ... has only 0.0 GiB free" (hybridocc/formats/export.py)."""
    from collections import namedtuple

    import hybridocc.formats.export as export

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(export.shutil, "disk_usage", lambda folder: usage(10**6, 10**6 - 1000, 1000))
    settings = ho.RenderSettings(shadow_resolution=16)
    with pytest.raises(ho.ResourceError) as info:
        export.check_export_size(settings, 4, tmp_path / "out")
    message = str(info.value)
    assert "0.0 GiB" not in message and "\n" not in message, message
    assert "8.0 KiB" in message or "8192 bytes" in message, message
    assert "1000 bytes" in message or "1000 B" in message, message
