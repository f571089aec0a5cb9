"""Sampling the probe into N directional lights: the paper's first stage ("sampling the light
probe uniformly"), once per probe.

Conventions (docs/probe_and_lights.md, "Light sampling"):

* light directions are the spherical Fibonacci lattice of :func:`fibonacci_directions`;
* every texel of non-zero solid angle belongs to the light with the largest dot product
  ``tx*lx + ty*ly + tz*lz`` (float64, left to right); ties go to the lowest light index
  (:func:`texel_owners`, band by band of rows: :func:`owner_bands`);
* a light's irradiance is the compensated float64 sum, in row-major texel order, of
  ``radiance * solid_angle`` over its texels (:func:`binned_integrals`), so the lights'
  irradiances sum to :func:`probe_integral` within float64 rounding.

The probe image and its texel geometry (directions, solid angles) are
:mod:`hybridocc.model.probe`; the light list is :class:`hybridocc.model.lights.Lights`.
"""
import threading
from collections import OrderedDict

import numpy as np

from .. import _setup_math as smath
from .._validate import check_int
from ..model.lights import MAX_LIGHTS, Lights, check_directions
from ..model.probe import check_probe, texel_directions, texel_solid_angles
from . import _sampling_kernels as _k

__all__ = ["fibonacci_directions", "texel_owners", "owner_bands", "binned_integrals", "BinnedSums", "probe_integral",
           "sample_probe"]

#: golden ratio (1 + sqrt 5) / 2, float64
GOLDEN_RATIO = (1.0 + 5.0 ** 0.5) / 2.0


def _check_count(n):
    return check_int("number of lights", n, 1, MAX_LIGHTS)


def fibonacci_directions(n):
    """The spherical Fibonacci lattice: n deterministic, nearly uniform unit vectors.

    For i = 0 .. n-1, in float64 with NumPy::

        y_i   = 1 - (2 i + 1) / n
        r_i   = sqrt(1 - y_i^2)
        phi_i = 2 pi frac(i / g^2),   g = (1 + sqrt 5) / 2,  1/g^2 = 2 - g
        d_i   = (r_i sin phi_i, y_i, -r_i cos phi_i)

    so consecutive points turn by the golden angle 2 pi / g^2 (about 137.5 deg), phi is measured
    like the lat-long azimuth (from -Z towards +X), and the y_i are the centres of n equal-area
    bands from +Y (i = 0) to -Y.  n = 1 gives the single direction (0, 0, -1).

    Parameters
    ----------
    n : int
        In [1, 4096].

    Returns
    -------
    (n, 3) float64
    """
    n = _check_count(n)
    i = np.arange(n, dtype=np.float64)
    y = 1.0 - (2.0 * i + 1.0) / n
    r = np.sqrt(np.maximum(1.0 - y * y, 0.0))
    phi = 2.0 * np.pi * np.mod(i * (2.0 - GOLDEN_RATIO), 1.0)
    return np.stack([r * smath.sin(phi), y, -r * smath.cos(phi)], axis=1)


def _nearest_light(texels, lights):
    """Index of the light with the largest dot product with each texel direction.

    Parameters
    ----------
    texels : (M, 3) float64
        Unit texel directions.
    lights : (N, 3) float64
        Validated light directions.

    Returns
    -------
    (M,) int64
        ``argmax_j (tx*lx_j + ty*ly_j) + tz*lz_j``, ties to the lowest j (see
        ``_sampling_kernels.nearest_light``; the scan costs about sqrt(N) dot products per texel for
        well-spread lights, up to N for lights that share one y).
    """
    order = np.argsort(lights[:, 1], kind="stable").astype(np.int64)
    out = np.empty(texels.shape[0], np.int64)
    _k.nearest_light(np.ascontiguousarray(texels), np.ascontiguousarray(lights[order]), order, out)
    return out


def texel_owners(probe, directions):
    """Which light each texel belongs to.

    Parameters
    ----------
    probe : Probe
    directions : (N, 3) array_like
        Unit light directions (e.g. ``fibonacci_directions(n)`` or ``lights.directions``).

    Returns
    -------
    (H, W) int64
        The index of the light with the largest dot product with the texel direction (ties to
        the lowest index), or -1 for texels of zero solid angle (outside an angular map's disc).
    """
    check_probe(probe)
    owner = np.empty(probe.shape, np.int64)
    for start, stop, _, band in owner_bands(probe, check_directions(directions)):
        owner[start:stop] = band.reshape(stop - start, -1)
    return owner


#: the probe's texels are assigned to lights a band of rows at a time, about this many texels
#: per band, so that the texel directions of a large probe never exist all at once (each band's
#: directions, 24 bytes a texel, stay in the cache; a 8192 x 4096 probe's would be 768 MiB)
OWNER_BAND_TEXELS = 1 << 16


def owner_bands(probe, lights):
    """``(start, stop, omega, owner)`` for each band of rows start .. stop-1 of the probe (about
    OWNER_BAND_TEXELS texels), in order: the texels' solid angles (float64) and owners (int64,
    -1 where omega is 0), row-major, the same values as those rows of :func:`texel_owners` and
    ``texel_solid_angles`` whatever the band size."""
    rows = max(1, OWNER_BAND_TEXELS // probe.width)
    for start in range(0, probe.height, rows):
        stop = min(probe.height, start + rows)
        omega = texel_solid_angles(probe, rows=(start, stop)).ravel()
        keep = np.flatnonzero(omega > 0.0)
        owner = np.full(omega.size, -1, np.int64)
        owner[keep] = _nearest_light(texel_directions(probe, rows=(start, stop)).reshape(-1, 3)[keep], lights)
        yield start, stop, omega, owner


#: :func:`sample_probe` keeps the texel owners of this many probe geometries (layout, size,
#: rotation, light count), each of at most OWNER_CACHE_TEXELS texels: they do not depend on the
#: radiance, so another frame, or another probe of the same shape, reuses them
OWNER_CACHE_ENTRIES = 4
OWNER_CACHE_TEXELS = 1024 * 1024
_owner_cache = OrderedDict()
_owner_lock = threading.Lock()


def _cached_owners(probe, directions):
    """(solid angles, owners) of every texel (row-major) for the n Fibonacci ``directions``, from
    the cache when a probe of the same geometry was sampled into n lights before, else computed and kept;
    None for a probe of more than OWNER_CACHE_TEXELS texels.  Never handed out (a caller could
    write into them); left writeable, because a read-only array is another Numba type and would
    compile the binning kernel a second time."""
    if probe.height * probe.width > OWNER_CACHE_TEXELS:
        return None
    key = (probe.layout, probe.height, probe.width, probe.rotation, len(directions))
    with _owner_lock:
        hit = _owner_cache.get(key)
        if hit is not None:
            _owner_cache.move_to_end(key)
            return hit
    bands = list(owner_bands(probe, directions))
    kept = (np.concatenate([band[2] for band in bands]), np.concatenate([band[3] for band in bands]))
    with _owner_lock:
        _owner_cache[key] = kept
        while len(_owner_cache) > OWNER_CACHE_ENTRIES:
            _owner_cache.popitem(last=False)
    return kept


def sample_probe(probe, n):
    """Sample a probe into n directional lights ("sampling the light probe uniformly").

    Directions: ``fibonacci_directions(n)``.  Every texel of non-zero solid angle is assigned
    to its nearest light (:func:`texel_owners`: largest dot product, ties to the lowest index);
    a light's irradiance is the compensated float64 sum, in row-major texel order, of
    ``radiance * solid_angle`` over its texels.  A light that receives no texel (more lights
    than texels) has zero irradiance.  Hence ``lights.irradiance.sum(axis=0)`` equals
    ``probe_integral(probe)`` within float64 rounding.  The owners depend only on the probe's
    layout, size and rotation and on n, and are kept for a few such geometries
    (OWNER_CACHE_ENTRIES).

    Parameters
    ----------
    probe : Probe
    n : int
        Number of lights, in [1, 4096].

    Returns
    -------
    Lights

    Raises
    ------
    ParameterError
        ``n`` not an integer in [1, 4096].
    ProbeError
        ``probe`` is not a Probe.
    """
    check_probe(probe)
    n = _check_count(n)
    directions = fibonacci_directions(n)
    kept = _cached_owners(probe, directions)  # the geometry's part, kept for the next frame
    if kept is not None:
        irradiance = binned_integrals(kept[1], probe.radiance.reshape(-1, 3), kept[0], n)
    else:  # a large probe: band by band, the same texels in the same order
        sums = BinnedSums(n)
        for start, stop, omega, owner in owner_bands(probe, directions):
            sums.add(owner, probe.radiance[start:stop].reshape(-1, 3), omega)
        irradiance = sums.result()
    return Lights(directions, irradiance)


def binned_integrals(owner, radiance, omega, n_bins):
    """Per-bin sums of ``radiance[i, c] * omega[i]`` over texels i with ``owner[i] == bin``.

    One serial pass in texel order with Neumaier-compensated float64 accumulators
    (:func:`hybridocc.stages._sampling_kernels.accumulate_bins`): the result is reproducible bit
    for bit and accurate to a few ulps of each bin's sum.  ``owner[i] < 0`` skips texel i.

    Parameters
    ----------
    owner : (M,) int64
    radiance : (M, 3) float32
    omega : (M,) float64
    n_bins : int

    Returns
    -------
    (n_bins, 3) float64
    """
    sums = BinnedSums(n_bins)
    sums.add(owner, radiance, omega)
    return sums.result()


class BinnedSums:
    """:func:`binned_integrals` over texels that come in parts (bands of rows, in order): the
    same pass and the same bits as one call over all of them."""

    def __init__(self, n_bins):
        self._total = np.zeros((n_bins, 3), np.float64)
        self._comp = np.zeros((n_bins, 3), np.float64)  # the running compensation

    def add(self, owner, radiance, omega):
        """The next texels: owner (M,) int64, radiance (M, 3) float32, omega (M,) float64."""
        _k.accumulate_bins(np.ascontiguousarray(owner, np.int64), np.ascontiguousarray(radiance),
                           np.ascontiguousarray(omega), self._total, self._comp)

    def result(self):
        """(n_bins, 3) float64: each bin's sum with its compensation added."""
        return self._total + self._comp


def probe_integral(probe):
    """The probe's integral over the sphere, ``sum(radiance * solid_angle)``, per channel.

    One serial pass in row-major texel order with compensated float64 summation
    (:func:`binned_integrals`), so the result is reproducible bit for bit and accurate to a
    few ulps.

    Parameters
    ----------
    probe : Probe

    Returns
    -------
    (3,) float64
        In probe radiance units times steradians: the irradiance a surface facing a single
        direction would receive if all of the probe's light came from that direction.
    """
    check_probe(probe)
    omega = texel_solid_angles(probe).ravel()
    owner = np.zeros(omega.size, dtype=np.int64)
    return binned_integrals(owner, probe.radiance.reshape(-1, 3), omega, 1)[0]
