"""Temporaries: a dead writer's partial file is removed on the next write, names never double."""
import os
import subprocess
import sys

import numpy as np

from hybridocc.io import atomic_output_dir, remove_stale_temporaries, write_exr
from hybridocc.io.atomic import _TEMP


def dead_pid():
    """The id of a process that has exited (reaped), so it no longer exists."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_dead_writers_temporary_goes_a_live_ones_stays(tmp_path):
    dead = tmp_path / f".buffers.exr.tmp-{dead_pid()}-0123456789ab"
    live = tmp_path / f".buffers.exr.tmp-{os.getpid()}-0123456789ab"
    other = tmp_path / ".buffers.exr.tmp-notapid-0123456789ab"
    for p in (dead, live, other):
        p.write_bytes(b"partial")
    with atomic_output_dir(tmp_path) as staging:
        write_exr(staging.path("buffers.exr"), {"a": np.zeros((2, 2), np.float32)})
    assert not dead.exists() and live.exists() and other.exists()
    assert (tmp_path / "buffers.exr").is_file()


def test_a_writer_killed_mid_write_leaves_a_temporary_that_the_next_write_removes(tmp_path):
    script = ("import os, numpy as np; from hybridocc.io import atomic_output_dir, write_exr\n"
              "with atomic_output_dir(%r) as s:\n"
              "    write_exr(s.path('buffers.exr'), {'a': np.zeros((4, 4), np.float32)})\n"
              "    open(s.path('final.png'), 'wb').write(b'x' * 100000)\n"
              "    os.kill(os.getpid(), 9)\n") % str(tmp_path)
    subprocess.run([sys.executable, "-c", script])
    left = [n for n in os.listdir(tmp_path) if _TEMP.fullmatch(n)]
    assert len(left) == 2, os.listdir(tmp_path)
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted(left)
    assert os.listdir(tmp_path) == []


def test_temporary_names_are_not_doubled(tmp_path, monkeypatch):
    seen = []
    real_replace = os.replace

    def spy(src, dst):
        seen.append(os.path.basename(src))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    with atomic_output_dir(tmp_path) as staging:
        write_exr(staging.path("buffers.exr"), {"a": np.zeros((2, 2), np.float32)})
    assert seen and all(name.count(".tmp-") == 1 and name.startswith(".buffers.exr.tmp-") for name in seen), seen


def test_an_exclusive_write_keeps_the_file_already_there(tmp_path):
    from hybridocc.io.atomic import write_bytes_atomic

    path = tmp_path / "marker"
    assert write_bytes_atomic(path, b"first", exclusive=True) is True
    assert write_bytes_atomic(path, b"second", exclusive=True) is False
    assert path.read_bytes() == b"first"
    assert write_bytes_atomic(path, b"third") is True  # not exclusive: replaced
    assert path.read_bytes() == b"third"
    assert sorted(os.listdir(tmp_path)) == ["marker"]  # no temporary left by either outcome


def test_without_hard_links_an_exclusive_write_falls_back_to_a_rename(tmp_path, monkeypatch):
    import errno

    from hybridocc.io.atomic import write_bytes_atomic

    def no_links(src, dst):
        raise OSError(errno.EPERM, "hard links not supported")

    monkeypatch.setattr(os, "link", no_links)
    path = tmp_path / "marker"
    assert write_bytes_atomic(path, b"data", exclusive=True) is True
    assert path.read_bytes() == b"data"
    assert write_bytes_atomic(path, b"other", exclusive=True) is False  # still never over a file there
    assert path.read_bytes() == b"data"
    assert sorted(os.listdir(tmp_path)) == ["marker"]


def test_a_dead_writers_staging_folder_goes_a_live_ones_and_another_machines_stay(tmp_path):
    """Staging folders of atomic_run_dir: removed when their process died on this machine; a
    live process's, and any of another machine (its process ids mean nothing here), are kept."""
    from hybridocc.io.atomic import _HOST
    from hybridocc.io.run_folder import atomic_run_dir

    dead = tmp_path / f".run.stage-{_HOST}-{dead_pid()}-0123456789ab"
    live = tmp_path / f".run.stage-{_HOST}-{os.getpid()}-0123456789ab"
    other = tmp_path / f".run.stage-{'0' * 8 if _HOST != '0' * 8 else '1' * 8}-{dead_pid()}-0123456789ab"
    for folder in (dead, live, other):
        (folder / "sub").mkdir(parents=True)
        (folder / "sub" / "buffers.exr").write_bytes(b"partial")
    with atomic_run_dir(tmp_path / "run") as staging:
        write_exr(staging.path("buffers.exr"), {"a": np.zeros((2, 2), np.float32)})
    assert not dead.exists() and live.exists() and other.exists()
    assert os.listdir(tmp_path / "run") == ["buffers.exr"]


def test_a_run_folder_killed_before_publishing_leaves_only_a_staging_folder_the_next_write_removes(tmp_path):
    script = ("import os, numpy as np\n"
              "from hybridocc.io import write_exr\n"
              "from hybridocc.io.run_folder import atomic_run_dir\n"
              "with atomic_run_dir(%r) as s:\n"
              "    write_exr(s.path('buffers.exr'), {'a': np.zeros((4, 4), np.float32)})\n"
              "    os.kill(os.getpid(), 9)\n") % str(tmp_path / "run")
    subprocess.run([sys.executable, "-c", script])
    left = os.listdir(tmp_path)
    assert len(left) == 1 and left[0].startswith(".run.stage-"), left  # no `run` folder, empty or not
    assert remove_stale_temporaries(tmp_path) == left and os.listdir(tmp_path) == []
