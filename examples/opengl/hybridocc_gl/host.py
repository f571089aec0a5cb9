"""Host-side set-up, run once per probe: the default light probe and its N directional lights.

Written from docs/probe_and_lights.md.  A GPU renderer does this on the CPU before the first
frame; it is here (rather than read from the export's ``light_*`` tables) so that the client
really implements the whole technique and the probe's conventions are tested too.  Set-up
trigonometry goes through Python's ``math`` (the C library), as docs/spec.md prescribes.
"""
import math

import numpy as np

HORIZON = (1.08, 1.14, 1.2)
ZENITH = (0.2, 0.36, 0.72)
GROUND = (0.12, 0.10, 0.08)
SUN = (360.0, 360.0 * 0.93, 360.0 * 0.82)
SUN_AZIMUTH, SUN_ELEVATION, SUN_RADIUS = 40.0, 50.0, 2.5  # degrees
LUMINANCE = (0.2126, 0.7152, 0.0722)


def _vec(function, values):
    return np.array([function(v) for v in np.asarray(values, np.float64).ravel().tolist()]).reshape(np.shape(values))


def latlong_texels(width, height, *, bugs=frozenset()):
    """Texel-centre directions (H, W, 3) and solid angles (H, W) of a lat-long probe.

    u = (col + 0.5)/W, v = (row + 0.5)/H, phi = 2 pi u, theta = pi v,
    d = (sin phi sin theta, cos theta, -cos phi sin theta),
    Omega = (2 pi / W) 2 sin(theta) sin(pi / (2H)).
    """
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    if "probe_v_flipped" in bugs:
        v = 1.0 - v  # seeded bug: row 0 taken as the bottom of the probe
    phi = 2.0 * math.pi * u
    if "probe_rotated_y90" in bugs:
        phi = phi + 0.5 * math.pi  # seeded bug: azimuth measured from +X instead of -Z
    theta = math.pi * v
    sp, cp = _vec(math.sin, phi), _vec(math.cos, phi)
    st, ct = _vec(math.sin, theta), _vec(math.cos, theta)
    d = np.empty((height, width, 3))
    d[..., 0] = sp[None, :] * st[:, None]
    d[..., 1] = np.broadcast_to(ct[:, None], (height, width))
    d[..., 2] = -cp[None, :] * st[:, None]
    omega = (2.0 * math.pi / width) * 2.0 * st * math.sin(math.pi / (2 * height))
    return d, np.broadcast_to(omega[:, None], (height, width)).copy()


def default_probe(width=512):
    """The built-in procedural probe: radiance (H, W, 3) float32, directions, solid angles."""
    height = width // 2
    d, omega = latlong_texels(width, height)
    y = d[..., 1]
    w = np.sqrt(np.maximum(y, 0.0))[..., None]
    sky = (1.0 - w) * np.array(HORIZON) + w * np.array(ZENITH)
    rad = np.where((y >= 0.0)[..., None], sky, np.array(GROUND))
    az, el = math.radians(SUN_AZIMUTH), math.radians(SUN_ELEVATION)
    sun = (math.sin(az) * math.cos(el), math.sin(el), -math.cos(az) * math.cos(el))
    cosine = (d[..., 0] * sun[0] + d[..., 1] * sun[1]) + d[..., 2] * sun[2]
    cos_radius = math.cos(math.radians(SUN_RADIUS))
    disc = cosine >= cos_radius
    if not disc.any():
        disc.flat[int(np.argmax(cosine))] = True
    omega_disc = 2.0 * math.pi * (1.0 - cos_radius)
    rad[disc] = np.array(SUN) * (omega_disc / omega[disc].sum())
    return rad.astype(np.float32), d, omega


def fibonacci_directions(n):
    """Spherical Fibonacci lattice, (n, 3) float64 unit vectors towards the lights."""
    g = (1.0 + math.sqrt(5.0)) / 2.0
    out = np.empty((n, 3))
    for i in range(n):
        y = 1.0 - (2 * i + 1) / n
        r = math.sqrt(1.0 - y * y)
        t = i * (2.0 - g)
        phi = 2.0 * math.pi * (t - math.floor(t))
        out[i] = (r * math.sin(phi), y, -r * math.cos(phi))
    return out


def sample_probe(n, *, width=512, bugs=frozenset()):
    """(directions (n, 3), irradiance (n, 3)) float64: every texel given to the light with the
    largest dot product (ties to the lowest index), irradiance = sum of radiance x Omega."""
    rad = default_probe(width)[0]  # the probe image, as a file would hold it
    d, omega = latlong_texels(width, width // 2, bugs=bugs)  # where the sampler thinks its texels are
    lights = fibonacci_directions(n)
    t = d.reshape(-1, 3)
    best = np.full(len(t), -np.inf)
    owner = np.zeros(len(t), np.int64)
    for l in range(n):  # in index order, strictly greater wins: ties stay with the lower index
        dot = (t[:, 0] * lights[l, 0] + t[:, 1] * lights[l, 1]) + t[:, 2] * lights[l, 2]
        better = dot > best
        best[better], owner[better] = dot[better], l
    contrib = rad.reshape(-1, 3).astype(np.float64) * omega.reshape(-1, 1)
    keep = omega.reshape(-1) > 0
    irradiance = np.zeros((n, 3))
    for l in range(n):
        mine = contrib[(owner == l) & keep]
        irradiance[l] = [math.fsum(mine[:, k]) for k in range(3)]
    return lights, irradiance


def luminance(irradiance, *, bugs=frozenset()):
    """Visibility weights: Rec. 709 luminance of each light's irradiance."""
    e = np.asarray(irradiance, np.float64)
    if "visibility_unweighted" in bugs:
        return (e[:, 0] + e[:, 1] + e[:, 2]) / 3.0  # seeded bug: plain mean instead of luminance
    return (e[:, 0] * LUMINANCE[0] + e[:, 1] * LUMINANCE[1]) + e[:, 2] * LUMINANCE[2]
