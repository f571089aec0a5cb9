"""Output folders appear whole or not at all; only regular files are written, only over our own
outputs; errors while writing are one line (issue 29, items 2, 3 and 7; docs/output_format.md,
"Atomicity").

* A kill -9 at every step of publishing a render, an export or an animation over an earlier
  run's folder (a user's files beside it) leaves the old folder or the new one, byte for byte.
* ``compare --json/--diff`` refuse a FIFO, a character device, a symbolic link and a folder at
  the target, leaving it as it was; so do the library's single-file writers.
* A file over ``ulimit -f`` (EFBIG), a full disk (ENOSPC) and a read-only file system (EROFS)
  give one line and exit 2, with no new folder and an old folder intact.
* ``--out`` a dangling link, a link loop or '' is refused before rendering.
"""
import errno
import hashlib
import json
import os
import stat
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.formats.export import export
from hybridocc.io import atomic, run_folder

TINY = dict(width=24, height=18, lights=4, shadow_resolution=32, ssao_samples=4)
TINY_ARGS = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4",
             "--quiet"]


def tree(folder):
    """Everything below ``folder``: relative path -> ("file", sha256) / ("link", target) / ("dir",)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if os.path.islink(path):
                out[rel] = ("link", os.readlink(path))
            elif os.path.isdir(path):
                out[rel] = ("dir",)
            else:
                with open(path, "rb") as handle:
                    out[rel] = ("file", hashlib.sha256(handle.read()).hexdigest())
    return out


def one_error_line(capsys, status, *words):
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("hybridocc: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------------------------
# A kill -9 at every step: the old folder or the new one, never a mix
# --------------------------------------------------------------------------------------------

#: renders the old and the new run once, then, for k = 1, 2, ..., forks a child that publishes the
#: new run over a fresh copy of the old folder and SIGKILLs itself just before its k-th change of
#: the file system (a rename, replace, link, unlink, rmdir, mkdir or exchange), until a child
#: finishes; prints the runs as JSON
DRIVER = textwrap.dedent(r"""
    import json, os, shutil, signal, sys
    import OpenEXR
    import hybridocc as ho
    from hybridocc import animation as anim
    from hybridocc.formats.export import export
    from hybridocc.io import run_folder

    kind, root, mode = sys.argv[1:4]
    tiny = dict(width=24, height=18, lights=4, shadow_resolution=32, ssao_samples=4)
    settings = ho.RenderSettings(**tiny)
    if kind == "animate":
        old_frames = anim.render_animation("tube", frames=3, settings=settings)
        new_frames = anim.render_animation("flag", frames=2, settings=settings)
        write_old = lambda d: ho.write_animation(old_frames, d)
        write_new = lambda d: ho.write_animation(new_frames, d)
    else:
        old, new = ho.render("plane", **tiny), ho.render("sphere", **tiny)
        write_old = lambda d: ho.write_render(old, d)
        if kind == "export":  # an export over a render, then a render over that export
            write_old = lambda d: export(d, "plane", **tiny)
        write_new = lambda d: ho.write_render(new, d)
    pristine, ref = os.path.join(root, "pristine"), os.path.join(root, "ref")
    write_old(pristine)
    with open(os.path.join(pristine, "notes.txt"), "w") as handle:
        handle.write("mine")
    os.mkdir(os.path.join(pristine, "mine"))
    with open(os.path.join(pristine, "mine", "data.txt"), "w") as handle:
        handle.write("also mine")
    os.symlink("notes.txt", os.path.join(pristine, "link"))
    write_new(ref)
    OpenEXR.set_global_thread_count(0)  # no pool threads for the forked children (docs/output_format.md)

    def counting(function, k):
        def wrapper(*args, **kwargs):
            counting.calls += 1
            if counting.calls == k:
                os.kill(os.getpid(), signal.SIGKILL)
            return function(*args, **kwargs)
        return wrapper

    runs = []
    for k in range(1, 2000):
        work = os.path.join(root, f"work_{k:04d}")
        shutil.copytree(pristine, work, symlinks=True)
        pid = os.fork()
        if pid == 0:
            counting.calls = 0
            for name in ("rename", "replace", "link", "unlink", "rmdir", "mkdir"):
                setattr(os, name, counting(getattr(os, name), k))
            run_folder.exchange_paths = counting(run_folder.exchange_paths, k)
            if mode == "in-place":
                run_folder._cannot_swap = lambda target: True
            try:
                write_new(work)
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        killed = os.WIFSIGNALED(status)
        runs.append([k, work, killed])
        if not killed:
            break
    print(json.dumps({"pristine": pristine, "ref": ref, "runs": runs}))
""")

USER_FILES = {"notes.txt", "mine", os.path.join("mine", "data.txt"), "link"}


def kill_at_every_step(kind, root, mode="swap"):
    result = subprocess.run([sys.executable, "-c", DRIVER, kind, str(root), mode], capture_output=True, text=True,
                            timeout=900, cwd=root)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    old = tree(report["pristine"])
    user = {rel: entry for rel, entry in old.items() if rel in USER_FILES}
    new = dict(tree(report["ref"]), **user)
    return report, old, new


@pytest.mark.parametrize("kind", ["render", pytest.param("export", marks=pytest.mark.slow), "animate"])
def test_a_kill_at_any_step_leaves_the_old_folder_or_the_new_one(kind, tmp_path):
    """A render over a render, a render over an export, an animation over a longer one: after a
    SIGKILL before any one change of the file system, the folder is the old one or the new one
    (a user's notes, folder and link kept), byte for byte, with nothing hidden in it."""
    report, old, new = kill_at_every_step(kind, tmp_path)
    runs = report["runs"]
    assert len(runs) > 3 and runs[-1][2] is False  # several steps, and the last child finished
    seen = set()
    for k, work, killed in runs:
        state = tree(work)
        assert state in (old, new), f"kill before step {k}: a mix of the old and new folders"
        seen.add("old" if state == old else "new")
        assert not [name for name in os.listdir(work) if name.startswith(".")], f"step {k}: hidden files left"
    assert seen == {"old", "new"} and tree(runs[-1][1]) == new
    # the staging folders of the killed writers are removed by the next write beside them
    ho.write_render(ho.render("plane", **TINY), tmp_path / "next")
    assert not [name for name in os.listdir(tmp_path) if name.startswith(".")]


def test_a_kill_while_publishing_in_place_never_leaves_a_manifest_over_other_files(tmp_path):
    """The fallback (a mount point, the current folder, no exchange): until the new manifest is
    in, the folder holds no manifest; with a manifest it is the old folder or the new one."""
    report, old, new = kill_at_every_step("render", tmp_path, mode="in-place")
    for k, work, killed in report["runs"]:
        state = {rel: entry for rel, entry in tree(work).items() if not rel.split(os.sep)[0].startswith(".")}
        assert USER_FILES <= set(state), f"step {k}: a user's file went"
        if "manifest.json" in state:
            assert state in (old, new), f"kill before step {k}: manifest.json beside another run's files"
    assert tree(report["runs"][-1][1]) == new


def test_an_existing_folder_is_exchanged_in_one_step_and_the_users_files_stay_the_same_files(tmp_path):
    out = tmp_path / "run"
    ho.write_render(ho.render("plane", **TINY), out)
    (out / "notes.txt").write_text("mine")
    inode = os.stat(out / "notes.txt").st_ino
    calls = []
    real = run_folder.exchange_paths

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    run_folder.exchange_paths = spy
    try:
        ho.write_render(ho.render("sphere", **TINY), out)
    finally:
        run_folder.exchange_paths = real
    assert len(calls) == 1 and os.path.realpath(calls[0][1]) == os.path.realpath(out)
    assert sorted(os.listdir(out)) == ["buffers.exr", "final.png", "manifest.json", "notes.txt"]
    assert os.stat(out / "notes.txt").st_ino == inode and (out / "notes.txt").read_text() == "mine"
    assert os.listdir(tmp_path) == ["run"]


def test_without_an_exchange_the_folder_is_written_in_place(tmp_path, monkeypatch):
    """On a file system without RENAME_EXCHANGE (EINVAL: NFS) the fallback writes the same files."""
    out = tmp_path / "run"
    export(out, "plane", **TINY)
    (out / "notes.txt").write_text("mine")

    def no_exchange(a, b):
        raise OSError(errno.EINVAL, "Invalid argument")

    monkeypatch.setattr(run_folder, "exchange_paths", no_exchange)
    ho.write_render(ho.render("sphere", **TINY), out)
    assert sorted(os.listdir(out)) == ["buffers.exr", "final.png", "manifest.json", "notes.txt"]
    assert os.listdir(tmp_path) == ["run"]


def test_a_new_folder_and_its_parents_appear_only_when_complete(tmp_path, monkeypatch):
    import hybridocc.formats.render as render_format

    def broken(path, image):
        raise ho.InputFileError("disk full")

    monkeypatch.setattr(render_format, "write_png", broken)
    with pytest.raises(ho.InputFileError, match="disk full"):
        ho.write_render(ho.render("plane", **TINY), tmp_path / "a" / "b" / "run")
    assert os.listdir(tmp_path) == []


def test_animate_that_fails_at_a_later_frame_leaves_no_frame_folder(tmp_path, monkeypatch, capsys):
    import hybridocc.cli.animate as animate_cli

    real = animate_cli.iter_render_animation

    def second_frame_fails(*args, **kwargs):
        frames = real(*args, **kwargs)
        yield next(frames)
        raise ho.ParameterError("frame 1: something went wrong")

    old = tmp_path / "old"
    assert main(["animate", "tube", "--frames", "2", *TINY_ARGS, "--out", str(old)]) == 0
    before = tree(old)
    monkeypatch.setattr(animate_cli, "iter_render_animation", second_frame_fails)
    for out in (tmp_path / "new", old):
        status = main(["animate", "tube", "--frames", "2", *TINY_ARGS, "--out", str(out)])
        one_error_line(capsys, status, "went wrong")
    assert not (tmp_path / "new").exists() and tree(old) == before
    assert sorted(os.listdir(tmp_path)) == ["old"]


# --------------------------------------------------------------------------------------------
# Only regular files are written, never through a link
# --------------------------------------------------------------------------------------------


@pytest.fixture
def arrays(tmp_path):
    a = np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8)
    np.save(tmp_path / "a.npy", a)
    np.save(tmp_path / "b.npy", a)
    return str(tmp_path / "a.npy"), str(tmp_path / "b.npy")


def special_targets(tmp_path):
    """A FIFO, a symbolic link to a file, a folder and (as root) a /dev/full-like character
    device, all inside ``tmp_path``: name -> (path, what the message says)."""
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "target.json").write_text("precious")
    os.symlink(tmp_path / "target.json", tmp_path / "link")
    (tmp_path / "folder").mkdir()
    targets = {"fifo": ("is not a regular file (a FIFO)",), "link": ("is a symbolic link",),
               "folder": ("is a directory",)}
    if os.geteuid() == 0:
        os.mknod(tmp_path / "dev", stat.S_IFCHR | 0o600, os.makedev(1, 7))  # /dev/full's numbers, here
        targets["dev"] = ("is not a regular file (a character device)",)
    return targets


def kinds(tmp_path, names):
    return {name: (stat.S_IFMT(os.lstat(tmp_path / name).st_mode), os.lstat(tmp_path / name).st_rdev)
            for name in names}


@pytest.mark.parametrize("option", ["--json", "--diff"])
def test_compare_refuses_to_replace_a_fifo_a_device_a_link_or_a_folder(option, arrays, tmp_path, capsys):
    targets = special_targets(tmp_path)
    before = kinds(tmp_path, targets)
    for name, words in targets.items():
        status = main(["compare", *arrays, option, str(tmp_path / name)])
        one_error_line(capsys, status, option, str(tmp_path / name), *words)
    assert kinds(tmp_path, targets) == before  # every node is what it was
    assert (tmp_path / "target.json").read_text() == "precious" and os.path.islink(tmp_path / "link")
    if os.geteuid() != 0:
        pytest.skip("the character-device case needs root (mknod)")


def test_compare_still_writes_a_new_or_regular_file(arrays, tmp_path, capsys):
    (tmp_path / "old.json").write_text("old")
    for name in ("new.json", "old.json"):
        assert main(["compare", *arrays, "--json", str(tmp_path / name), "--diff", str(tmp_path / "d.png")]) == 0
        assert json.loads((tmp_path / name).read_text())["passed"] is True
    assert stat.S_ISREG(os.lstat(tmp_path / "d.png").st_mode)


def test_the_single_file_writers_refuse_what_is_not_a_regular_file(tmp_path):
    targets = special_targets(tmp_path)
    before = kinds(tmp_path, targets)
    for name, words in targets.items():
        for write in (lambda p: ho.io.write_json(p, {"a": 1}), lambda p: ho.io.write_png(p, np.zeros((2, 2), np.uint8)),
                      lambda p: ho.io.write_exr(p, {"a": np.zeros((2, 2), np.float32)})):
            with pytest.raises(ho.InputFileError) as info:
                write(tmp_path / name)
            assert all(word in str(info.value) for word in words) and "\n" not in str(info.value)
    assert kinds(tmp_path, targets) == before


def test_a_run_folder_whose_outputs_are_links_or_fifos_is_refused_before_rendering(tmp_path, capsys):
    (tmp_path / "precious.png").write_bytes(b"mine")
    for kind in ("export", "truth", "animate"):
        out = tmp_path / f"out_{kind}"
        out.mkdir()
        os.symlink(tmp_path / "precious.png", out / "final.png")
        os.mkfifo(out / "manifest.json")
        argv = {"export": ["export", "sphere", *TINY_ARGS], "animate": ["animate", "tube", "--frames", "1", *TINY_ARGS],
                "truth": ["truth", "sphere", "--level", "lights", "--lights", "4", "--width", "24", "--height", "18",
                          "--quiet"]}[kind]
        status = main([*argv, "--out", str(out)])
        one_error_line(capsys, status, "replaces only regular files")
        assert sorted(os.listdir(out)) == ["final.png", "manifest.json"] and os.path.islink(out / "final.png")
        assert stat.S_ISFIFO(os.lstat(out / "manifest.json").st_mode)
    assert (tmp_path / "precious.png").read_bytes() == b"mine"


def test_write_render_over_a_link_at_an_output_name_changes_nothing(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (tmp_path / "precious.exr").write_bytes(b"mine")
    os.symlink(tmp_path / "precious.exr", out / "buffers.exr")
    with pytest.raises(ho.InputFileError, match="replaces only regular files"):
        ho.write_render(ho.render("plane", **TINY), out)
    assert os.listdir(out) == ["buffers.exr"] and os.path.islink(out / "buffers.exr")
    assert (tmp_path / "precious.exr").read_bytes() == b"mine" and sorted(os.listdir(tmp_path)) == ["precious.exr",
                                                                                                  "run"]


def test_an_out_folder_that_is_a_link_to_a_folder_is_written_through_and_stays_a_link(tmp_path):
    (tmp_path / "real").mkdir()
    os.symlink("real", tmp_path / "out")
    ho.write_render(ho.render("plane", **TINY), tmp_path / "out")
    ho.write_render(ho.render("sphere", **TINY), tmp_path / "out")
    assert os.path.islink(tmp_path / "out") and sorted(os.listdir(tmp_path / "real")) == ["buffers.exr", "final.png",
                                                                                         "manifest.json"]
    assert sorted(os.listdir(tmp_path)) == ["out", "real"]


# --------------------------------------------------------------------------------------------
# --out refused before rendering
# --------------------------------------------------------------------------------------------

COMMANDS = {
    "render": (["render", "sphere", *TINY_ARGS], "hybridocc.cli.render", "render"),
    "export": (["export", "sphere", *TINY_ARGS], "hybridocc.formats.export", "render"),
    "truth": (["truth", "sphere", "--level", "lights", "--lights", "4", "--quiet"], "hybridocc.cli.truth",
              "render_truth"),
    "animate": (["animate", "tube", "--frames", "1", *TINY_ARGS], "hybridocc.cli.animate", "iter_render_animation"),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("case, words", [("dangling", "dangling symbolic link"), ("loop", "symbolic link loop"),
                                         ("empty", "the path is empty"), ("below-dangling", "dangling symbolic link")])
def test_out_a_dangling_link_a_loop_or_empty_is_refused_before_rendering(command, case, words, tmp_path, monkeypatch,
                                                                         capsys):
    import importlib

    argv, module, function = COMMANDS[command]

    def must_not_render(*args, **kwargs):
        raise AssertionError("rendered before refusing --out")

    monkeypatch.setattr(importlib.import_module(module), function, must_not_render)
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    os.symlink("loop", tmp_path / "loop")
    out = {"dangling": tmp_path / "dangling", "loop": tmp_path / "loop", "empty": "",
           "below-dangling": tmp_path / "dangling" / "sub"}[case]
    before = sorted(os.listdir(tmp_path))
    status = main([*argv, "--out", str(out)])
    one_error_line(capsys, status, words)
    assert sorted(os.listdir(tmp_path)) == before and not os.path.lexists(tmp_path / "nowhere")


# --------------------------------------------------------------------------------------------
# Errors while writing: one line, exit 2, nothing half-written
# --------------------------------------------------------------------------------------------

#: runs the command line with a file size limit (SIGXFSZ ignored, so a write past it fails with
#: EFBIG instead of killing the process)
EFBIG = textwrap.dedent(r"""
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    from hybridocc.cli import main
    sys.exit(main(sys.argv[2:]))
""")

EFBIG_COMMANDS = {
    "render": ["render", "sphere", *TINY_ARGS],
    "export": ["export", "sphere", *TINY_ARGS],
    "animate": ["animate", "tube", "--frames", "2", *TINY_ARGS],
    "truth": ["truth", "sphere", "--level", "lights", "--lights", "4", "--width", "24", "--height", "18", "--quiet"],
}


@pytest.mark.parametrize("command", sorted(EFBIG_COMMANDS))
def test_a_file_over_ulimit_f_is_one_line_with_no_new_folder_and_the_old_one_intact(command, tmp_path):
    if command == "truth":
        pytest.importorskip("embreex")
    old = tmp_path / "old"
    assert main([*EFBIG_COMMANDS[command], "--out", str(old)]) == 0
    (old / "notes.txt").write_text("mine")
    before = tree(old)
    for out in (tmp_path / "new", old):
        # 6000 bytes: the 4096-byte probe of --out passes, a 24 x 18 buffers.exr does not
        result = subprocess.run([sys.executable, "-c", EFBIG, "6000", *EFBIG_COMMANDS[command], "--out", str(out)],
                                capture_output=True, text=True, timeout=300, cwd=tmp_path)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1, result.stderr[-2000:]
        assert lines[0].startswith("hybridocc: error: ") and "File too large" in lines[0], lines
        assert ".stage-" not in lines[0] and ".tmp-" not in lines[0], lines  # names the folder, not a temporary
    assert not (tmp_path / "new").exists() and tree(old) == before
    assert sorted(os.listdir(tmp_path)) == ["old"]


def test_compare_json_over_ulimit_f_is_one_line(arrays, tmp_path):
    script = EFBIG.replace("from hybridocc.cli", "import hybridocc.oracle.compare\nfrom hybridocc.cli")
    result = subprocess.run([sys.executable, "-c", script, "100", "compare", *arrays, "--json",
                             str(tmp_path / "r.json")], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and lines[-1].startswith("hybridocc: error: ") and "File too large" in lines[-1]
    assert "Traceback" not in result.stderr and not (tmp_path / "r.json").exists()
    assert not [name for name in os.listdir(tmp_path) if name.startswith(".")]


@pytest.fixture
def small_fs(tmp_path):
    """A 32 KiB tmpfs mounted at tmp_path/small (root only), unmounted afterwards."""
    folder = tmp_path / "small"
    folder.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32k", "tmpfs", str(folder)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode(errors='replace').strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def test_a_full_disk_is_one_line_with_no_new_folder_and_the_old_one_intact(small_fs, capsys):
    """ENOSPC, in a sub-folder (published by an exchange) and in the mount point itself (which
    cannot be renamed: written in place); the old folder there stays as it was."""
    assert main(["render", "plane", *TINY_ARGS, "--out", str(small_fs)]) == 0
    (small_fs / "notes.txt").write_text("mine")
    before = tree(small_fs)
    for out in (small_fs / "new", small_fs):
        status = main(["render", "sphere", "--width", "160", "--height", "120", "--lights", "4", "--quiet",
                       "--out", str(out)])
        one_error_line(capsys, status, "No space left on device", str(out))
    assert tree(small_fs) == before


def test_a_read_only_file_system_is_one_line(small_fs, capsys):
    assert main(["render", "plane", *TINY_ARGS, "--out", str(small_fs / "old")]) == 0
    before = tree(small_fs)
    subprocess.run(["mount", "-o", "remount,ro", str(small_fs)], check=True)
    for argv in (["render", "sphere", *TINY_ARGS], ["export", "sphere", *TINY_ARGS]):
        for out in (small_fs / "new", small_fs / "old"):
            status = main([*argv, "--out", str(out)])
            one_error_line(capsys, status, "Read-only file system", str(out))
    assert tree(small_fs) == before


def test_the_write_probe_cleanup_on_a_read_only_folder_does_not_hide_the_error(tmp_path, monkeypatch, capsys):
    """Where creating the probe fails with EROFS, removing it fails with EROFS too (not ENOENT):
    the message is the first failure's, one line."""
    real_unlink = os.unlink

    def read_only_open(path, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", path)

    def read_only_unlink(path, *args, **kwargs):
        if ".hybridocc-write-check" in os.fspath(path):
            raise OSError(errno.EROFS, "Read-only file system", path)
        return real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(atomic, "open", read_only_open, raising=False)
    monkeypatch.setattr(os, "unlink", read_only_unlink)
    status = main(["render", "sphere", *TINY_ARGS, "--out", str(tmp_path / "run")])
    one_error_line(capsys, status, "cannot write into", "Read-only file system")
    assert os.listdir(tmp_path) == []
