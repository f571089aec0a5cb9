"""The built-in scene cache gives the very scene the constructor builds, and never a stale or
damaged one (hybridocc/scenes/cache.py)."""
import os
import subprocess
import sys

import numpy as np
import pytest

from hybridocc.scenes import BUILTIN_SCENES, cache


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HYBRIDOCC_CACHE_DIR", str(tmp_path))
    cache.cached_scene.cache_clear()
    yield tmp_path
    cache.cached_scene.cache_clear()


@pytest.fixture
def reads(monkeypatch):
    """What each disk read returned (a Scene, or None for an entry that had to be rebuilt)."""
    seen, real = [], cache._read
    monkeypatch.setattr(cache, "_read", lambda path: seen.append(real(path)) or seen[-1])
    return seen


def _same(a, b):
    return a.name == b.name and all(np.array_equal(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype == getattr(b, f).dtype
                                    for f in ("vertices", "faces", "normals", "albedo"))


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENES))
def test_a_scene_read_back_from_disk_is_the_one_built(fresh_cache, reads, name):
    built = BUILTIN_SCENES[name]()
    first = cache.cached_scene(name, BUILTIN_SCENES[name])  # builds, writes the entry
    assert cache.entry_path(fresh_cache, name, BUILTIN_SCENES[name]).is_file() and _same(first, built)
    assert cache.cached_scene(name, BUILTIN_SCENES[name]) is first  # the process keeps one object
    cache.cached_scene.cache_clear()
    read = cache.cached_scene(name, BUILTIN_SCENES[name])
    assert reads and reads[-1] is read  # from the disk entry, not built again
    assert _same(read, built) and read.digest() == built.digest()


def test_a_damaged_entry_is_rebuilt_and_rewritten(fresh_cache, reads):
    name = "plane"
    cache.cached_scene(name, BUILTIN_SCENES[name])
    path = cache.entry_path(fresh_cache, name, BUILTIN_SCENES[name])
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["vertices"] = arrays["vertices"] + np.float32(0.5)  # valid arrays, wrong digest
    np.savez(path, **arrays)
    cache.cached_scene.cache_clear()
    scene = cache.cached_scene(name, BUILTIN_SCENES[name])
    assert _same(scene, BUILTIN_SCENES[name]())
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # flipped bits inside an array: the zip's CRC check fails
    path.write_bytes(bytes(data))
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, BUILTIN_SCENES[name]), BUILTIN_SCENES[name]())
    path.write_bytes(path.read_bytes()[:100])  # truncated
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, BUILTIN_SCENES[name]), BUILTIN_SCENES[name]())
    path.write_bytes(b"not an npz")
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, BUILTIN_SCENES[name]), BUILTIN_SCENES[name]())
    assert reads[-1] is None  # the last damaged entry was not taken
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, BUILTIN_SCENES[name]), BUILTIN_SCENES[name]())
    assert reads[-1] is not None  # rewritten by the rebuild, read back whole
    assert [r is None for r in reads] == [True, True, True, True, False]  # digest, CRC, truncation, not a zip


def test_a_builder_outside_the_keyed_sources_is_never_kept_on_disk(fresh_cache):
    def replaced():  # e.g. a test's or a plugin's stand-in under a built-in name
        return BUILTIN_SCENES["plane"]()

    cache.cached_scene("plane", replaced)
    assert not list(fresh_cache.iterdir())


def test_the_key_follows_the_sources(fresh_cache, monkeypatch):
    before = cache.entry_path(fresh_cache, "default", BUILTIN_SCENES["default"])
    cache._build_key.cache_clear()
    monkeypatch.setattr(cache, "_DEPENDENCIES", cache._DEPENDENCIES + ("pytest",))  # another version enters the key
    try:
        assert cache.entry_path(fresh_cache, "default", BUILTIN_SCENES["default"]) != before
    finally:
        cache._build_key.cache_clear()


def test_an_unwritable_place_means_no_disk_cache_and_no_error(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder would go")
    monkeypatch.setenv("HYBRIDOCC_CACHE_DIR", str(blocked / "sub"))
    assert cache.cache_dir() is None
    cache.cached_scene.cache_clear()
    try:
        assert _same(cache.cached_scene("plane", BUILTIN_SCENES["plane"]), BUILTIN_SCENES["plane"]())
    finally:
        cache.cached_scene.cache_clear()


def test_a_render_of_a_cached_built_in_scene_imports_no_trimesh_and_no_sparse_scipy(tmp_path):
    """(Numba itself imports scipy.linalg for BLAS; scipy.sparse and scipy.ndimage stay out.)
    Building a built-in scene needs no trimesh either (its own primitives), but the crease
    splits of ``fins``' boxes need scipy.sparse: the first process shows it built the scene."""
    env = dict(os.environ, HYBRIDOCC_CACHE_DIR=str(tmp_path))
    code = ("import sys, hybridocc as ho\nho.render('fins', lights=2, shadow_resolution=16, width=16, height=12)\n"
            "print(sorted(m for m in ('trimesh', 'scipy.sparse', 'scipy.ndimage') if m in sys.modules))")
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert first.stdout.strip().splitlines()[-1] == "['scipy.sparse']"  # built here (the premise), without trimesh
    second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert second.stdout.strip().splitlines()[-1] == "[]"
