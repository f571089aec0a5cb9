"""The animation model: an Animation maps frame k to a Scene; objects deformed and moved by affine matrices."""
from dataclasses import dataclass

import numpy as np

from .._validate import check_int, check_optional_real, check_real, check_text
from ..errors import ParameterError, SceneError
from ..model.scene import concatenate_parts, mesh_part, normalize_or_up, vertex_normals
# the rigid transforms live with the primitives they move (one definition); re-exported here
from ..scenes.primitives import apply_affine, compose, rotation_matrix, translation_matrix  # noqa: F401

DEFAULT_FPS = 24.0


MAX_FPS = 1000.0
#: slowest rate: 100 s per frame (a GIF frame lasts at most 655.35 s)
MIN_FPS = 0.01


def check_fps(fps):
    """Frames per second as a float in [MIN_FPS, MAX_FPS]."""
    return check_real("fps", fps, MIN_FPS, MAX_FPS)


def _check_index(k, what="frame index"):
    return check_int(what, k, 0)


def _plural(n, word):
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _union_bounds(boxes):
    boxes = np.asarray(list(boxes), np.float64)
    return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])


def bounds_diagonal(bounds):
    """Length of the diagonal of ``bounds`` (2, 3), a float."""
    d = bounds[1] - bounds[0]
    return float(np.sqrt((d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]))  # RenderSettings.ssao_radius_for's order


class Animation:
    """Base class: a sequence of Scenes of one topology, frame ``k`` at time ``k / fps``.

    Subclasses implement ``_pose(k) -> Scene`` for a validated index; :meth:`frame` is the
    public entry point.

    Parameters
    ----------
    name : str
    fps : float, keyword-only
        Frames per second, in (0, 1000]: the time step of procedural animations and the
        playback rate of the preview.
    frame_count : int or None, keyword-only
        Number of frames, or None for an unbounded (procedural) animation.
    period_s : float or None, keyword-only
        The motion's period in seconds if it loops; ``default_frames`` is then one period.
    """

    #: where the animation comes from, e.g. "builtin:flag" (set by :func:`get_animation`), else None
    source = None

    def __init__(self, name="animation", *, fps=DEFAULT_FPS, frame_count=None, period_s=None):
        self.name = check_text("animation name", name)
        self.fps = check_fps(fps)
        if frame_count is not None:
            frame_count = _check_index(frame_count, "frame_count")
            if frame_count < 1:
                raise ParameterError("an animation needs at least one frame (frame_count >= 1)")
        self.frame_count = frame_count
        self.period_s = check_optional_real("period_s", period_s, 0.0, lo_open=True)

    def __repr__(self):
        count = "unbounded" if self.frame_count is None else _plural(self.frame_count, "frame")
        return f"{type(self).__name__}({self.name!r}, {count}, fps={self.fps:g})"

    def time(self, k):
        """Time of frame ``k`` in seconds, ``k / fps`` (float64)."""
        return _check_index(k) / self.fps

    @property
    def default_frames(self):
        """Frames rendered when none are asked for: every frame, else one period, else None."""
        if self.frame_count is not None:
            return self.frame_count
        if self.period_s is not None:
            return max(1, int(round(self.period_s * self.fps)))
        return None

    def frame_indices(self, frames=None):
        """Validate ``frames`` and return the frame indices as a tuple of ints.

        Parameters
        ----------
        frames : int, sequence of int, or None
            ``N`` means frames 0 .. N-1; a sequence lists distinct indices in render order;
            None means :attr:`default_frames`.

        Raises
        ------
        ParameterError
            A count < 1, an index out of range or repeated, or None for an unbounded
            animation without a period.
        """
        if frames is None:
            frames = self.default_frames
            if frames is None:
                raise ParameterError(f"animation {self.name!r} is unbounded: say how many frames to render")
        if isinstance(frames, (int, np.integer)) and not isinstance(frames, bool):
            if frames < 1:
                raise ParameterError(f"the number of frames must be >= 1, got {frames}")
            indices = tuple(range(int(frames)))
        else:
            try:
                indices = tuple(_check_index(k) for k in frames)
            except TypeError:
                raise ParameterError(f"frames must be a count or a sequence of frame indices, got {frames!r}") from None
            if not indices:
                raise ParameterError("frames is empty: nothing to render")
            if len(set(indices)) != len(indices):
                raise ParameterError(f"frames lists a frame twice: {list(indices)}")
        if self.frame_count is not None and max(indices) >= self.frame_count:
            raise ParameterError(f"animation {self.name!r} has {_plural(self.frame_count, 'frame')} "
                                 f"(0 .. {self.frame_count - 1}), asked for frame {max(indices)}")
        return indices

    def frame(self, k):
        """The Scene of frame ``k`` (evaluated from scratch: nothing is cached between calls).

        Raises
        ------
        ParameterError
            ``k`` is not an integer >= 0, or past the last frame.
        SceneError
            The pose is invalid (non-finite vertices, all triangles degenerate, ...).
        """
        k = _check_index(k)
        if self.frame_count is not None and k >= self.frame_count:
            raise ParameterError(f"animation {self.name!r} has {_plural(self.frame_count, 'frame')}, "
                                 f"asked for frame {k}")
        return self._pose(k)

    def frame_bounds(self, k):
        """(2, 3) float64 bounding box of frame ``k``."""
        return self.frame(k).bounds

    def bounds(self, frames=None):
        """(2, 3) float64: the union of the bounding boxes of ``frames`` (see :meth:`frame_indices`)."""
        return _union_bounds(self.frame_bounds(k) for k in self.frame_indices(frames))

    def _pose(self, k):  # pragma: no cover - abstract
        raise NotImplementedError


def _as_float64_points(values, what):
    arr = np.asarray(values)
    if arr.dtype.kind not in "fiu":
        raise SceneError(f"{what} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.array(arr, np.float64, order="C", copy=True)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise SceneError(f"{what} must be a non-empty (V, 3) array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise SceneError(f"{what} holds NaN or Inf")
    return arr


@dataclass(frozen=True, eq=False)
class AnimatedObject:
    """One object of an :class:`ObjectAnimation`: a rest mesh, deformed and moved per frame.

    At time t the object's world vertices are ``motion(t)`` applied to ``deform(t, vertices)``
    (both optional), in float64, rounded to float32 only in the Scene.

    Parameters
    ----------
    vertices : (V, 3) array_like
        Rest-pose vertices in object space (stored as a read-only float64 copy).
    faces : (F, 3) array_like of int
        Triangles (indices into ``vertices``); open, non-manifold, duplicated and zero-area
        triangles are accepted as they are.
    albedo : (3,) or (V, 3) array_like
        Linear RGB in [0, 1].
    normals : (V, 3) array_like, optional
        Rest normals, used for frames where the shape is not deformed; default: the
        area-weighted vertex normals of the rest pose.
    deform : callable(t: float, vertices: (V, 3) float64) -> (V, 3) or ((V, 3), (V, 3)), optional
        The deformed vertices (object space, same count) -- or (vertices, normals) -- at
        time ``t`` seconds.  It must not modify its input (it gets a fresh copy anyway).
        Without returned normals they are the area-weighted vertex normals of the frame.
    motion : callable(t: float) -> (4, 4) array_like, optional
        Object-to-world affine matrix at time ``t`` (last row 0, 0, 0, 1; invertible).  Normals
        are moved by its inverse transpose.
    name : str
    """

    vertices: np.ndarray
    faces: np.ndarray
    albedo: np.ndarray = (0.8, 0.8, 0.8)
    normals: np.ndarray | None = None
    deform: object = None
    motion: object = None
    name: str = "object"

    def __post_init__(self):
        v = _as_float64_points(self.vertices, f"object {self.name!r}: vertices")
        f = np.asarray(self.faces)
        if f.dtype.kind not in "iu" or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise SceneError(f"object {self.name!r}: faces must be a non-empty (F, 3) integer array, "
                             f"got {f.dtype} {f.shape}")
        if f.min() < 0 or f.max() >= len(v):
            raise SceneError(f"object {self.name!r}: face indices must lie in [0, {len(v) - 1}], "
                             f"found [{f.min()}, {f.max()}]")
        f = np.array(f, np.int64, order="C", copy=True)
        a = np.asarray(self.albedo, np.float64)
        if a.shape == (3,):
            a = np.tile(a, (len(v), 1))
        if a.shape != (len(v), 3) or not np.isfinite(a).all() or (a < 0).any() or (a > 1).any():
            raise SceneError(f"object {self.name!r}: albedo must be (3,) or ({len(v)}, 3) values in [0, 1]")
        a = a.astype(np.float32)
        if self.normals is None:
            n = vertex_normals(v, f)
        else:
            n = normalize_or_up(_as_float64_points(self.normals, f"object {self.name!r}: normals"))
            if n.shape != v.shape:
                raise SceneError(f"object {self.name!r}: normals must have shape {v.shape}, got {n.shape}")
        for label in ("deform", "motion"):
            if getattr(self, label) is not None and not callable(getattr(self, label)):
                raise ParameterError(f"object {self.name!r}: {label} must be callable or None")
        for field, value in (("vertices", v), ("faces", f), ("albedo", a), ("normals", n)):
            value.setflags(write=False)
            object.__setattr__(self, field, value)

    @classmethod
    def from_trimesh(cls, mesh, albedo, *, crease_degrees=None, deform=None, motion=None, name="object"):
        """An object from a mesh: anything with ``vertices`` (V, 3) and ``faces`` (F, 3) -- a
        :class:`hybridocc.scenes.primitives.Mesh` (the built-ins' primitives) or a ``trimesh.Trimesh``.

        ``crease_degrees`` splits vertices at edges sharper than that angle (flat normals for
        boxes and caps), like the built-in scenes' parts; None keeps shared vertices.
        """
        vertices, faces, normals, albedo_v = mesh_part(mesh, albedo, crease_degrees=crease_degrees)
        return cls(vertices, faces, albedo_v, normals, deform, motion, name)

    def pose(self, t):
        """``(vertices, normals)`` at time ``t``: (V, 3) float64 world vertices, (V, 3) float32 normals."""
        v, n = self.vertices, self.normals
        deformed = False
        if self.deform is not None:
            out = self.deform(t, np.array(v))
            normals = None
            if isinstance(out, tuple):
                if len(out) != 2:
                    raise SceneError(f"object {self.name!r}: deform must return vertices or (vertices, normals)")
                out, normals = out
            v = _as_float64_points(out, f"object {self.name!r} at t={t:g} s: deformed vertices")
            if v.shape != self.vertices.shape:
                raise SceneError(f"object {self.name!r} at t={t:g} s: deform changed the vertex array's shape "
                                 f"from {self.vertices.shape} to {v.shape} (the topology must stay the same)")
            if normals is None:
                deformed = True
            else:
                n = _as_float64_points(normals, f"object {self.name!r} at t={t:g} s: deformed normals")
                if n.shape != v.shape:
                    raise SceneError(f"object {self.name!r} at t={t:g} s: normals must have shape {v.shape}")
        if self.motion is not None:
            m = _check_motion(self.motion(t), self.name, t)
            v = apply_affine(m, v)
            if not deformed:
                n = transform_normals(m, n)
        if deformed:
            n = vertex_normals(v, self.faces)
        return v, np.asarray(n, np.float32)


def _check_motion(matrix, name, t):
    m = np.asarray(matrix)
    if m.dtype.kind not in "fiu" or m.shape != (4, 4):
        raise ParameterError(f"object {name!r} at t={t:g} s: motion must return a (4, 4) matrix, got {m.shape}")
    m = np.array(m, np.float64)
    if not np.isfinite(m).all():
        raise ParameterError(f"object {name!r} at t={t:g} s: motion matrix holds NaN or Inf")
    if not (m[3] == (0.0, 0.0, 0.0, 1.0)).all():
        raise ParameterError(f"object {name!r} at t={t:g} s: motion matrix must be affine (last row 0 0 0 1), "
                             f"got {m[3].tolist()}")
    a = m[:3, :3]
    det = float(np.dot(a[0], np.cross(a[1], a[2])))
    if not abs(det) > 1e-12 * max(float(np.abs(a).max()), 1e-300) ** 3:
        raise ParameterError(f"object {name!r} at t={t:g} s: motion matrix is singular (det {det:g})")
    return m


def transform_normals(matrix, normals):
    """Normals (V, 3) float32 moved by the inverse transpose of ``matrix[:3, :3]``, renormalised."""
    a = np.asarray(matrix, np.float64)[:3, :3]
    cof = np.stack([np.cross(a[1], a[2]), np.cross(a[2], a[0]), np.cross(a[0], a[1])])  # det x inverse transpose
    if np.dot(a[0], cof[0]) < 0:
        cof = -cof
    moved = apply_affine(np.vstack([np.hstack([cof, np.zeros((3, 1))]), [0.0, 0.0, 0.0, 1.0]]), normals)
    return normalize_or_up(moved)


class ObjectAnimation(Animation):
    """An animation composed of :class:`AnimatedObject` s, concatenated in order each frame.

    Frame ``k`` evaluates every object at ``t = k / fps`` from its rest pose; objects with
    neither ``deform`` nor ``motion`` are static (their rest arrays are used unchanged).

    Parameters
    ----------
    objects : sequence of AnimatedObject
    name : str, keyword-only
    fps, frame_count, period_s : see :class:`Animation`
    """

    def __init__(self, objects, *, name="animation", fps=DEFAULT_FPS, frame_count=None, period_s=None):
        super().__init__(name, fps=fps, frame_count=frame_count, period_s=period_s)
        objects = tuple(objects)
        if not objects or not all(isinstance(o, AnimatedObject) for o in objects):
            raise ParameterError("ObjectAnimation needs a non-empty sequence of AnimatedObject")
        self.objects = objects

    @property
    def triangle_count(self):
        return sum(len(o.faces) for o in self.objects)

    def _pose(self, k):
        t = k / self.fps
        parts = []
        for obj in self.objects:
            vertices, normals = obj.pose(t)
            parts.append((vertices, obj.faces, normals, obj.albedo))
        try:
            return concatenate_parts(parts, self.name)
        except SceneError as exc:
            raise SceneError(f"frame {k} (t={t:g} s): {exc}") from None
