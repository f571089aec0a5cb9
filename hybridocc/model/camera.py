"""Perspective camera: look-at frame, vertical field of view, near/far, image size.

Conventions (docs/spec.md, "Coordinate systems"):

* world: right-handed, +Y up;
* view: camera at the origin looking down -Z, +X right, +Y up;
* clip = P @ view, with the Direct3D/Vulkan depth range: NDC z in [0, 1], 0 at the near plane;
* window: x_win = (x_ndc + 1) / 2 * width, y_win = (1 - y_ndc) / 2 * height, so the origin is
  the top-left corner of the image and rows go down; pixel (row, col) has its centre at
  (col + 0.5, row + 0.5).

The projection matrix (a = width / height, t = tan(fov_y / 2), n = near, f = far)::

    [ 1/(a t)   0        0            0       ]
    [ 0         1/t      0            0       ]
    [ 0         0        f/(n-f)      n f/(n-f)]
    [ 0         0       -1            0       ]

so z_ndc = f (d - n) / (d (f - n)) for view depth d = -z_view, and d = n f / (f - z_ndc (f - n)).
All matrices are float64.

Bounds (docs/errors.md, "Cameras"), so that no buffer holds an inf and the depth buffer can
tell the scene from the far plane:

* ``far / near <= 2^24`` (:data:`MAX_FAR_NEAR_RATIO`): ``1 - z_ndc = n (f - d) / (d (f - n))``,
  about ``n / d`` for d well short of f, and a float32 depth rounds to the far plane's 1.0 once
  that is below half an ulp, 2^-25, i.e. beyond about 2^25 near; with the ratio bound every
  point nearer than f / 2 stays distinguishable (``1 - z >= 2^-24``).  A near plane of 1e-300
  before a far of 100 made every pixel background;
* ``1e-30 <= near`` and ``far <= 1e30`` (:data:`MIN_NEAR`, :data:`MAX_FAR`): ``n f`` (in the
  projection and in every depth linearisation) stays a normal float64, and a far-plane point,
  at most ``1.88e6 far`` from the axis (``a tan(fov_y / 2)`` for a 16384 x 1 image at fov_y
  179), plus the eye, fits float32 (3.4e38) in the ``position`` layer, which background pixels
  fill with far-plane points (a far of 1e308 wrote inf there);
* eye and target coordinates ``|x| <= 1e28`` (:data:`MAX_CAMERA_COORDINATE`), ten orders above
  a scene's own bound (:data:`hybridocc.model.scene.MAX_COORDINATE`, 1e18): their distance and
  its square stay finite, and planes fitted to the scene stay below ``MAX_FAR``;
* ``fov_y >= 1e-6`` degrees (:data:`MIN_FOV_Y`): ``1 / tan(fov_y / 2)`` overflows float64 near
  1e-305 degrees, and below 1e-6 degrees the whole image spans less than a float32 step of a
  vertex as far from the origin as from the camera.
"""
from dataclasses import dataclass

import numpy as np

from .. import _setup_math as smath
from .._validate import check_image_size, check_real, check_vector
from ..errors import ParameterError

#: largest ``far / near``: float32 depth resolves points up to about 2^25 near (module docstring)
MAX_FAR_NEAR_RATIO = 2.0 ** 24
#: smallest near plane distance (``near far`` stays a normal float64)
MIN_NEAR = 1e-30
#: largest far plane distance (far-plane points of the ``position`` layer fit float32)
MAX_FAR = 1e30
#: largest |coordinate| of a camera's eye and target
MAX_CAMERA_COORDINATE = 1e28
#: smallest vertical field of view in degrees
MIN_FOV_Y = 1e-6


def _length(v):
    """Euclidean length of a 3-vector, summed left to right (no BLAS, whose order varies)."""
    return float(np.sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]))


def matmul(a, b):
    """``a @ b`` for small float64 matrices, summed over k left to right.

    BLAS (behind numpy's ``@``) may sum in another order or fuse multiply-adds depending on the
    CPU; matrices that define output bits are multiplied here instead.
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    out = a[..., :, 0:1] * b[..., 0:1, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k:k + 1] * b[..., k:k + 1, :]
    return out


def _point(v):
    """A 3-vector as ``(x, y, z)`` with 6 significant digits, for messages."""
    return "(" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v, np.float64)) + ")"


def look_at(eye, target, up=(0.0, 1.0, 0.0)):
    """World-to-view matrix, (4, 4) float64, of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, np.float64)
    up = np.asarray(up, np.float64)
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below, by name
        forward = np.asarray(target, np.float64) - eye
        norm = _length(forward)
        up_length = _length(up)
    if norm == 0.0:
        if np.array_equal(eye, np.asarray(target, np.float64)):
            raise ParameterError(f"camera eye and target must be distinct points, both are {_point(eye)}")
        raise ParameterError(f"camera eye {_point(eye)} and target {_point(target)} are too close: their distance "
                             "underflows float64")
    if not np.isfinite(norm):
        raise ParameterError(f"camera eye {_point(eye)} and target {_point(target)} are too far apart: their "
                             "distance overflows float64 (a camera's coordinates must be at most "
                             f"{MAX_CAMERA_COORDINATE:.0e})")
    if not up.any():
        raise ParameterError("camera up vector is (0, 0, 0): it must be a non-zero direction")
    if not np.isfinite(up_length):
        raise ParameterError(f"camera up vector {_point(up)} is too long: its length overflows float64 "
                             "(give a unit vector)")
    forward /= norm
    right = np.cross(forward, up)
    if _length(right) < 1e-9:  # absolute, as ever: a short up vector is refused here too, by its name
        if up_length == 0.0 or _length(right) >= 1e-9 * up_length:  # not parallel, short: sin(angle) >= 1e-9
            length = f"length {up_length:.3g}" if up_length else "its length underflows float64"
            raise ParameterError(f"camera up vector {_point(up)} is too short ({length}): give a unit vector")
        raise ParameterError("camera up vector is parallel to the viewing direction")
    right /= _length(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    for k in range(3):  # translation -R eye, written out
        view[k, 3] = -((view[k, 0] * eye[0] + view[k, 1] * eye[1]) + view[k, 2] * eye[2])
    return view


def check_camera_point(name, point):
    """A camera's eye or target (3 finite floats) within MAX_CAMERA_COORDINATE, else ParameterError."""
    reach = max(abs(x) for x in point)
    if reach > MAX_CAMERA_COORDINATE:
        raise ParameterError(f"camera {name} {_point(point)} reaches {reach:.3g}, beyond the supported magnitude "
                             f"{MAX_CAMERA_COORDINATE:.0e} (distances and the position layer would overflow)")
    return point


def check_fov_y(fov_y):
    """The vertical field of view in degrees, in [MIN_FOV_Y, 179) (module docstring), as a float."""
    return check_real("camera fov_y (degrees)", fov_y, MIN_FOV_Y, 179.0, hi_open=True)


def check_planes(near, far):
    """``(near, far)`` as floats: ``MIN_NEAR <= near < far <= MAX_FAR`` and ``far / near <= 2^24``
    (module docstring: the float32 depth buffer and the position layer), else ParameterError."""
    near = check_real("camera near", near, MIN_NEAR, MAX_FAR)
    far = check_real("camera far", far, near, MAX_FAR, lo_open=True)
    if far > MAX_FAR_NEAR_RATIO * near:
        raise ParameterError(f"camera far / near is {far / near:.3g} (near {near:.6g}, far {far:.6g}), more than "
                             "2^24 = 16777216: a float32 depth buffer rounds every point beyond about 2^25 near "
                             f"to the far plane, so the image would lose it; raise near to at least "
                             f"{far / MAX_FAR_NEAR_RATIO:.6g} or lower far")
    return near, far


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Parameters
    ----------
    eye, target, up : 3-sequences of float
        Look-at frame in world space; eye and target distinct, their coordinates at most 1e28
        in magnitude; up a non-zero vector not parallel to the view.
    fov_y : float
        Vertical field of view in degrees, in [1e-6, 179).
    near, far : float
        Clipping distances along the view axis, ``1e-30 <= near < far <= 1e30`` and
        ``far / near <= 2^24`` (module docstring: what float32 depth can resolve).
    width, height : int
        Image size in pixels, 1 .. 16384 each.
    """

    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    near: float = 0.1
    far: float = 100.0
    width: int = 640
    height: int = 480

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, check_vector(f"camera {name}", getattr(self, name)))
        for name in ("eye", "target"):
            check_camera_point(name, getattr(self, name))
        object.__setattr__(self, "fov_y", check_fov_y(self.fov_y))
        near, far = check_planes(self.near, self.far)
        object.__setattr__(self, "near", near)
        object.__setattr__(self, "far", far)
        width, height = check_image_size(self.width, self.height)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)
        look_at(self.eye, self.target, self.up)  # validates the frame

    def to_dict(self):
        """The camera as a JSON-ready dict: its fields and matrices (floats round-trip exactly)."""
        return {
            "eye": list(self.eye), "target": list(self.target), "up": list(self.up), "fov_y": self.fov_y,
            "near": self.near, "far": self.far, "width": self.width, "height": self.height,
            "view_matrix": self.view_matrix.tolist(), "projection_matrix": self.projection_matrix.tolist(),
        }

    @classmethod
    def from_dict(cls, entry):
        """The camera of a :meth:`to_dict` entry (the matrices, if present, are derived and ignored)."""
        if not isinstance(entry, dict):
            raise ParameterError(f"a camera entry must be a JSON object, got {type(entry).__name__}")
        missing = [k for k in ("eye", "target", "up", "fov_y", "near", "far", "width", "height") if k not in entry]
        if missing:
            raise ParameterError(f"camera entry lacks {', '.join(missing)}")
        return cls(entry["eye"], entry["target"], entry["up"], entry["fov_y"], entry["near"], entry["far"],
                   entry["width"], entry["height"])

    @property
    def view_matrix(self):
        """World-to-view, (4, 4) float64."""
        return look_at(self.eye, self.target, self.up)

    @property
    def view_to_world(self):
        """Camera-to-world, (3, 4) float64: the transposed rotation and the eye (exact)."""
        view = self.view_matrix
        out = np.zeros((3, 4))
        out[:, :3] = view[:3, :3].T
        out[:, 3] = self.eye
        return out

    @property
    def projection_matrix(self):
        """View-to-clip, (4, 4) float64, NDC depth in [0, 1]."""
        t = float(smath.tan(smath.radians(self.fov_y) / 2.0))
        a = self.width / self.height
        n, f = self.near, self.far
        proj = np.zeros((4, 4))
        proj[0, 0] = 1.0 / (a * t)
        proj[1, 1] = 1.0 / t
        proj[2, 2] = f / (n - f)
        proj[2, 3] = n * f / (n - f)
        proj[3, 2] = -1.0
        return proj

    @property
    def view_projection(self):
        """World-to-clip, (4, 4) float64."""
        return matmul(self.projection_matrix, self.view_matrix)

    @property
    def shape(self):
        """``(height, width)`` of the images this camera makes."""
        return (self.height, self.width)

    def with_size(self, width, height):
        """The same camera with another image size."""
        return Camera(self.eye, self.target, self.up, self.fov_y, self.near, self.far, width, height)


def frame_bounds(bounds, width=640, height=480, *, fov_y=40.0, azimuth=30.0, elevation=32.0, margin=1.04):
    """A camera that sees the whole axis-aligned box ``bounds``.

    The camera looks at the box centre from ``azimuth`` degrees around +Y (0 = from +Z) and
    ``elevation`` degrees above the horizon, at the smallest distance at which all eight box
    corners lie inside the field of view shrunk by ``margin``; near and far hug the box.

    Parameters
    ----------
    bounds : (2, 3) array_like
        Minimum and maximum corner of the scene box.
    """
    try:
        bounds = np.asarray(bounds, np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"bounds must be a (2, 3) array of numbers, got {type(bounds).__name__}") from None
    if bounds.shape != (2, 3) or not np.isfinite(bounds).all() or (bounds[0] > bounds[1]).any():
        raise ParameterError(f"bounds must be a finite (2, 3) array with min <= max, got shape {bounds.shape}")
    width, height = check_image_size(width, height)
    fov_y = check_fov_y(fov_y)
    azimuth, elevation = check_real("azimuth", azimuth), check_real("elevation", elevation, -90.0, 90.0)
    margin = check_real("margin", margin, 0.0, lo_open=True)
    centre = bounds.mean(axis=0)
    if not np.isfinite(bounds[1] - bounds[0]).all() or np.abs(bounds).max() > 1e15:
        raise ParameterError(f"bounds reach {np.abs(bounds).max():.3g}: too large to frame automatically "
                             "(at most 1e15); rescale the scene or give a camera")
    az, el = float(smath.radians(azimuth)), float(smath.radians(elevation))
    sin, cos = smath.sin, smath.cos
    back = np.array([sin(az) * cos(el), sin(el), cos(az) * cos(el)], np.float64)  # target -> eye
    rotation = look_at(centre + back, centre)[:3, :3]
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    local = matmul(corners - centre, rotation.T)  # view axes of a camera at distance 0
    tan_v = float(smath.tan(smath.radians(fov_y) / 2.0)) / margin
    tan_h = tan_v * width / height
    # a corner at lateral (x, y) and height z above the target plane fits once
    # |x| <= tan_h (D - z) and |y| <= tan_v (D - z)
    distance = float(np.max(np.maximum(np.abs(local[:, 0]) / tan_h, np.abs(local[:, 1]) / tan_v) + local[:, 2]))
    radius = _length(bounds[1] - bounds[0]) / 2.0 or 1e-6  # a single point: any small size
    distance = max(distance, radius * 1e-3)
    eye = centre + distance * back
    depths = distance - local[:, 2]
    near = max(float(depths.min()) * 0.98, distance * 1e-3)
    far = float(depths.max()) * 1.02
    return Camera(tuple(eye), tuple(centre), (0.0, 1.0, 0.0), fov_y, near, far, width, height)


def view_depth_from_ndc(depth_ndc, near, far):
    """Linear view depth d = -z_view from NDC depth, computed in float64.

    Parameters
    ----------
    depth_ndc : array_like
        NDC depth in [0, 1] (the z-buffer); 1.0 is the far plane / background.
    """
    z = np.asarray(depth_ndc, np.float64)
    return near * far / (far - z * (far - near))
