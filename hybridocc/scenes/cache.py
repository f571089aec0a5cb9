"""Built-in scenes built once: in memory for the process, and on disk across processes.

Building ``default`` takes about 0.2 s, after about 0.4 s of importing SciPy's sparse graphs
(for the crease splits); a process that finds its arrays on disk needs neither.  The scenes
are made by hybridocc's own primitives (:mod:`~hybridocc.scenes.primitives`): building one
imports no trimesh.  The disk entry's name holds a SHA-256 of everything a built-in scene is
made from: the bytes of the hybridocc sources that build it (``scenes/``, ``model/`` and
``_setup_math.py``), the NumPy and SciPy versions, the scene's name and its builder's qualified
name; only builders defined in those folders are kept on disk (another one's edits would not
change the key).  Each entry also stores the scene's :meth:`Scene.digest`, checked on load, so
a damaged entry is rebuilt (and rewritten).  Scenes with textures are not kept on disk.

Where: ``$HYBRIDOCC_CACHE_DIR``; else ``$NUMBA_CACHE_DIR/hybridocc`` (one variable moves, or
empties, both caches); else ``__pycache__`` beside this module, as Numba does; else
``$XDG_CACHE_HOME/hybridocc`` (default ``~/.cache``).  A place that cannot be written only
means no disk cache: nothing is reported and nothing fails.
"""
import hashlib
import inspect
import os
import tempfile
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..model.scene import Scene

_SOURCES = [Path(__file__).resolve().parent, Path(__file__).resolve().parent.parent / "model"]
#: single modules outside those folders that define a scene's bits (the primitives' sin/cos)
_SOURCE_FILES = [Path(__file__).resolve().parent.parent / "_setup_math.py"]
_DEPENDENCIES = ("numpy", "scipy")
_FIELDS = ("vertices", "faces", "normals", "albedo")


def cache_dir():
    """The folder of the disk cache (see the module docstring), or None if none is writable."""
    if os.environ.get("HYBRIDOCC_CACHE_DIR"):
        candidates = [lambda: Path(os.environ["HYBRIDOCC_CACHE_DIR"])]
    elif os.environ.get("NUMBA_CACHE_DIR"):
        candidates = [lambda: Path(os.environ["NUMBA_CACHE_DIR"]) / "hybridocc"]
    else:  # the home folder only when needed: Path.home() raises where HOME is unset and unknown
        candidates = [lambda: Path(__file__).resolve().parent / "__pycache__",
                      lambda: Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "hybridocc"]
    for candidate in candidates:
        try:
            folder = candidate()
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                return folder
        except (OSError, RuntimeError):
            continue
    return None


@lru_cache(maxsize=1)
def _build_key():
    """SHA-256 over the sources that build a scene and the versions of what they call."""
    h = hashlib.sha256()
    sources = sorted(path for folder in _SOURCES for path in folder.rglob("*.py"))
    if not sources:  # an install without sources: nothing to key on, so no disk cache
        raise LookupError("no hybridocc sources to key the scene cache on")
    for path in sources + [path for path in _SOURCE_FILES if path.is_file()]:
        h.update(str(path.relative_to(_SOURCES[0].parent)).encode() + b"\0" + path.read_bytes() + b"\0")
    for name in _DEPENDENCIES:
        h.update(f"{name}={metadata.version(name)}\0".encode())
    return h.hexdigest()


def entry_path(folder, name, build):
    """The disk entry of built-in scene ``name`` made by the function ``build`` in ``folder``."""
    label = f"{name}\0{build.__module__}.{build.__qualname__}\0{_build_key()}"
    return Path(folder) / f"scene-{name}-{hashlib.sha256(label.encode()).hexdigest()[:24]}.npz"


def _disk_entry(name, build):
    """Where ``build``'s scene is kept, or None: no writable place, no sources to key on, or a
    builder whose source lies outside the keyed folders (its edits would not change the key)."""
    try:
        source = Path(inspect.getsourcefile(build)).resolve()
        if not any(folder in source.parents for folder in _SOURCES):
            return None
        folder = cache_dir()
        return None if folder is None else entry_path(folder, name, build)
    except Exception:  # noqa: BLE001 - whatever stops the cache only means building the scene
        return None


@lru_cache(maxsize=None)
def cached_scene(name, build):
    """The built-in scene ``name``, made by ``build()`` at most once per process and, while its
    sources and dependencies do not change, once per machine.  Scenes are immutable, so every
    caller may share the one object."""
    path = _disk_entry(name, build)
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
    except Exception:  # noqa: BLE001 - a damaged entry (bad zip, CRC, truncation, ...) is rebuilt
        return None
    return scene if scene.digest() == stored else None


def _write(path, scene):
    try:
        with atomic_path(path) as tmp:
            with open(tmp, "xb") as handle:
                np.savez(handle, digest=np.array(scene.digest()), name=np.array(scene.name), **{f: getattr(scene, f) for f in _FIELDS})
    except Exception:  # noqa: BLE001 - no disk cache here: the scene was built and is returned all the same
        pass
