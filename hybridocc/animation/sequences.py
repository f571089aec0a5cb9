"""Mesh sequences: Scenes or mesh files of one topology played as an animation (glTF must be static)."""
import glob
import json
import os
import re
import struct
from pathlib import Path

import numpy as np

from ..errors import InputFileError, ParameterError, SceneError
from ..model.scene import Scene, load_scene

#: mesh files of a sequence are loaded smooth (their shared vertices kept, whatever the files'
#: normals), so that vertex k is the same point of the surface in every frame
SEQUENCE_CREASE_ANGLE = 180.0
from .model import DEFAULT_FPS, Animation

#: the characters that make a scene argument a glob pattern (shared with animation.builtin)
GLOB_MAGIC = re.compile(r"[*?\[]")


def _natural_key(path):
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(path))]


def _expand(items):
    """Paths from a pattern or a sequence of paths/patterns; patterns sorted naturally."""
    if isinstance(items, (str, os.PathLike)):
        items = [items]
    paths = []
    for item in items:
        if isinstance(item, Scene):
            paths.append(item)
            continue
        text = os.fspath(item)
        if GLOB_MAGIC.search(text):
            matches = sorted((m for m in glob.glob(text) if os.path.isfile(m)), key=_natural_key)
            if not matches:
                raise InputFileError(f"no mesh files match {text!r}")
            paths.extend(Path(m) for m in matches)
        else:
            paths.append(Path(text))
    return paths


def _gltf_header(path):
    """The JSON header of a .gltf/.glb file, or None when it cannot be read (trimesh then reports)."""
    try:
        with open(path, "rb") as handle:
            if path.suffix.lower() == ".glb":
                head = handle.read(20)
                if len(head) < 20 or head[:4] != b"glTF" or head[16:20] != b"JSON":
                    return None
                (length,) = struct.unpack("<I", head[12:16])
                return json.loads(handle.read(length))
            return json.loads(handle.read())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


def check_gltf_static(path):
    """Refuse a glTF whose animation trimesh would silently drop.

    trimesh 5.2 loads a glTF's rest pose only: it ignores ``animations`` (node and weight
    channels) and morph ``targets`` (even the default ``weights``), and exposes neither.  We
    read the JSON header only to say so -- the channels are not parsed.

    Raises
    ------
    InputFileError
        The file has animations or morph targets.
    """
    path = Path(path)
    if path.suffix.lower() not in (".gltf", ".glb"):
        return
    header = _gltf_header(path)
    if not isinstance(header, dict):
        return
    found = []
    if header.get("animations"):
        found.append(f"{len(header['animations'])} animation(s)")
    meshes = header.get("meshes") or []
    if any(p.get("targets") for m in meshes if isinstance(m, dict) for p in (m.get("primitives") or [])
           if isinstance(p, dict)):
        found.append("morph targets")
    if found:
        raise InputFileError(f"{path}: glTF {' and '.join(found)} are not supported (trimesh loads only the rest "
                             "pose); export the animation as one mesh file per frame and pass them as a sequence")


def _check_topology(reference, what, scene):
    ref_name, ref_vertices, ref_faces = reference
    if len(scene.vertices) != ref_vertices or len(scene.faces) != len(ref_faces):
        raise SceneError(f"mesh sequence: {what} has {len(scene.vertices)} vertices and {len(scene.faces)} faces but "
                         f"{ref_name} has {ref_vertices} vertices and {len(ref_faces)} faces; every frame needs "
                         "the same topology")
    differ = np.flatnonzero((scene.faces != ref_faces).any(axis=1))
    if differ.size:
        raise SceneError(f"mesh sequence: {what} has the same vertex and face counts as {ref_name} but different "
                         f"face indices ({differ.size} faces differ, first: face {int(differ[0])}); every frame "
                         "needs the same topology")


class MeshSequence(Animation):
    """An animation that plays Scenes or mesh files of one topology, one per frame.

    Every frame must have the first frame's vertex count, face count and face indices
    (checked at construction, and again when a file is re-read).  Frame ``k`` is exactly
    ``load_scene(file_k, crease_angle=180)`` (its own normals, else smooth ones, and albedo), so it
    renders like the file alone with ``crease_angle=180`` (which its frames' settings record).
    Files are read once here (topology, bounds) and again when their frame is asked for, so
    only one frame's mesh is held at a time.

    Parameters
    ----------
    frames : sequence of Scene or path
    name : str, keyword-only; default: the first file's stem (or "sequence")
    fps : float, keyword-only; only the preview's playback rate and the frames' times

    Raises
    ------
    InputFileError
        A file is missing or unreadable, or is a glTF with animations or morph targets.
    SceneError
        A frame's topology differs from the first frame's.
    """

    def __init__(self, frames, *, name=None, fps=DEFAULT_FPS):
        try:
            items = [i if isinstance(i, Scene) else Path(i) for i in frames]
        except TypeError:
            raise ParameterError("a mesh sequence needs a sequence of Scenes or file paths") from None
        if not items:
            raise ParameterError("a mesh sequence needs at least one frame")
        if name is None:
            first = items[0]
            name = first.name if isinstance(first, Scene) else first.stem or "sequence"
        super().__init__(name, fps=fps, frame_count=len(items))
        self._items = []
        self._bounds = []
        reference = None
        for item in items:
            if not isinstance(item, Scene):
                check_gltf_static(item)
            scene = self._load(item)
            if reference is None:
                reference = (self._describe(item), len(scene.vertices), scene.faces)
            else:
                _check_topology(reference, self._describe(item), scene)
            self._items.append(item)
            self._bounds.append(scene.bounds)
        self._reference = reference
        #: the file of each frame (None for frames given as Scenes)
        self.sources = [None if isinstance(i, Scene) else str(i) for i in self._items]

    @staticmethod
    def _describe(item):
        return f"scene {item.name!r}" if isinstance(item, Scene) else str(item)

    @staticmethod
    def _load(item):
        return item if isinstance(item, Scene) else load_scene(item, crease_angle=SEQUENCE_CREASE_ANGLE)

    def _pose(self, k):
        item = self._items[k]
        scene = self._load(item)
        if not isinstance(item, Scene):  # the file may have changed since it was checked
            _check_topology(self._reference, self._describe(item), scene)
        return scene

    def frame_bounds(self, k):
        return self._bounds[self.frame_indices([k])[0]].copy()


def load_mesh_sequence(files, *, fps=DEFAULT_FPS, name=None):
    """A :class:`MeshSequence` from mesh files of one topology.

    Parameters
    ----------
    files : str, path, or sequence of str/path
        Explicit files in frame order, and/or glob patterns (``"frames/*.obj"``), each
        pattern's matches sorted naturally (``f2`` before ``f10``).  Any format
        :func:`hybridocc.model.scene.load_scene` reads; glTF with animations or morph targets is
        refused (see :func:`check_gltf_static`).
    fps : float, keyword-only
    name : str, keyword-only; default: the first file's stem

    Raises
    ------
    InputFileError, SceneError, ParameterError
    """
    paths = _expand(files)
    if not paths:
        raise ParameterError("no mesh files given")
    return MeshSequence(paths, name=name, fps=fps)
