"""Cameras users choose: a look-at text, a JSON file, or the camera node of a glTF file.

A :class:`CameraSpec` is a camera without (some of) what depends on the scene: near and far
planes, and the image size.  :meth:`CameraSpec.resolve` completes it for a scene box and an
image size and builds the :class:`~hybridocc.model.camera.Camera` through
:meth:`Camera.from_dict` (so every check is the camera's own).

Rules (docs/spec.md, "Chosen cameras"):

* text ``ex,ey,ez:tx,ty,tz[:fov_y]``: eye, target, vertical field of view in degrees (default
  40), up +Y;
* a JSON file: an object with ``eye``, ``target`` and optionally ``up`` (default [0, 1, 0]),
  ``fov_y`` (or ``fov``; degrees, default 40), ``near``, ``far``, ``width``, ``height``;
  unknown keys are an error;
* ``gltf``: the first camera node of the scene's glTF file (trimesh's ``Scene.camera``,
  ``camera_transform``): eye = the node's world origin, looking down its -Z, up its +Y,
  ``fov_y`` = the camera's ``yfov``; its ``znear`` / ``zfar`` are not used;
* near and far, when not given: the eight corners of the scene box are projected on the view
  axis (depths d); ``far = 1.02 max d``, ``near = max(0.98 min d, 1e-4 far)``; a box wholly
  behind the eye (``max d <= 0``) is an error;
* the image size is the render's width and height; a spec that names a size must name the same
  one (else :class:`~hybridocc.errors.ParameterError`).
"""
import json
import os
import struct
from dataclasses import dataclass

import numpy as np

from .._validate import check_vector
from ..io import check_input_file
from ..errors import InputFileError, ParameterError, SceneError
from .camera import Camera, look_at

__all__ = ["CameraSpec", "parse_camera", "gltf_camera_spec"]

_JSON_KEYS = {"eye", "target", "up", "fov_y", "fov", "near", "far", "width", "height"}


@dataclass(frozen=True)
class CameraSpec:
    """A look-at camera whose near/far planes and image size may be left to :meth:`resolve`;
    ``gltf=True`` means "the glTF file's camera" (eye and target are then read at resolve)."""

    eye: tuple | None = None
    target: tuple | None = None
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    near: float | None = None
    far: float | None = None
    width: int | None = None
    height: int | None = None
    gltf: bool = False

    def __post_init__(self):
        if self.gltf:
            return
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, check_vector(f"camera {name}", getattr(self, name)))
        look_at(self.eye, self.target, self.up)  # eye == target, up parallel to the view: refused now
        Camera(self.eye, self.target, self.up, self.fov_y)  # the field of view, likewise

    def resolve(self, bounds, width, height, *, source=None):
        """The :class:`Camera` for a scene box ``bounds`` (2, 3) at ``width`` x ``height``;
        ``source`` is the scene's file (needed for ``gltf``)."""
        spec = gltf_camera_spec(source) if self.gltf else self
        for name, value in (("width", width), ("height", height)):
            given = getattr(spec, name)
            if given is not None and given != value:
                raise ParameterError(f"the camera's {name} is {given} but the image's is {value}; "
                                     f"give the same --width/--height (or leave {name} out of the camera)")
        near, far = spec.near, spec.far
        if near is None or far is None:
            auto_near, auto_far = _planes(bounds, spec.eye, spec.target)
            near = auto_near if near is None else near
            far = auto_far if far is None else far
        entry = {"eye": list(spec.eye), "target": list(spec.target), "up": list(spec.up), "fov_y": spec.fov_y,
                 "near": near, "far": far, "width": width, "height": height}
        return Camera.from_dict(entry)


def _planes(bounds, eye, target):
    """(near, far) hugging the box ``bounds`` along the view axis (module docstring)."""
    bounds = np.asarray(bounds, np.float64)
    eye = np.asarray(eye, np.float64)
    forward = -look_at(eye, target)[2, :3]
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    rel = corners - eye
    depth = (rel[:, 0] * forward[0] + rel[:, 1] * forward[1]) + rel[:, 2] * forward[2]
    if depth.max() <= 0.0:
        raise ParameterError("the scene lies wholly behind the camera (it looks away from every corner of the "
                             "scene's box)")
    far = 1.02 * float(depth.max())
    return max(0.98 * float(depth.min()), 1e-4 * far), far


def _floats(text, what, n):
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != n:
        raise ParameterError(f"camera {what} must be {n} comma-separated numbers, got {text!r}")
    return values[0] if n == 1 else values


def parse_camera(text):
    """A :class:`CameraSpec` from ``--camera`` text: ``gltf``, a JSON file, or
    ``ex,ey,ez:tx,ty,tz[:fov_y]`` (module docstring)."""
    if not isinstance(text, str) or not text:
        raise ParameterError(f"camera must be 'gltf', a JSON file or eye:target[:fov], got {text!r}")
    if text == "gltf":
        return CameraSpec(gltf=True)
    if os.path.exists(text) or text.endswith(".json"):  # a path, whatever it names (a FIFO is refused)
        return _camera_file(text)
    fields = text.split(":")
    if len(fields) not in (2, 3):
        raise ParameterError(f"camera must be ex,ey,ez:tx,ty,tz[:fov_y] (or 'gltf' or a JSON file), got {text!r}")
    eye, target = _floats(fields[0], "eye", 3), _floats(fields[1], "target", 3)
    return CameraSpec(eye, target, fov_y=_floats(fields[2], "fov_y", 1) if len(fields) == 3 else 40.0)


def _camera_file(path):
    if not os.path.exists(path):
        raise InputFileError(f"camera file not found: {path!r}")
    check_input_file(path, "camera file")  # a FIFO would block open() forever, a device read forever
    try:
        with open(path, encoding="utf-8") as f:
            entry = json.load(f)
    except FileNotFoundError:
        raise InputFileError(f"camera file not found: {path!r}") from None
    except (OSError, ValueError) as exc:
        raise InputFileError(f"camera file {path!r} is not readable JSON: {exc}") from None
    if not isinstance(entry, dict):
        raise InputFileError(f"camera file {path!r} must hold a JSON object")
    unknown = sorted(set(entry) - _JSON_KEYS)
    if unknown:
        raise ParameterError(f"camera file {path!r}: unknown key(s) {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(_JSON_KEYS))}")
    if "eye" not in entry or "target" not in entry:
        raise ParameterError(f"camera file {path!r} needs 'eye' and 'target'")
    if "fov" in entry and "fov_y" in entry:
        raise ParameterError(f"camera file {path!r}: give 'fov_y' or 'fov', not both")
    return CameraSpec(entry["eye"], entry["target"], entry.get("up", (0.0, 1.0, 0.0)),
                      entry.get("fov_y", entry.get("fov", 40.0)), entry.get("near"), entry.get("far"),
                      entry.get("width"), entry.get("height"))


def gltf_camera_spec(path):
    """The :class:`CameraSpec` of the first camera node of a glTF / GLB file (module docstring)."""
    if path is None or not str(path).lower().endswith((".gltf", ".glb")):
        raise ParameterError(f"--camera gltf needs a glTF / GLB scene file, got {path!r}")
    try:
        import trimesh  # lazy: a built-in scene from the scene cache needs no trimesh (docs/architecture.md)

        scene = trimesh.load(os.fspath(path), force="scene")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for a bad file
        raise SceneError(f"cannot read {path!r}: {exc}") from None
    if not scene.has_camera:
        kinds = _gltf_node_camera_types(path)  # what trimesh passed over, if anything
        if "orthographic" in kinds:
            raise ParameterError(f"{path!r}: its camera node holds an orthographic camera; orthographic cameras are "
                                 "not supported (--camera gltf reads a perspective camera): give the view as "
                                 "--camera text or a JSON file")
        if kinds:
            raise ParameterError(f"{path!r}: its camera node's camera is not a perspective camera with 'yfov', "
                                 "'znear' and 'aspectRatio' (what --camera gltf reads)")
        raise ParameterError(f"{path!r} has no camera node (--camera gltf)")
    transform = np.asarray(scene.camera_transform, np.float64)
    eye = transform[:3, 3]
    forward, up = -transform[:3, 2], transform[:3, 1]
    return CameraSpec(tuple(float(x) for x in eye), tuple(float(x) for x in eye + forward),
                      tuple(float(x) for x in up), float(scene.camera.fov[1]))


def _gltf_json(path):
    """The JSON object of a .gltf file or of a GLB's first (JSON) chunk; None when it cannot be
    read (the mesh loader has already read the file and said what it found)."""
    try:
        with open(os.fspath(path), "rb") as f:
            data = f.read()
        if data[:4] == b"glTF":  # GLB: 12-byte header, then chunk 0 = (length, b"JSON", bytes)
            length, kind = struct.unpack_from("<II", data, 12)
            if kind != 0x4E4F534A:
                return None
            data = data[20:20 + length]
        tree = json.loads(data)
    except (OSError, ValueError, struct.error):
        return None
    return tree if isinstance(tree, dict) else None


def _gltf_node_camera_types(path):
    """The ``type`` of each camera a node of the glTF file refers to (e.g. ``{"orthographic"}``);
    empty when no node refers to a camera.  trimesh reads perspective cameras only and passes
    over the others without a word, so this says why it found none."""
    tree = _gltf_json(path)
    if tree is None:
        return set()
    nodes, cameras = tree.get("nodes"), tree.get("cameras")
    if not isinstance(nodes, list) or not isinstance(cameras, list):
        return set()
    kinds = set()
    for node in nodes:
        index = node.get("camera") if isinstance(node, dict) else None
        if isinstance(index, int) and not isinstance(index, bool) and 0 <= index < len(cameras):
            camera = cameras[index]
            kinds.add(str(camera.get("type")) if isinstance(camera, dict) else "invalid")
        elif index is not None:
            kinds.add("invalid")
    return kinds
