"""Bad sweep specs and sweep entries (issue 29, slice E; docs/errors.md): bounded, refused before
anything is written, and never a traceback.

* a spec over the entry limit is refused before it is expanded, with the count;
* an empty spec (no [axes], no [[entries]]) is refused instead of rendering one default entry;
* a FIFO (a folder) as the spec, a scene or a probe is refused with the right words, not read;
* an entry too large for the workers' memory is not sent to a worker: it fails in the summary
  in one line, and no Dask "Compute Failed" traceback reaches the user for any failing entry;
* a probe that is not found names every accepted format;
* an unreachable scheduler, a full disk or a store the workers cannot see leaves no new folder.
"""
import errno
import hashlib
import os
import socket
import subprocess
import sys

import pytest

from hybridocc import sweep
from hybridocc.cli import main
from hybridocc.errors import HybridoccError, InputFileError, ParameterError
from hybridocc.formats.store import Store

pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")

TINY = {"width": 32, "height": 24, "lights": 2, "shadow_res": 32, "ssao_samples": 2, "samples": 16}
TINY_TOML = "[fixed]\nwidth = 32\nheight = 24\nlights = 2\nshadow_res = 32\nssao_samples = 2\n"
#: a spec of 100 x 100 x 100 = 10^6 points, far over the default limit
MILLION = "[axes]\nseed = [" + ", ".join(map(str, range(100))) + "]\nlights = [" + ", ".join(
    map(str, range(1, 101))) + "]\nshadow_res = [" + ", ".join(map(str, range(32, 132))) + "]\n"


def snapshot(folder):
    """Names and SHA-256 of every file below ``folder`` (None if it does not exist)."""
    if not folder.exists():
        return None
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line_exit_2(capsys, argv, message):
    """``hybridocc ARGV`` exits 2 with one line ``hybridocc: error: ...`` holding ``message``."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hybridocc: error: ") and message in err, err
    return err


def run_cli(args, timeout=60):
    """``hybridocc ARGS`` in a subprocess, bounded in time (a hang is a failure, not a stuck run)."""
    code = "import sys; from hybridocc.cli import main; sys.exit(main(sys.argv[1:]))"
    try:
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hybridocc {' '.join(args)} still ran after {timeout} s")


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    """A store with one valid entry (a sweep of one tiny render): (root, its files' digests)."""
    root = tmp_path_factory.mktemp("good") / "store"
    summary = sweep.run_sweep({"fixed": TINY, "axes": {"scene": ["plane"]}}, root, workers=1, processes=False)
    assert summary.ok and len(summary.rendered) == 1
    return root, snapshot(root)


# ---------------------------------------------------------------------------- the entry limit


def test_a_spec_over_the_entry_limit_is_refused_before_it_is_expanded(tmp_path, good_store):
    """10^6 points: one line with the count and the limit at once (was: 400 s of silent
    planning while memory grew 12 MB/s); a good store given as --out is left as it was."""
    spec = tmp_path / "million.toml"
    spec.write_text(MILLION)
    root, before = good_store
    done = run_cli(["sweep", str(spec), "--out", str(root), "--threads"], timeout=60)
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("hybridocc: error: ")
    assert f"{spec}: this spec asks for 1,000,000 entries (the product of its [axes]: 100 x 100 x 100); " \
           f"the limit is {sweep.spec.MAX_ENTRIES:,}" in done.stderr
    assert "--max-entries" in done.stderr and snapshot(root) == before


def test_the_limit_is_the_product_of_the_axes_and_can_be_raised(tmp_path):
    data = {"axes": {"seed": list(range(10)), "lights": [1, 2, 3]}}
    with pytest.raises(ParameterError, match=r"asks for 30 entries .*: 10 x 3\); the limit is 29 ") as info:
        sweep.parse_spec(data, max_entries=29)
    assert "\n" not in str(info.value)
    assert len(sweep.parse_spec(data, max_entries=30).points) == 30
    assert len(sweep.parse_spec(data, max_entries=None).points) == 30  # no limit
    listed = {"entries": [{"seed": s} for s in range(12)]}
    with pytest.raises(ParameterError, match=r"asks for 12 entries \(its \[\[entries\]\]\); the limit is 11 "):
        sweep.parse_spec(listed, max_entries=11)
    with pytest.raises(ParameterError, match="max_entries must be an integer"):
        sweep.parse_spec(data, max_entries=0)
    spec = tmp_path / "spec.toml"
    spec.write_text("[axes]\nseed = [0, 1, 2]\n")
    with pytest.raises(ParameterError, match=f"{spec}: this spec asks for 3 entries; the limit is 2 "):
        sweep.load_spec(spec, max_entries=2)
    with pytest.raises(ParameterError, match="this spec asks for 3 entries; the limit is 2 "):
        sweep.run_sweep(sweep.parse_spec({"axes": {"seed": [0, 1, 2]}}), tmp_path / "store", max_entries=2)
    assert not (tmp_path / "store").exists()


# ---------------------------------------------------------------------------- the spec file


@pytest.mark.parametrize("text", ["", "[sweep]\nname = 'nothing'\n", TINY_TOML, TINY_TOML + "[axes]\n"],
                         ids=["empty", "name-only", "fixed-only", "empty-axes"])
def test_a_spec_that_names_no_entry_is_refused(tmp_path, capsys, text):
    """Was: one entry of defaults rendered, exit 0."""
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store"), "--threads", "--workers", "1"],
                    f"{spec}: the spec names no entries: give [axes] or [[entries]]")
    assert not (tmp_path / "store").exists()


def test_a_fifo_as_the_spec_is_refused_not_read(tmp_path):
    """Was: the sweep blocked forever opening the FIFO."""
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    done = run_cli(["sweep", str(fifo), "--out", str(tmp_path / "store")], timeout=60)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert f"sweep spec {fifo}: is not a regular file (a FIFO)" in done.stderr
    assert not (tmp_path / "store").exists()


def test_a_folder_as_the_spec_is_called_a_folder(tmp_path, capsys):
    (tmp_path / "spec.toml").mkdir()
    one_line_exit_2(capsys, ["sweep", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "store")],
                    f"sweep spec {tmp_path / 'spec.toml'}: is a directory, not a file")
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize("name, what", [("scene", "scene file"), ("probe", "probe file")])
def test_a_fifo_or_a_folder_as_a_scene_or_probe_of_a_spec_says_what_it_is(tmp_path, capsys, name, what):
    os.mkfifo(tmp_path / "pipe.obj")
    (tmp_path / "folder.exr").mkdir()
    for target, words in (("pipe.obj", "is not a regular file (a FIFO)"), ("folder.exr", "is a directory")):
        spec = tmp_path / "spec.toml"
        spec.write_text(TINY_TOML + f"[axes]\n{name} = ['{target}']\n")
        one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store")],
                        f"{what} {tmp_path / target}: {words}")
        assert not (tmp_path / "store").exists()


def test_a_probe_not_found_names_every_accepted_format(tmp_path, capsys):
    """Was: "... nor an EXR file", while .hdr, .pic and .pfm probes work."""
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_TOML + "[axes]\nprobe = ['sky.hdr']\n")
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store")],
                    f"probe 'sky.hdr' is neither 'default', 'uniform[:RADIANCE]' nor a probe file "
                    f"(.exr, .hdr/.pic, .pfm) in {tmp_path}")
    cv2 = pytest.importorskip("cv2")
    import numpy as np

    cv2.imwrite(str(tmp_path / "sky.hdr"), np.full((16, 32, 3), 0.5, np.float32))  # a Radiance RGBE probe
    (task,) = sweep.plan(sweep.load_spec(spec)).tasks
    assert task["task"]["probe"] == str(tmp_path / "sky.hdr")


# ---------------------------------------------------------------------------- entries that cannot fit


def counting_produce(monkeypatch, fail=None):
    """Count the calls of ``produce`` on the (in-process) workers; ``fail(entry, call)`` may raise."""
    calls = {}
    original = sweep.produce

    def counting(entry, directory):
        calls[entry["key"]] = calls.get(entry["key"], 0) + 1
        if fail is not None:
            fail(entry, calls[entry["key"]])
        return original(entry, directory)

    monkeypatch.setattr(sweep.entry, "produce", counting)  # execute_entry calls it
    return calls


def test_entries_that_cannot_fit_are_not_sent_to_a_worker(tmp_path, monkeypatch, capfd):
    """A render, a truth and an export too large for the workers' memory fail in the summary,
    one line each, without a try; the others run.  Was: each sent twice, two Dask "Compute
    Failed" tracebacks each (the truth and export not even refused on the worker)."""
    monkeypatch.setattr(sweep.cluster, "available_memory", lambda: 256 * 2**20, raising=False)  # the workers' 256 MiB
    spec = {"fixed": TINY, "entries": [
        {"scene": "plane"},
        {"scene": "sphere", "width": 16384, "height": 16384},  # about 62 GiB: the render refuses it too
        {"scene": "sphere", "method": "truth", "level": "lights", "width": 1024, "height": 768},  # 353 MiB
        {"scene": "sphere", "method": "export", "lights": 8, "shadow_res": 4096, "shadow_maps": "all"},  # 1 GiB
    ]}
    calls = counting_produce(monkeypatch)
    summary = sweep.run_sweep(spec, tmp_path / "store", workers=2, processes=False)
    plane, render, truth, export = sweep.plan(sweep.parse_spec(spec)).keys
    assert calls == {plane: 1} and summary.rendered == [plane]
    failures = {key: (error, attempts) for key, _, error, attempts in summary.failures}
    assert set(failures) == {render, truth, export} and {a for _, a in failures.values()} == {0}
    assert failures[render][0].startswith("ResourceError: this render needs about 62.3 GiB of memory but the "
                                          "workers have at most 256 MiB available; lower the image size")
    assert failures[truth][0].startswith("ResourceError: this truth needs about 353 MiB")
    assert failures[export][0].startswith("ResourceError: this export needs about 1.0 GiB")
    text = summary.format()
    assert f"FAILED {render[:16]} (" in text and ") not sent to a worker: ResourceError: this render" in text
    assert len(text.splitlines()) == 4 and not summary.ok
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Compute Failed" not in err
    assert Store(tmp_path / "store").keys() == [plane]


def test_an_entry_too_large_through_the_command_line_is_one_line_of_the_summary(tmp_path, monkeypatch, capfd):
    monkeypatch.setattr(sweep.cluster, "available_memory", lambda: 8 * 2**30, raising=False)
    spec = tmp_path / "spec.toml"
    spec.write_text("[fixed]\nlights = 2\nshadow_res = 32\nssao_samples = 2\n"
                    "[axes]\nscene = ['sphere']\nsize = [[32, 24], [16384, 16384]]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "store"), "--threads", "--workers", "1",
                 "--quiet"]) == 1
    err = capfd.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 2 and "1 rendered" in lines[0] and "1 failed" in lines[0], err
    assert lines[1].startswith("FAILED ") and "not sent to a worker: ResourceError: this render needs about" in lines[1]
    assert "Traceback" not in err and "Compute Failed" not in err


def test_a_failing_entry_is_one_line_and_a_refusal_is_not_retried(tmp_path, monkeypatch, capfd):
    """An entry refused on the worker (a HybridoccError) is tried once; another error (here an
    OSError) is retried; neither prints a traceback.  Was: both tried twice, four tracebacks."""
    def fail(entry, call):
        if entry["task"]["scene"] == "plane":
            raise InputFileError("the scene changed since the sweep was planned (its geometry digest differs)")
        if entry["task"]["scene"] == "fins":
            raise OSError(errno.EIO, "Input/output error")

    calls = counting_produce(monkeypatch, fail)
    spec = {"fixed": TINY, "axes": {"scene": ["plane", "fins", "sphere"]}}
    summary = sweep.run_sweep(spec, tmp_path / "store", workers=2, processes=False)
    plane, fins, sphere = sweep.plan(sweep.parse_spec(spec)).keys
    assert calls == {plane: 1, fins: 2, sphere: 1} and summary.rendered == [sphere]
    failures = {key: (error, attempts) for key, _, error, attempts in summary.failures}
    changed = "InputFileError: the scene changed since the sweep was planned (its geometry digest differs)"
    assert failures == {plane: (changed, 1), fins: ("OSError: [Errno 5] Input/output error", 2)}
    assert "after 1 attempt: InputFileError" in summary.format()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Compute Failed" not in err


# ---------------------------------------------------------------------------- nothing created before the checks


def closed_port():
    """A local TCP port nothing listens on."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_an_unreachable_scheduler_leaves_no_new_store(tmp_path, monkeypatch, capsys, good_store):
    """Was: the store (entries/, staging/, store.json) created, then "cannot connect" after 20 s."""
    monkeypatch.setattr(sweep.cluster, "CONNECT_TIMEOUT", "2s", raising=False)
    address = f"tcp://127.0.0.1:{closed_port()}"
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_TOML + "[axes]\nscene = ['plane']\n")
    new = tmp_path / "new" / "store"
    err = one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(new), "--scheduler", address],
                          f"cannot reach the scheduler {address}: ")
    assert "Timed out" in err and not (tmp_path / "new").exists()
    root, before = good_store  # an existing store: left as it was
    spec.write_text(TINY_TOML + "[axes]\nscene = ['sphere']\n")
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(root), "--scheduler", address],
                    "cannot reach the scheduler")
    assert snapshot(root) == before


@pytest.mark.parametrize("existing", [False, True], ids=["new-folders", "empty-folder"])
def test_a_full_disk_when_the_store_is_created_leaves_nothing(tmp_path, monkeypatch, capsys, existing):
    """Was: an OSError traceback (exit 1) and the folders entries/ and staging/ left behind."""
    import hybridocc.formats.store as store_module

    def full(path, obj, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", os.fspath(path))

    monkeypatch.setattr(store_module, "write_json", full)  # the marker store.json
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_TOML + "[axes]\nscene = ['plane']\n")
    new = tmp_path / "deep" / "store"
    if existing:
        new.mkdir(parents=True)
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(new), "--threads", "--workers", "1"],
                    f"{new}: cannot create the store (No space left on device)")
    assert os.listdir(new) == [] if existing else not (tmp_path / "deep").exists()


def test_a_new_store_the_workers_cannot_see_is_removed(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sweep.cluster, "store_visible", lambda root, store_id: False)  # in-process workers see it
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_TOML + "[axes]\nscene = ['plane']\n")
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store"), "--threads", "--workers", "1"],
                    "cannot see the store")
    assert not (tmp_path / "store").exists()


def test_an_empty_spec_through_the_api_raises_one_line(tmp_path):
    with pytest.raises(HybridoccError, match="the spec names no entries") as info:
        sweep.run_sweep({}, tmp_path / "store")
    assert "\n" not in str(info.value) and not (tmp_path / "store").exists()


def test_the_command_line_raises_or_lowers_the_limit(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text("[axes]\nseed = [0, 1, 2]\nlights = [1, 2]\n")
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store"), "--max-entries", "5"],
                    "this spec asks for 6 entries (the product of its [axes]: 3 x 2); the limit is 5 ")
    one_line_exit_2(capsys, ["sweep", str(spec), "--out", str(tmp_path / "store"), "--max-entries", "0"],
                    "max_entries must be an integer >= 1, got 0")
    assert not (tmp_path / "store").exists()
