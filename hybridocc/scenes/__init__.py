"""The one registry of built-in scenes: ``default``, ``sphere``, ``plane`` and the study scene ``fins``.

A new built-in scene is a constructor returning a :class:`~hybridocc.model.scene.Scene`, added
to :data:`BUILTIN_SCENES` here (docs/architecture.md).
"""
import os

from ..errors import InputFileError
from ..model.scene import DEFAULT_CREASE_ANGLE, Scene, load_scene
from .builtin import default_scene, plane_scene, sphere_scene
from .cache import cached_scene
from .study import STUDY_SCENES, fins_scene

__all__ = ["BUILTIN_SCENES", "default_scene", "sphere_scene", "plane_scene", "fins_scene", "get_scene"]

BUILTIN_SCENES = {"default": default_scene, "sphere": sphere_scene, "plane": plane_scene, **STUDY_SCENES}


def get_scene(name_or_path, *, crease_angle=DEFAULT_CREASE_ANGLE, allow_outside_assets=False):
    """A Scene as given, a built-in scene by name (``default``, ``sphere``, ``plane``, ``fins``;
    built once per process and kept on disk, :mod:`hybridocc.scenes.cache`), else a mesh file
    path to load with :func:`~hybridocc.model.scene.load_scene` (with ``crease_angle``, which only
    mesh files without normals use, and ``allow_outside_assets``).  A name that is neither is an
    InputFileError listing the built-in names (``bunny`` may be a misspelt one)."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    key = str(name_or_path)
    if key in BUILTIN_SCENES:
        return cached_scene(key, BUILTIN_SCENES[key])
    if not os.path.lexists(key):
        raise InputFileError(f"scene file not found: {key} (and it is not a built-in scene: "
                             f"{', '.join(BUILTIN_SCENES)})")
    return load_scene(key, crease_angle=crease_angle, allow_outside_assets=allow_outside_assets)
