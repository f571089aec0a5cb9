"""Level "probe": stratified importance sampling of the probe's texel cells, with exact visibility."""
import numpy as np

from .. import _setup_math as smath
from .._validate import check_int, check_optional_real, check_seed
from ..colour import luminance
from ..errors import ParameterError
from ..stages.sampling import fibonacci_directions, texel_owners
from ..model.probe import Probe, latlong_column_phi, reduced_degrees, texel_solid_angles
from . import _kernels as _k
from .lights_level import DEFAULT_RAY_BATCH, check_ray_batch, finish_images
from .raycast import RayCaster, below_surface, surface_points

#: Fibonacci cells that order the probe's texels into compact strata (level "probe")
STRATA_CELLS = 1024


#: entries of the guide table that brackets the CDF search (level "probe")
GUIDE_SIZE = 4096


def _series_terms(bound):
    """Fewest Taylor terms n (1 .. 15) with ``bound^(2n+1) / (2n+1)! < 2^-60`` (series error bound)."""
    term = 1.0
    for n in range(1, 16):
        term = bound ** (2 * n + 1) / float(np.prod(np.arange(1, 2 * n + 2, dtype=np.float64)))
        if term < 2.0 ** -60:
            return n
    return 15


def _probe_table(probe):
    if not isinstance(probe, Probe):
        raise ParameterError(f"probe must be a hybridocc.Probe, got {type(probe).__name__}")
    h, w = probe.shape
    omega = texel_solid_angles(probe).ravel()
    rad = probe.radiance.reshape(-1, 3).astype(np.float64)
    lum = luminance(rad)
    power = lum * omega
    owner = texel_owners(probe, fibonacci_directions(STRATA_CELLS)).ravel()
    keep = np.flatnonzero(power > 0)
    if len(keep) == 0:
        raise ParameterError("the probe is black: no texel has radiance and solid angle")
    order = keep[np.argsort(owner[keep], kind="stable")]
    cdf = np.cumsum(power[order])
    g = GUIDE_SIZE
    guide = np.searchsorted(cdf, cdf[-1] * (np.arange(g + 1, dtype=np.float64) / g), side="right").astype(np.int64)
    colour = rad[order] / lum[order][:, None]
    empty = np.zeros(1)
    if probe.layout == "latlong":
        edges = np.pi * np.arange(h + 1, dtype=np.float64) / h
        cos_edges = smath.cos(edges)
        if probe.rotation:  # turned as texel_directions turns it: phi of the columns shifted
            phi = latlong_column_phi(w, probe.rotation)
        else:
            phi = 2.0 * np.pi * (np.arange(w, dtype=np.float64) + 0.5) / w
        return _k.ProbeTable(cdf, order.astype(np.int64), colour, float(cdf[-1]), 0, w, h, cos_edges[:-1].copy(),
                           cos_edges[1:].copy(), smath.sin(phi), smath.cos(phi), empty,
                           _series_terms(np.pi / w), guide, 1.0, 0.0)
    centres = (np.arange(w, dtype=np.float64) + 0.5) / w
    u, v = 2.0 * centres - 1.0, 1.0 - 2.0 * centres
    r = np.sqrt(v[:, None] * v[:, None] + u[None, :] * u[None, :]).ravel()
    rc = np.minimum(r, 1.0)
    turn = smath.radians(reduced_degrees(probe.rotation))  # the same angle, within (-360, 360)
    return _k.ProbeTable(cdf, order.astype(np.int64), colour, float(cdf[-1]), 1, w, h, empty, empty,
                       smath.sin(np.pi * rc), smath.cos(np.pi * rc), rc, _series_terms(np.pi * np.sqrt(2.0) / w),
                       guide, float(smath.cos(turn)), float(smath.sin(turn)))


def _check_samples(samples, what="samples"):
    return check_int(what, samples, 1, 1 << 20)


def _probe_pass(caster, points, table, *, samples, repeat, seed, ray_batch, progress=None, done=0, total_work=1):
    n_pix = len(points.index)
    acc_rgb, acc_unsh = np.zeros((n_pix, 3)), np.zeros((n_pix, 3))
    acc_cos, acc_visible = np.zeros(n_pix), np.zeros(n_pix)
    chunk = max(1, ray_batch // samples)  # pixels per batch; one pixel's samples always fit
    size = chunk * samples
    cand_d = np.empty((size, 3), np.float32)
    cand_k = np.empty(size, np.int64)
    cand_c = np.empty(size, np.float64)
    out_o = np.empty((size, 3), np.float32)
    out_d = np.empty_like(out_o)
    out_k = np.empty(size, np.int64)
    out_c = np.empty(size, np.float64)
    counts = np.empty(chunk, np.int64)
    offsets = np.zeros(chunk + 1, np.int64)
    rays = 0
    for start in range(0, n_pix, chunk):
        sl = slice(start, min(n_pix, start + chunk))
        m = sl.stop - sl.start
        _k.sample_probe_rays(points.index[sl], points.normal[sl], seed, samples, repeat, table, cand_d, cand_k, cand_c,
                             counts)
        np.cumsum(counts[:m], out=offsets[1:m + 1])
        count = int(offsets[m])
        _k.compact_probe_rays(points.origin[sl], samples, cand_d, cand_k, cand_c, offsets[:m + 1], out_o, out_d, out_k,
                            out_c)
        occluded = caster.occluded(out_o[:count], out_d[:count]) | below_surface(points, sl.start, offsets[:m + 1],
                                                                                  out_d[:count])
        _k.accumulate_probe(offsets[:m + 1], out_k[:count], out_c[:count], occluded, table.colour, acc_rgb[sl],
                          acc_cos[sl], acc_visible[sl], acc_unsh[sl])
        rays += count
        if progress is not None:
            progress(done + sl.stop, total_work)
    scale = table.total / samples
    return acc_rgb * scale, acc_cos, acc_visible, acc_unsh * scale, rays


def shade_probe_exact(scene, gbuffer, camera, probe, *, samples=4096, repeats=2, tolerance=None, max_samples=65536,
                      seed=0, ray_offset=None, ray_batch=DEFAULT_RAY_BATCH, caster=None, points=None, progress=None):
    """Level "probe": the probe's direct lighting with exact visibility, stratified Monte Carlo.

    Parameters
    ----------
    scene : Scene
    gbuffer : GBuffer from ``rasterize(scene, camera)``
    camera : Camera
    probe : Probe
    samples : int, M stratified samples per pixel and repeat
    repeats : int >= 2, independent stratifications averaged (their spread is the error estimate)
    tolerance : float or None; if given, M doubles (up to ``max_samples``) until the relative
        standard error ``stats["relative_stderr"]`` is below it
    max_samples : int, cap of M under ``tolerance``
    seed : int, seeds the strata jitter
    ray_offset, ray_batch, caster, points : as for :func:`shade_lights_exact`
    progress : callable(done: int, total: int), optional

    Returns
    -------
    dict
        ``global``, ``unshadowed`` (H, W, 3) float32; ``visibility`` (H, W) float32;
        ``stderr`` (H, W, 3) float32 per-pixel standard error of ``global``; ``rays`` int;
        ``samples`` (the final M); ``history``: list of (M, relative_stderr);
        ``relative_stderr``: ``sqrt(mean stderr^2) / sqrt(mean global^2)`` over covered pixels
        and channels; ``relative_stderr_max``: largest per-pixel ``stderr / max(global, 1e-3 mean)``.
    """
    samples = _check_samples(samples)
    max_samples = _check_samples(max_samples, "max_samples")
    repeats = check_int("repeats", repeats, 2, 64)
    tolerance = check_optional_real("tolerance", tolerance, 0, lo_open=True)
    seed = check_seed(seed)
    ray_batch = check_ray_batch(ray_batch)
    table = _probe_table(probe)
    caster = caster or RayCaster(scene)
    points = points or surface_points(scene, gbuffer, camera, ray_offset=ray_offset)
    albedo = points.albedo.astype(np.float64)
    history = []
    rays = 0
    while True:
        runs = []
        for r in range(repeats):
            runs.append(_probe_pass(caster, points, table, samples=samples, repeat=r, seed=seed, ray_batch=ray_batch,
                                    progress=progress, done=r * len(points.index),
                                    total_work=repeats * len(points.index)))
            rays += runs[-1][4]
        rgb = np.stack([albedo * run[0] / np.pi for run in runs])  # (R, P, 3) outgoing radiance per repeat
        mean = rgb.mean(axis=0)
        stderr = rgb.std(axis=0, ddof=1) / np.sqrt(repeats)
        rms = float(np.sqrt(np.mean(mean * mean))) if mean.size else 0.0
        rel = float(np.sqrt(np.mean(stderr * stderr)) / rms) if rms > 0 else 0.0
        history.append((samples, rel))
        if tolerance is None or rel <= tolerance or samples * 2 > max_samples:
            break
        samples *= 2
    acc_rgb = sum(run[0] for run in runs) / repeats
    acc_unsh = sum(run[3] for run in runs) / repeats
    acc_cos = sum(run[1] for run in runs)
    acc_vis = sum(run[2] for run in runs)
    image, visibility, unshadowed = finish_images(points, camera.shape, acc_rgb, acc_cos, acc_vis, acc_unsh)
    h, w = camera.shape
    err = np.zeros((h * w, 3), np.float32)
    err[points.index] = stderr.astype(np.float32)
    floor = 1e-3 * (float(np.mean(mean)) if mean.size else 0.0)
    rel_max = float(np.max(stderr / np.maximum(mean, max(floor, 1e-30)))) if mean.size else 0.0
    return {"global": image, "visibility": visibility, "unshadowed": unshadowed, "stderr": err.reshape(h, w, 3),
            "rays": rays, "samples": samples, "history": history, "relative_stderr": rel,
            "relative_stderr_max": rel_max}
