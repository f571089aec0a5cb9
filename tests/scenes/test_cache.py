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


def _same(a, b):
    return a.name == b.name and all(np.array_equal(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype == getattr(b, f).dtype
                                    for f in ("vertices", "faces", "normals", "albedo"))


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENES))
def test_a_scene_read_back_from_disk_is_the_one_built(fresh_cache, name):
    built = BUILTIN_SCENES[name]()
    first = cache.cached_scene(name, BUILTIN_SCENES[name])  # builds, writes the entry
    assert cache.entry_path(fresh_cache, name).is_file() and _same(first, built)
    assert cache.cached_scene(name, BUILTIN_SCENES[name]) is first  # the process keeps one object
    cache.cached_scene.cache_clear()
    read = cache.cached_scene(name, lambda: pytest.fail("built again instead of read"))
    assert _same(read, built) and read.digest() == built.digest()


def test_a_damaged_entry_is_rebuilt_and_rewritten(fresh_cache):
    name = "plane"
    cache.cached_scene(name, BUILTIN_SCENES[name])
    path = cache.entry_path(fresh_cache, name)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["vertices"] = arrays["vertices"] + np.float32(0.5)  # valid arrays, wrong digest
    np.savez(path, **arrays)
    cache.cached_scene.cache_clear()
    scene = cache.cached_scene(name, BUILTIN_SCENES[name])
    assert _same(scene, BUILTIN_SCENES[name]())
    path.write_bytes(b"not an npz")
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, BUILTIN_SCENES[name]), BUILTIN_SCENES[name]())
    cache.cached_scene.cache_clear()
    assert _same(cache.cached_scene(name, lambda: pytest.fail("not rewritten")), BUILTIN_SCENES[name]())


def test_the_key_follows_the_sources(fresh_cache, monkeypatch):
    before = cache.entry_path(fresh_cache, "default")
    cache._build_key.cache_clear()
    monkeypatch.setattr(cache, "_DEPENDENCIES", cache._DEPENDENCIES + ("pytest",))  # another version enters the key
    try:
        assert cache.entry_path(fresh_cache, "default") != before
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
    """(Numba itself imports scipy.linalg for BLAS; scipy.sparse and scipy.ndimage stay out.)"""
    env = dict(os.environ, HYBRIDOCC_CACHE_DIR=str(tmp_path))
    code = ("import sys, hybridocc as ho\nho.render('plane', lights=2, shadow_resolution=16, width=16, height=12)\n"
            "print(sorted(m for m in ('trimesh', 'scipy.sparse', 'scipy.ndimage') if m in sys.modules))")
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert "trimesh" in first.stdout  # the first process builds the scene (the premise)
    second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert second.stdout.strip().splitlines()[-1] == "[]"
