"""Numba kernels of the ground truth: rays towards lights and probe samples, and their accumulation.

The probe's sampling table arrives as one :class:`ProbeTable` named tuple."""
from typing import NamedTuple

import numba
import numpy as np

from .._jit import mix64, ngjit, ngjit_parallel, search_sorted, unit_float

#: hash counter base of the truth's random numbers ("TRUT")
TRUTH_STREAM = 0x54525554


@ngjit_parallel
def emit_light_rays(origin, normal, directions, offsets, out_origin, out_direction):
    """Rays (pixel-major, lights in index order) for every pair with n.d > 0; pixel p's rays go to
    ``offsets[p]`` onwards (:func:`ray_offsets`)."""
    for p in numba.prange(origin.shape[0]):
        nx, ny, nz = np.float64(normal[p, 0]), np.float64(normal[p, 1]), np.float64(normal[p, 2])
        ray = offsets[p]
        for b in range(directions.shape[0]):
            cos_l = (nx * directions[b, 0] + ny * directions[b, 1]) + nz * directions[b, 2]
            if cos_l <= 0.0:
                continue
            for k in range(3):
                out_origin[ray, k] = np.float32(origin[p, k])
                out_direction[ray, k] = np.float32(directions[b, k])
            ray += 1


@ngjit_parallel
def accumulate_lights(normal, directions, irradiance, weight, occluded, offsets, acc_rgb, acc_weight, acc_visible,
                       acc_unshadowed):
    """The global pass's sums with exact visibility: the same expressions in the same order.

    ``occluded`` holds the emitted rays' answers; pixel p's rays start at ``offsets[p]``.
    """
    for p in numba.prange(normal.shape[0]):
        nx, ny, nz = np.float64(normal[p, 0]), np.float64(normal[p, 1]), np.float64(normal[p, 2])
        ray = offsets[p]
        for b in range(directions.shape[0]):
            cos_l = (nx * directions[b, 0] + ny * directions[b, 1]) + nz * directions[b, 2]
            if cos_l <= 0.0:
                continue
            visible = 0.0 if occluded[ray] else 1.0
            ray += 1
            for k in range(3):
                acc_rgb[p, k] += irradiance[b, k] * cos_l * visible
                acc_unshadowed[p, k] += irradiance[b, k] * cos_l
            acc_weight[p] += weight[b] * cos_l
            acc_visible[p] += weight[b] * cos_l * visible


@ngjit
def ray_offsets(normal, directions, out):
    """``out`` (P + 1,) int64, zeros: where each pixel's rays start in the emitted order (a prefix sum)."""
    for p in range(normal.shape[0]):
        nx, ny, nz = np.float64(normal[p, 0]), np.float64(normal[p, 1]), np.float64(normal[p, 2])
        c = 0
        for b in range(directions.shape[0]):
            if (nx * directions[b, 0] + ny * directions[b, 1]) + nz * directions[b, 2] > 0.0:
                c += 1
        out[p + 1] = out[p] + c


@ngjit_parallel
def unshadowed(normal, directions, irradiance, acc):
    for p in numba.prange(normal.shape[0]):
        nx, ny, nz = np.float64(normal[p, 0]), np.float64(normal[p, 1]), np.float64(normal[p, 2])
        for b in range(directions.shape[0]):
            cos_l = (nx * directions[b, 0] + ny * directions[b, 1]) + nz * directions[b, 2]
            if cos_l <= 0.0:
                continue
            for k in range(3):
                acc[p, k] += irradiance[b, k] * cos_l


#: Horner factors 1 / ((2k)(2k+1)) and 1 / ((2k-1)(2k)), k = 1 .. 15 (exact reciprocals, rounded once)
_SIN_COEFF = np.array([1.0 / ((2.0 * k) * (2.0 * k + 1.0)) for k in range(1, 16)])


_COS_COEFF = np.array([1.0 / ((2.0 * k - 1.0) * (2.0 * k)) for k in range(1, 16)])


@ngjit
def sincos_series(x, terms):
    """(sin x, cos x) by the Horner-evaluated Taylor series with ``terms`` terms beyond the first
    (to x^(2 terms + 1)), for |x| within the bound ``terms`` was chosen for: only + - * /, so the
    bits do not depend on the platform's libm."""
    x2 = x * x
    s = 1.0
    c = 1.0
    for k in range(terms - 1, -1, -1):
        s = 1.0 - x2 * _SIN_COEFF[k] * s
        c = 1.0 - x2 * _COS_COEFF[k] * c
    return x * s, c


class ProbeTable(NamedTuple):
    """The probe's texels as a sampling distribution (float64 throughout), passed to the
    kernels as one argument (a named tuple of arrays and scalars).

    cdf (T,): cumulative luminance power in stratum order; texel (T,) int64 flat texel index;
    colour (T, 3): L_t / Y(L_t); total: P_Y; the layout's geometry tables.
    """

    cdf: np.ndarray
    texel: np.ndarray
    colour: np.ndarray
    total: float
    layout: int
    width: int
    height: int
    row_a: np.ndarray  # latlong: cos theta_top per row;    angular: unused
    row_b: np.ndarray  # latlong: cos theta_bottom per row
    col_sin: np.ndarray  # latlong: sin phi_centre per column; angular: sin(pi r_c) per texel
    col_cos: np.ndarray  # latlong: cos phi_centre per column; angular: cos(pi r_c) per texel
    radius: np.ndarray  # angular: r_c per texel
    terms: int  # Taylor terms for the in-texel angle offsets
    guide: np.ndarray  # (G + 1,) int64: first CDF index at or above g / G of the total
    turn_cos: float  # angular: the probe rotation R_y applied to sampled directions (1, 0: none);
    turn_sin: float  # latlong: always (1, 0), the rotation is in col_sin / col_cos


@ngjit
def sample_direction(t, xi1, xi2, table):
    """Direction uniform (in solid angle for lat-long) inside texel t."""
    width, height, terms = table.width, table.height, table.terms
    row_a, row_b, col_sin, col_cos, radius = table.row_a, table.row_b, table.col_sin, table.col_cos, table.radius
    row, col = t // width, t % width
    if table.layout == 0:
        ct = row_a[row] + xi2 * (row_b[row] - row_a[row])
        st = np.sqrt(max(0.0, 1.0 - ct * ct))
        sd, cd = sincos_series(2.0 * np.pi * (xi1 - 0.5) / width, terms)
        sp = col_sin[col] * cd + col_cos[col] * sd
        cp = col_cos[col] * cd - col_sin[col] * sd
        return sp * st, ct, -cp * st
    u = 2.0 * (col + xi1) / width - 1.0
    v = 1.0 - 2.0 * (row + xi2) / height
    r = np.sqrt(u * u + v * v)
    if r == 0.0:
        if table.turn_sin != 0.0:
            return -table.turn_sin, 0.0, -table.turn_cos
        return 0.0, 0.0, -1.0
    sd, cd = sincos_series(np.pi * (min(r, 1.0) - radius[t]), terms)
    st = col_sin[t] * cd + col_cos[t] * sd
    ct = col_cos[t] * cd - col_sin[t] * sd
    if table.turn_sin != 0.0:  # R_y of the probe rotation (hybridocc.model.probe.rotate_y)
        x, z = u / r * st, -ct
        return table.turn_cos * x + table.turn_sin * z, v / r * st, table.turn_cos * z - table.turn_sin * x
    return u / r * st, v / r * st, -ct


@ngjit
def find_stratum(cdf, guide, x, total):
    """The first index k with ``cdf[k] > x`` (``searchsorted(cdf, x, "right")``, clamped to the
    last texel), by binary search inside the guide table's bracket."""
    n = cdf.shape[0]
    g = guide.shape[0] - 1
    cell = int(x / total * g)
    if cell >= g:
        cell = g - 1
    lo = guide[cell] - 1 if cell > 0 else 0
    if lo < 0:
        lo = 0
    hi = guide[cell + 1] + 1
    if hi > n:
        hi = n
    lo = search_sorted(cdf, x, lo, hi, True)
    return lo if lo < n else n - 1


@ngjit_parallel
def sample_probe_rays(pixel, normal, seed, samples, repeat, table, cand_direction, cand_stratum, cand_cos, counts):
    """Per pixel p (in parallel), its M stratified samples into slots ``p * M + j``; ``counts[p]``
    = how many have n.w > 0 (the others get cosine 0).

    Random numbers: ``hash_unit(seed, pixel, (repeat << 32) | j, TRUTH_STREAM + k)``, k = 0 picks
    the point in stratum j of the CDF, k = 1, 2 the direction inside the texel (the hash chain's
    prefix is shared, which gives the same values).
    """
    cdf, guide, texel, total = table.cdf, table.guide, table.texel, table.total
    s0 = mix64(np.uint64(seed))
    for p in numba.prange(normal.shape[0]):
        nx, ny, nz = np.float64(normal[p, 0]), np.float64(normal[p, 1]), np.float64(normal[p, 2])
        sp = mix64(s0 ^ np.uint64(pixel[p]))
        c_count = 0
        for j in range(samples):
            prefix = mix64(sp ^ np.uint64((repeat << 32) | j))
            xi0 = unit_float(mix64(prefix ^ np.uint64(TRUTH_STREAM)))
            xi1 = unit_float(mix64(prefix ^ np.uint64(TRUTH_STREAM + 1)))
            xi2 = unit_float(mix64(prefix ^ np.uint64(TRUTH_STREAM + 2)))
            x = (j + xi0) / samples * total
            k = find_stratum(cdf, guide, x, total)
            dx, dy, dz = sample_direction(texel[k], xi1, xi2, table)
            c = (nx * dx + ny * dy) + nz * dz
            slot = p * samples + j
            cand_direction[slot, 0] = np.float32(dx)
            cand_direction[slot, 1] = np.float32(dy)
            cand_direction[slot, 2] = np.float32(dz)
            cand_stratum[slot] = k
            if c > 0.0:
                cand_cos[slot] = c
                c_count += 1
            else:
                cand_cos[slot] = 0.0
        counts[p] = c_count


@ngjit_parallel
def compact_probe_rays(origin, samples, cand_direction, cand_stratum, cand_cos, offsets, out_origin, out_direction,
                        out_stratum, out_cos):
    """Copy the samples with n.w > 0 into rays, pixel-major, j increasing; pixel p's rays start
    at ``offsets[p]``."""
    for p in numba.prange(origin.shape[0]):
        ray = offsets[p]
        o0, o1, o2 = np.float32(origin[p, 0]), np.float32(origin[p, 1]), np.float32(origin[p, 2])
        for j in range(samples):
            slot = p * samples + j
            if cand_cos[slot] <= 0.0:
                continue
            out_origin[ray, 0] = o0
            out_origin[ray, 1] = o1
            out_origin[ray, 2] = o2
            for k in range(3):
                out_direction[ray, k] = cand_direction[slot, k]
            out_stratum[ray] = cand_stratum[slot]
            out_cos[ray] = cand_cos[slot]
            ray += 1


@ngjit_parallel
def accumulate_probe(offsets, stratum, cosine, occluded, colour, acc_rgb, acc_cos, acc_visible, acc_unshadowed):
    for p in numba.prange(offsets.shape[0] - 1):
        for ray in range(offsets[p], offsets[p + 1]):
            c = cosine[ray]
            visible = 0.0 if occluded[ray] else 1.0
            k = stratum[ray]
            for ch in range(3):
                acc_rgb[p, ch] += colour[k, ch] * c * visible
                acc_unshadowed[p, ch] += colour[k, ch] * c
            acc_cos[p] += c
            acc_visible[p] += c * visible
