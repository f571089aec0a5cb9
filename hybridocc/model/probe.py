"""HDR light probes: lat-long and angular-map images of the radiance arriving from every direction.

Conventions (docs/probe_and_lights.md):

* world space is right-handed with +Y up (as in :mod:`hybridocc.model.camera`);
* a texel's *direction* points from the scene **towards** the texel, i.e. where its light comes
  from; it is a float64 unit vector;
* ``radiance`` is linear RGB, float32, shape (H, W, 3), row 0 is the top of the image;
* **latlong** (the mapping of Mitsuba 3's ``envmap`` emitter): a unit direction d has
  ``u = atan2(d.x, -d.z) / (2 pi)`` wrapped to [0, 1) and ``v = acos(d.y) / pi``; the inverse is
  ``phi = 2 pi u, theta = pi v, d = (sin phi sin theta, cos theta, -cos phi sin theta)``.
  Texel (row, col) covers u in [col/W, (col+1)/W), v in [row/H, (row+1)/H) and its direction is
  that of its centre ``u = (col + 0.5)/W, v = (row + 0.5)/H``.  So row 0 is next to +Y, column 0
  starts at -Z (the seam), u = 0.25 is +X, u = 0.5 is +Z, u = 0.75 is -X.  Its solid angle is
  exact: ``(2 pi / W) (cos theta_top - cos theta_bottom)``.  Any W, H >= 1 is accepted (W = 2H
  gives square texels at the equator);
* **angular** (Debevec's "angular map" light probes): a square image with
  ``u = 2 (col + 0.5)/W - 1`` (right = +X) and ``v = 1 - 2 (row + 0.5)/H`` (up = +Y);
  ``r = sqrt(u^2 + v^2)``, ``theta = pi r`` is the angle from -Z (the image centre) and
  ``d = (u/r sin theta, v/r sin theta, -cos theta)``; the rim r = 1 is +Z.  Texels whose centre
  has r > 1 lie outside the map: solid angle 0, their radiance never reaches an integral.  An
  inside texel's solid angle is the midpoint rule ``pi sin(pi r)/r (2/W)(2/H)`` (limit
  ``pi^2 (2/W)(2/H)`` at r = 0), which does not sum to exactly 4 pi (see
  :func:`texel_solid_angles`);
* **rotation** (degrees, default 0) turns the probe about +Y as Mitsuba 3's ``envmap`` does with
  ``to_world = rotate([0, 1, 0], rotation)``: a texel whose direction in the image's own frame is
  d lies in world space along ``R_y d``, ``R_y = [[c, 0, s], [0, 1, 0], [-s, 0, c]]``
  (c, s = cos, sin of the angle; right-handed, so +X turns towards -Z for 90 deg).  For a
  lat-long map this subtracts ``2 pi rotation / 360`` from every texel's phi; it is applied
  there as a shift of ``rotation W / 360`` columns, ``phi = 2 pi (((col + 0.5 - shift) mod W) / W)``,
  so a rotation by k whole columns gives bit for bit the directions of the image rolled by
  -k columns (``np.roll(radiance, -k, axis=1)``).  Solid angles do not change.  Any finite
  rotation is accepted; one of 360 degrees or more in magnitude is first reduced to
  ``math.fmod(rotation, 360)`` (:func:`reduced_degrees`: exact, so it is the same angle), and
  ``probe.rotation`` keeps the value given.  Unreduced, ``rotation W / 360`` overflows (to inf,
  then NaN columns) for rotations near 1e305, and a NaN direction reaches the sampling kernel as
  a light index out of range;
* the probe's integral over the sphere is defined as ``sum(radiance * solid_angle)`` over texels
  (:func:`hybridocc.stages.sampling.probe_integral`): this quadrature, nothing else, is what the lights must conserve.

Transcendentals (sin, cos, and arctan2 in :func:`lookup`) go through the C library
(:mod:`hybridocc._setup_math`), in float64, when directions or solid angles are built, when
the default probe is built and when directions are looked up; every later step only adds and
multiplies, and sums run in a fixed order (:func:`hybridocc.stages.sampling.probe_integral`).
"""
import math
import operator
import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import _setup_math as smath
from .._validate import check_int, check_path, check_real
from ..errors import InputFileError, ParameterError, ProbeError
from ..io import buffer_digest, check_input_file, read_exr_channels, write_exr_channels
from ..io.hdr import read_hdr_rgb, sniff_image_kind

LAYOUTS = ("latlong", "angular")
MAX_PROBE_SIDE = 16384

# Default procedural probe (see default_probe); all radiances are linear RGB.
SKY_ZENITH = (0.25 * 0.8, 0.45 * 0.8, 0.9 * 0.8)
SKY_HORIZON = (0.9 * 1.2, 0.95 * 1.2, 1.0 * 1.2)
GROUND = (0.12, 0.10, 0.08)
SUN_AZIMUTH_DEG = 40.0
SUN_ELEVATION_DEG = 50.0
SUN_RADIUS_DEG = 2.5
SUN_RADIANCE = (360.0 * 1.0, 360.0 * 0.93, 360.0 * 0.82)


def _describe_bad_texels(rad):
    """Message naming how many texels are NaN / Inf / negative and where the first one is; None
    when there are none."""
    if rad.min() >= 0.0 and rad.max() < np.inf:  # two passes, no temporaries (NaN fails both)
        return None
    nan = np.isnan(rad).any(axis=2)
    inf = np.isinf(rad).any(axis=2)
    with np.errstate(invalid="ignore"):
        neg = (rad < 0).any(axis=2)
    bad = nan | inf | neg
    if not bad.any():
        return None
    first = int(np.flatnonzero(bad.ravel())[0])
    row, col = divmod(first, rad.shape[1])
    value = [float(x) for x in rad[row, col]]
    return (f"probe radiance has {int(nan.sum())} NaN, {int(inf.sum())} Inf and {int(neg.sum())} "
            f"negative texels (of {bad.size}); first bad texel at row {row}, col {col} = {value}")


@dataclass(frozen=True, eq=False)
class Probe:
    """An HDR light probe.

    Parameters
    ----------
    radiance : (H, W, 3) array_like
        Linear RGB radiance, finite and >= 0 everywhere (also outside an angular map's disc).
        Stored as a read-only, C-contiguous float32 copy.  1 <= H, W <= 16384.
    layout : {"latlong", "angular"}
        Mapping between texels and directions (module docstring).  "angular" needs H == W.
    rotation : float
        Degrees about +Y in the sense of Mitsuba 3's ``envmap`` ``to_world`` (module
        docstring), finite; default 0 (the image's own frame).

    Raises
    ------
    ProbeError
        Wrong shape or dtype, an angular map that is not square, NaN / Inf / negative texels.
    ParameterError
        Unknown ``layout``.
    """

    radiance: np.ndarray
    layout: str = "latlong"
    rotation: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "rotation", float(check_real("probe rotation", self.rotation)))
        if self.layout not in LAYOUTS:
            raise ParameterError(f"probe layout must be one of {LAYOUTS}, got {self.layout!r}")
        raw = np.asarray(self.radiance)
        if raw.dtype.kind not in "fiu":
            raise ProbeError(f"probe radiance must be a real numeric array, got dtype {raw.dtype}")
        if raw.ndim != 3 or raw.shape[2] != 3:
            raise ProbeError(f"probe radiance must have shape (H, W, 3), got {raw.shape}")
        height, width = raw.shape[:2]
        if not (1 <= height <= MAX_PROBE_SIDE and 1 <= width <= MAX_PROBE_SIDE):
            raise ProbeError(f"probe sides must be in [1, {MAX_PROBE_SIDE}], got {height} x {width} (H x W)")
        if self.layout == "angular" and height != width:
            raise ProbeError(f"an angular-map probe must be square, got {height} x {width} (H x W)")
        with np.errstate(over="ignore", invalid="ignore"):
            rad = np.array(raw, dtype=np.float32, order="C", copy=True)
        problem = _describe_bad_texels(rad)
        if problem is not None:
            raise ProbeError(problem)
        rad.setflags(write=False)
        object.__setattr__(self, "radiance", rad)

    @property
    def height(self):
        """Number of rows H."""
        return self.radiance.shape[0]

    @property
    def width(self):
        """Number of columns W."""
        return self.radiance.shape[1]

    @property
    def shape(self):
        """``(H, W)``."""
        return self.radiance.shape[:2]

    def radiance_digest(self):
        """:func:`~hybridocc.io.buffer_digest` of the radiance, computed once per probe and kept
        (the probe holds a read-only copy; every render's manifest records it)."""
        known = self.__dict__.get("_radiance_digest")
        if known is None:
            known = buffer_digest(self.radiance)
            object.__setattr__(self, "_radiance_digest", known)  # frozen dataclass: not a field
        return known

    def rotated(self, degrees):
        """This probe turned by a further ``degrees`` about +Y: the same (validated, read-only)
        radiance array and its digest, not a copy (a frame of an animation turns its probe)."""
        turned = object.__new__(Probe)
        object.__setattr__(turned, "radiance", self.radiance)
        object.__setattr__(turned, "layout", self.layout)
        degrees = check_real("probe rotation", degrees)
        total = self.rotation + degrees
        if not math.isfinite(total):  # two finite turns whose sum overflows float64
            raise ParameterError(f"probe rotation {self.rotation!r} turned by a further {degrees!r} degrees "
                                 "overflows float64: the total must be a finite number")
        object.__setattr__(turned, "rotation", total)
        if "_radiance_digest" in self.__dict__:
            object.__setattr__(turned, "_radiance_digest", self.__dict__["_radiance_digest"])
        return turned

    def __repr__(self):
        turn = f", rotation={self.rotation!r}" if self.rotation else ""
        return f"Probe(layout={self.layout!r}, height={self.height}, width={self.width}{turn})"


def check_probe(probe):
    if not isinstance(probe, Probe):
        raise ProbeError(f"expected a hybridocc.Probe, got {type(probe).__name__}")


# ---------------------------------------------------------------------------------------------
# directions and solid angles

def reduced_degrees(degrees):
    """``degrees`` (finite) as the same angle within (-360, 360), the one every directional
    computation uses: unchanged when ``|degrees| < 360`` (so those rotations keep their bits),
    else ``math.fmod(degrees, 360.0)``, which is exact for every float (the remainder is
    representable and fmod computes it without rounding), so no turn is lost or gained.

    Unreduced, ``rotation W / 360`` overflows to inf (then NaN) for a rotation of about 1e305
    and above, and a large angle's few significant bits are all a radian conversion keeps."""
    degrees = float(degrees)
    return degrees if abs(degrees) < 360.0 else math.fmod(degrees, 360.0)


def latlong_column_phi(width, rotation=0.0):
    """phi (float64, (W,)) of the lat-long column centres, ``2 pi ((col + 0.5) / W)``; turned by
    ``rotation`` degrees about +Y: ``2 pi (((col + 0.5 - shift) mod W) / W)``, shift = rotation W / 360
    (rotation reduced first: :func:`reduced_degrees`)."""
    centres = np.arange(width, dtype=np.float64) + 0.5
    rotation = reduced_degrees(rotation)
    if rotation:
        centres = np.mod(centres - rotation * width / 360.0, float(width))
    return 2.0 * np.pi * (centres / width)


def rotate_y(directions, degrees):
    """``R_y(degrees) d`` for (..., 3) float64 vectors (module docstring: Mitsuba's sense);
    ``degrees`` reduced first (:func:`reduced_degrees`)."""
    d = np.asarray(directions, np.float64)
    degrees = reduced_degrees(degrees)
    if not degrees:
        return d
    a = smath.radians(degrees)
    c, s = smath.cos(a), smath.sin(a)
    out = np.empty(d.shape, np.float64)
    out[..., 0] = c * d[..., 0] + s * d[..., 2]
    out[..., 1] = d[..., 1]
    out[..., 2] = c * d[..., 2] - s * d[..., 0]
    return out


def _latlong_angles(height, width, rotation=0.0, rows=None):
    """(theta of the row centres (H,) -- of rows start .. stop-1 where ``rows`` = (start, stop)
    -- and phi of the column centres (W,)), float64."""
    start, stop = (0, height) if rows is None else rows
    theta = np.pi * ((np.arange(start, stop, dtype=np.float64) + 0.5) / height)
    return theta, latlong_column_phi(width, rotation)


@lru_cache(maxsize=8)
def _latlong_column_trig(width, rotation):
    """(sin phi, cos phi) of the column centres, read-only: computed once per width and
    rotation (element by element through libm, W calls each), not once per band of rows."""
    phi = latlong_column_phi(width, rotation)
    sin_p, cos_p = smath.sin(phi), smath.cos(phi)
    sin_p.flags.writeable = cos_p.flags.writeable = False
    return sin_p, cos_p


def _latlong_directions(height, width, rotation=0.0, rows=None):
    theta, _ = _latlong_angles(height, width, rotation, rows)
    sin_t, cos_t = smath.sin(theta)[:, None], smath.cos(theta)[:, None]
    sin_p, cos_p = (trig[None, :] for trig in _latlong_column_trig(width, float(rotation)))
    d = np.empty((len(theta), width, 3), np.float64)
    d[..., 0] = sin_p * sin_t
    d[..., 1] = cos_t
    d[..., 2] = -cos_p * sin_t
    return d


def _angular_uvr(side, rows=None):
    """(u (W,), v (H,), r (H, W)) of the texel centres of a side x side angular map (of rows
    start .. stop-1 where ``rows`` = (start, stop)), float64."""
    centres = (np.arange(side, dtype=np.float64) + 0.5) / side
    u = 2.0 * centres - 1.0
    v = 1.0 - 2.0 * (centres if rows is None else centres[rows[0]:rows[1]])
    r = np.sqrt(v[:, None] * v[:, None] + u[None, :] * u[None, :])
    return u, v, r


def texel_directions(probe, rows=None):
    """Unit direction of every texel centre, pointing from the scene towards the texel.

    Parameters
    ----------
    probe : Probe
    rows : (start, stop), optional
        Only rows start .. stop-1: the same values as those rows of the whole result.

    Returns
    -------
    (H, W, 3) float64 (stop - start rows with ``rows``)
        For an angular map, texels outside the disc (r > 1) get the direction of the rim, +Z
        (they have zero solid angle).  The exact centre of an odd-sized angular map is
        exactly (0, 0, -1).  With ``probe.rotation``, lat-long phi is shifted
        (:func:`latlong_column_phi`) and angular directions are turned by :func:`rotate_y`.
    """
    check_probe(probe)
    height, width = probe.shape
    rows = _check_rows(rows, height)
    if probe.layout == "latlong":
        return _latlong_directions(height, width, probe.rotation, rows)
    u, v, r = _angular_uvr(width, rows)
    rc = np.minimum(r, 1.0)
    theta = np.pi * rc
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r > 0.0, smath.sin(theta) / r, 0.0)
    d = np.empty((len(v), width, 3), np.float64)
    d[..., 0] = u[None, :] * scale
    d[..., 1] = v[:, None] * scale
    d[..., 2] = -smath.cos(theta)
    return rotate_y(d, probe.rotation)


def _check_rows(rows, height):
    """None, or a row range (start, stop) with 0 <= start <= stop <= height, as ints."""
    if rows is None:
        return None
    try:
        start, stop = (operator.index(k) for k in rows if not isinstance(k, (bool, np.bool_)))
    except (TypeError, ValueError):
        raise ParameterError(f"rows must be a (start, stop) pair of integers, got {rows!r}") from None
    if not 0 <= start <= stop <= height:
        raise ParameterError(f"rows must satisfy 0 <= start <= stop <= {height}, got {rows!r}")
    return start, stop


def texel_solid_angles(probe, rows=None):
    """Solid angle (sr) of every texel.

    Lat-long: exact, ``(2 pi / W)(cos theta_top - cos theta_bottom)``, evaluated as
    ``(2 pi / W) 2 sin(theta_centre) sin(pi / (2H))`` (the same number, without cancellation);
    the total is 4 pi to ~1e-15.  Angular map: the midpoint rule
    ``pi sin(pi r)/r (2/W)(2/H)`` at the texel centre (``pi^2 (2/W)(2/H)`` at r = 0), 0 for
    r > 1.  Its total is not exactly 4 pi; measured relative excess ``sum/(4 pi) - 1`` (always
    positive, not monotone in W): W = 8: 5.6e-3, 16: 5.2e-4, 64: 2.2e-6, 128: 5.5e-6,
    256: 3.1e-7, 512: 3.3e-8, 1024: 5.0e-9, 2048: 1.5e-10 (W = 1: 2.14, one texel holds pi^2 * 4).

    Parameters
    ----------
    probe : Probe
    rows : (start, stop), optional
        Only rows start .. stop-1: the same values as those rows of the whole result.

    Returns
    -------
    (H, W) float64, >= 0 (stop - start rows with ``rows``)
    """
    check_probe(probe)
    height, width = probe.shape
    rows = _check_rows(rows, height)
    if probe.layout == "latlong":
        theta, _ = _latlong_angles(height, width, rows=rows)
        band = (2.0 * np.pi / width) * (2.0 * smath.sin(theta) * smath.sin(np.pi / (2.0 * height)))
        return np.broadcast_to(band[:, None], (len(theta), width)).copy()
    _, _, r = _angular_uvr(width, rows)
    with np.errstate(invalid="ignore", divide="ignore"):
        density = np.where(r > 0.0, np.pi * smath.sin(np.pi * np.minimum(r, 1.0)) / r, np.pi * np.pi)
    omega = density * ((2.0 / width) * (2.0 / height))
    omega[r > 1.0] = 0.0
    return np.maximum(omega, 0.0)


def lookup(probe, directions):
    """Probe radiance along ``directions``, nearest texel (no filtering).

    Parameters
    ----------
    probe : Probe
    directions : (..., 3) array_like
        Finite, non-zero vectors pointing from the scene towards the sky; normalised here.

    Returns
    -------
    (..., 3) float32
        The radiance of the texel whose cell contains the direction.  Lat-long: the cell of
        ``u = atan2(x, -z)/(2 pi)`` (wrapped to [0, 1)), ``v = atan2(sqrt(x^2 + z^2), y)/pi``
        (= acos(y)/pi).  Angular: the cell of ``(u, v) = r (x, y)/sqrt(x^2 + y^2)`` with
        ``r = atan2(sqrt(x^2 + y^2), -z)/pi``; +Z (where x = y = 0) maps to (u, v) = (1, 0).
        Near an angular map's rim the containing texel's centre may lie outside the disc; its
        stored value is returned all the same.  With ``probe.rotation`` the direction is
        first turned back into the image's frame: lat-long adds ``rotation / 360`` to u (wrapped
        again), angular applies ``rotate_y(d, -rotation)``.

    Raises
    ------
    ParameterError
        Wrong shape, non-finite or zero vectors.
    """
    check_probe(probe)
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ParameterError(f"directions must have shape (..., 3), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ParameterError("directions must be finite")
    norm = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
    if np.any(norm == 0.0):
        raise ParameterError("directions must be non-zero vectors")
    x, y, z = d[..., 0] / norm, d[..., 1] / norm, d[..., 2] / norm
    height, width = probe.shape
    if probe.layout == "angular" and probe.rotation:
        local = rotate_y(np.stack([x, y, z], axis=-1), -probe.rotation)
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
    if probe.layout == "latlong":
        u = smath.arctan2(x, -z) / (2.0 * np.pi)  # libm, as every transcendental of an output
        u = np.where(u < 0.0, u + 1.0, u)
        if probe.rotation:
            u = np.mod(u + reduced_degrees(probe.rotation) / 360.0, 1.0)
        v = smath.arctan2(np.sqrt(x * x + z * z), y) / np.pi
        col = np.floor(u * width)
        row = np.floor(v * height)
    else:
        s = np.sqrt(x * x + y * y)
        r = smath.arctan2(s, -z) / np.pi
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(s > 0.0, r * x / s, r)
            v = np.where(s > 0.0, r * y / s, 0.0)
        col = np.floor((u + 1.0) * 0.5 * width)
        row = np.floor((1.0 - v) * 0.5 * height)
    col = np.clip(col, 0, width - 1).astype(np.intp)
    row = np.clip(row, 0, height - 1).astype(np.intp)
    return probe.radiance[row, col]


# ---------------------------------------------------------------------------------------------
# built-in probes

def _check_latlong_width(width, minimum):
    width = check_int("probe width", width)
    if width % 2 or not (minimum <= width <= MAX_PROBE_SIDE):
        raise ParameterError(f"probe width must be even and in [{minimum}, {MAX_PROBE_SIDE}], got {width}")
    return width


def sun_direction():
    """Unit direction towards the default probe's sun, (3,) float64.

    Azimuth ``SUN_AZIMUTH_DEG`` = 40 deg is the lat-long phi (from -Z towards +X), elevation
    ``SUN_ELEVATION_DEG`` = 50 deg above the horizon:
    ``(sin az cos el, sin el, -cos az cos el)``.
    """
    az, el = smath.radians(SUN_AZIMUTH_DEG), smath.radians(SUN_ELEVATION_DEG)
    sin, cos = smath.sin, smath.cos
    return np.array([sin(az) * cos(el), sin(el), -cos(az) * cos(el)], np.float64)


def default_probe(width=512):
    """The built-in procedural lat-long probe, ``width`` x ``width/2`` texels.

    Built in float64 per texel centre direction d (y = d.y), then rounded to float32:

    * sky, y >= 0: ``(1 - w) SKY_HORIZON + w SKY_ZENITH`` with ``w = sqrt(y)``,
      SKY_ZENITH = (0.25, 0.45, 0.9) * 0.8 = (0.2, 0.36, 0.72),
      SKY_HORIZON = (0.9, 0.95, 1.0) * 1.2 = (1.08, 1.14, 1.2);
    * ground, y < 0: GROUND = (0.12, 0.10, 0.08);
    * sun: the texels whose centre is within SUN_RADIUS_DEG = 2.5 deg of :func:`sun_direction`
      (azimuth 40 deg, elevation 50 deg) -- or, if no centre is, the one texel nearest to it
      (largest dot product, first in row-major order on ties) -- get radiance
      ``SUN_RADIANCE * Omega_disc / Omega_texels`` instead of sky, where SUN_RADIANCE =
      360 * (1.0, 0.93, 0.82), ``Omega_disc = 2 pi (1 - cos 2.5 deg)`` is the disc's exact solid
      angle and ``Omega_texels`` the summed solid angle of the chosen texels.  So the sun's
      integral, ``SUN_RADIANCE * Omega_disc`` = (2.153, 2.002, 1.765), does not depend on the
      resolution.  On an upward plane the sun gives ``sin 50 deg`` of that, (1.649, 1.534,
      1.352), and the sky 2 pi (0.1 SKY_HORIZON + 0.4 SKY_ZENITH) = (1.181, 1.621, 2.564) (the
      continuous value): the sun is 58 / 49 / 35 % of the R / G / B irradiance.

    Parameters
    ----------
    width : int
        Even, in [4, 16384].

    Returns
    -------
    Probe
        layout "latlong".
    """
    width = _check_latlong_width(width, 4)
    return _kept_default_probe(width) if width <= KEEP_DEFAULT_PROBE_WIDTH else _default_probe(width)


#: default probes up to this width are built once per process (a Probe is immutable: frozen,
#: with a read-only radiance array); 512 takes about 25 ms to build, 2048 holds 24 MiB
KEEP_DEFAULT_PROBE_WIDTH = 2048


def _default_probe(width):
    """The body of :func:`default_probe`."""
    height = width // 2
    d = _latlong_directions(height, width)
    y = d[..., 1]
    w = np.sqrt(np.maximum(y, 0.0))[..., None]
    sky = (1.0 - w) * np.array(SKY_HORIZON) + w * np.array(SKY_ZENITH)
    rad = np.where((y >= 0.0)[..., None], sky, np.array(GROUND))
    s = sun_direction()
    cosine = d[..., 0] * s[0] + d[..., 1] * s[1] + d[..., 2] * s[2]
    cos_radius = float(smath.cos(smath.radians(SUN_RADIUS_DEG)))
    disc = cosine >= cos_radius
    if not disc.any():
        disc = np.zeros_like(disc)
        disc.flat[int(np.argmax(cosine))] = True
    theta, _ = _latlong_angles(height, width)
    band = (2.0 * np.pi / width) * (2.0 * smath.sin(theta) * smath.sin(np.pi / (2.0 * height)))
    omega_texels = float(np.broadcast_to(band[:, None], (height, width))[disc].sum())
    omega_disc = 2.0 * np.pi * (1.0 - cos_radius)
    rad[disc] = np.array(SUN_RADIANCE) * (omega_disc / omega_texels)
    return Probe(rad.astype(np.float32), "latlong")


_kept_default_probe = lru_cache(maxsize=2)(_default_probe)


def uniform_probe(radiance=1.0, width=64):
    """A constant lat-long probe, ``width`` x ``width/2`` texels.

    Parameters
    ----------
    radiance : float or 3-sequence of float
        Linear RGB radiance of every texel, finite and >= 0 (rounded to float32).
    width : int
        Even, in [2, 16384].

    Returns
    -------
    Probe
        layout "latlong"; its integral is 4 pi * radiance (to float64 rounding).
    """
    width = _check_latlong_width(width, 2)
    value = np.asarray(radiance, dtype=np.float64)
    if value.shape not in ((), (3,)):
        raise ParameterError(f"uniform radiance must be a number or 3 numbers, got shape {value.shape}")
    if not np.all(np.isfinite(value)) or np.any(value < 0):
        raise ParameterError(f"uniform radiance must be finite and >= 0, got {radiance!r}")
    rad = np.empty((width // 2, width, 3), np.float32)
    rad[...] = value.astype(np.float32)
    return Probe(rad, "latlong")


# ---------------------------------------------------------------------------------------------
# EXR files

def _read_exr_rgb(path):
    channels = read_exr_channels(path)
    missing = [c for c in "RGB" if c not in channels]
    if missing:
        raise InputFileError(f"OpenEXR file {path!r} has no {'/'.join(missing)} channel(s); "
                             f"channels present: {sorted(channels)}")
    planes = [channels[c] for c in "RGB"]
    if any(p.ndim != 2 or p.shape != planes[0].shape for p in planes):
        raise InputFileError(f"OpenEXR file {path!r}: R, G, B channels differ in shape "
                             f"{[p.shape for p in planes]} (sub-sampled channels are not supported)")
    rgb = np.empty(planes[0].shape + (3,), np.float32)
    for c, p in enumerate(planes):
        rgb[..., c] = p  # half -> float32 is exact
    return rgb


def load_probe(path, *, layout="auto", rotation=0.0):
    """Read a light probe from an OpenEXR, Radiance RGBE (.hdr, .pic) or PFM file.

    The format is told by the file's first bytes (:func:`hybridocc.io.hdr.sniff_image_kind`),
    not its name.  OpenEXR: the R, G and B channels are read (half or float, converted exactly
    to float32); an A channel, and any other channel, is ignored.  RGBE and PFM are decoded by
    OpenCV (:mod:`hybridocc.io.hdr`: RGBE texels are quantised to 8-bit mantissas with a shared
    exponent, PFM is exact float32; a grey PFM gives R = G = B).

    Parameters
    ----------
    path : str or os.PathLike
    layout : {"auto", "latlong", "angular"}
        "auto": W == 2H -> "latlong", W == H -> "angular", any other aspect is an error.
    rotation : float
        Degrees about +Y (:class:`Probe`), default 0.

    Returns
    -------
    Probe

    Raises
    ------
    InputFileError
        Missing file, none of the three formats, unreadable or truncated, a bad RGBE header,
        no R/G/B channels.
    ProbeError
        Bad texels (NaN, Inf, negative), a non-square angular map, or an aspect that "auto"
        cannot classify.
    ParameterError
        Unknown ``layout``.
    """
    if layout not in ("auto",) + LAYOUTS:
        raise ParameterError(f"layout must be 'auto', 'latlong' or 'angular', got {layout!r}")
    path = check_path("probe path", path)
    if not os.path.lexists(path):
        raise InputFileError(f"probe file not found: {path!r}")
    check_input_file(path, "probe file")  # a folder, a FIFO or a device: the right words, and no hang
    kind = sniff_image_kind(path)
    if kind is None:
        raise InputFileError(f"probe {path!r} is not an OpenEXR, Radiance RGBE (.hdr, .pic) or PFM file "
                             "(its first bytes match none of them)")
    rgb = _read_exr_rgb(path) if kind == "exr" else read_hdr_rgb(path)
    height, width = rgb.shape[:2]
    if layout == "auto":
        if width == 2 * height:
            layout = "latlong"
        elif width == height:
            layout = "angular"
        else:
            raise ProbeError(f"{path!r}: cannot tell the probe layout from its aspect, {width} x {height} "
                             "(W x H; 2:1 is latlong, 1:1 angular); pass layout='latlong' or layout='angular'")
    try:
        return Probe(rgb, layout, rotation)
    except ProbeError as exc:
        raise ProbeError(f"{path!r}: {exc}") from exc


def save_probe(path, probe):
    """Write ``probe.radiance`` as a float32 R, G, B OpenEXR file with ZIP compression.

    The file is written to a temporary file in the same folder and moved into place with
    ``os.replace``, so ``path`` is either the old file or the complete new one.  The layout is
    not stored: :func:`load_probe` infers it from the aspect (or is told).  Float32 values
    round-trip bit for bit.

    Parameters
    ----------
    path : str or os.PathLike
    probe : Probe

    Raises
    ------
    InputFileError
        The folder does not exist or the file cannot be written.
    """
    check_probe(probe)
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputFileError(f"folder of {path!r} does not exist")
    write_exr_channels(path, {c: probe.radiance[..., i] for i, c in enumerate("RGB")})
