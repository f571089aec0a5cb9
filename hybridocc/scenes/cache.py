"""Built-in scenes built once: in memory for the process, and on disk across processes.

Building ``default`` takes about 0.25 s, after 0.75 s of importing trimesh; a process that finds
its arrays on disk needs neither (a warm ``hybridocc render`` is about a second faster).  The
disk entry's name holds a SHA-256 of everything a built-in scene is made from: the bytes of the
hybridocc sources that build it (``scenes/`` and ``model/``), the trimesh, NumPy and SciPy
versions and the scene's name.  Each entry also stores the scene's :meth:`Scene.digest`, checked
on load, so a damaged entry is rebuilt (and rewritten).  Scenes with textures are not cached.

Where: ``$HYBRIDOCC_CACHE_DIR``; else ``$NUMBA_CACHE_DIR/hybridocc`` (one variable moves, or
empties, both caches); else ``__pycache__`` beside this module, as Numba does; else
``$XDG_CACHE_HOME/hybridocc`` (default ``~/.cache``).  A place that cannot be written only
means no disk cache: nothing is reported and nothing fails.
"""
import hashlib
import os
import tempfile
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from ..errors import HybridoccError
from ..io.atomic import atomic_path
from ..model.scene import Scene

_SOURCES = [Path(__file__).resolve().parent, Path(__file__).resolve().parent.parent / "model"]
_DEPENDENCIES = ("trimesh", "numpy", "scipy")
_FIELDS = ("vertices", "faces", "normals", "albedo")


def cache_dir():
    """The folder of the disk cache (see the module docstring), or None if none is writable."""
    if os.environ.get("HYBRIDOCC_CACHE_DIR"):
        candidates = [Path(os.environ["HYBRIDOCC_CACHE_DIR"])]
    elif os.environ.get("NUMBA_CACHE_DIR"):
        candidates = [Path(os.environ["NUMBA_CACHE_DIR"]) / "hybridocc"]
    else:
        home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        candidates = [Path(__file__).resolve().parent / "__pycache__", home / "hybridocc"]
    for folder in candidates:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                return folder
        except OSError:
            continue
    return None


@lru_cache(maxsize=1)
def _build_key():
    """SHA-256 over the sources that build a scene and the versions of what they call."""
    h = hashlib.sha256()
    for folder in _SOURCES:
        for path in sorted(folder.glob("*.py")):
            h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    for name in _DEPENDENCIES:
        h.update(f"{name}={metadata.version(name)}\0".encode())
    return h.hexdigest()


def entry_path(folder, name):
    """The disk entry of built-in scene ``name`` in ``folder``."""
    return Path(folder) / f"scene-{name}-{hashlib.sha256((_build_key() + name).encode()).hexdigest()[:24]}.npz"


@lru_cache(maxsize=None)
def cached_scene(name, build):
    """The built-in scene ``name``, made by ``build()`` at most once per process and, while its
    sources and dependencies do not change, once per machine.  Scenes are immutable, so every
    caller may share the one object."""
    folder = cache_dir()
    path = None if folder is None else entry_path(folder, name)
    if path is not None and path.is_file():
        scene = _read(path)
        if scene is not None:
            return scene
    scene = build()
    if path is not None and not scene.textures:
        _write(path, scene)
    return scene


def _read(path):
    """The Scene stored at ``path``, or None when the entry is unreadable or its digest is wrong."""
    try:
        with np.load(path, allow_pickle=False) as data:
            scene = Scene(*(data[f] for f in _FIELDS), name=str(data["name"]))
            stored = str(data["digest"])
    except (OSError, ValueError, KeyError, HybridoccError):
        return None
    return scene if scene.digest() == stored else None


def _write(path, scene):
    try:
        with atomic_path(path) as tmp:
            with open(tmp, "xb") as handle:
                np.savez(handle, digest=np.array(scene.digest()), name=np.array(scene.name), **{f: getattr(scene, f) for f in _FIELDS})
    except (OSError, HybridoccError):
        pass  # no disk cache here: the scene was built and is returned all the same
