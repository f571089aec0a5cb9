"""Numba kernels of probe sampling: the nearest light (largest dot product) of each probe
texel, and the compensated per-bin integration of radiance x solid angle."""
import numpy as np
from numba import prange

from .._jit import ngjit, ngjit_parallel, search_sorted


@ngjit_parallel
def nearest_light(texels, sorted_lights, sorted_index, out):
    """For each texel, the light of largest dot product (ties to the lowest original index).

    ``sorted_lights`` are the light directions ordered by increasing y (``sorted_index`` maps
    back to the caller's indices).  From the light whose y is nearest the texel's, the scan
    walks up and down the y order and stops in each direction at the first light whose upper
    bound ``ty*ly + sqrt(1 - ty^2) sqrt(1 - ly^2)`` (= cos(theta_t - theta_l) for unit vectors,
    which only decreases further along) is below the best dot so far minus ``margin``.  The
    margin (1e-8) exceeds the effect of rounding and of the 1e-9 unit-length tolerance, so
    every light that could win or tie is visited: the result is the exact argmax of the dot
    product as computed, ``(tx*lx + ty*ly) + tz*lz``.
    """
    margin = 1e-8
    n = sorted_lights.shape[0]
    ly_all = sorted_lights[:, 1]
    for m in prange(texels.shape[0]):
        tx, ty, tz = texels[m, 0], texels[m, 1], texels[m, 2]
        rt = np.sqrt(max(0.0, 1.0 - ty * ty))
        start = search_sorted(ly_all, ty, 0, n, False)  # the first light with ly >= ty
        best = -np.inf
        best_index = n + 1
        for direction in range(2):
            i = start if direction == 0 else start - 1
            step = 1 if direction == 0 else -1
            while 0 <= i < n:
                lx, ly, lz = sorted_lights[i, 0], sorted_lights[i, 1], sorted_lights[i, 2]
                bound = ty * ly + rt * np.sqrt(max(0.0, 1.0 - ly * ly))
                if bound < best - margin:
                    break
                dot = (tx * lx + ty * ly) + tz * lz
                index = sorted_index[i]
                if dot > best or (dot == best and index < best_index):
                    best = dot
                    best_index = index
                i += step
        out[m] = best_index


@ngjit
def accumulate_bins(owner, radiance, omega, total, comp):
    """Per-bin sums of ``radiance[i, c] * omega[i]`` over texels i with ``owner[i] == bin``,
    added to ``total`` with the running compensation in ``comp``.

    One serial pass in texel order with Neumaier-compensated float64 accumulators (no fastmath,
    so the compensation is kept): ``total + comp`` after the last texel is reproducible bit for
    bit and accurate to a few ulps of each bin's sum, and texels passed in consecutive parts
    give the same bits as one pass.  ``owner[i] < 0`` skips texel i.

    Parameters
    ----------
    owner : (M,) int64
    radiance : (M, 3) float32
    omega : (M,) float64
    total : (B, 3) float64, zeros at first -- updated: the uncompensated sums
    comp : (B, 3) float64, zeros at first -- updated: the running compensation
    """
    for i in range(owner.shape[0]):
        b = owner[i]
        if b < 0:
            continue
        for c in range(3):
            term = np.float64(radiance[i, c]) * omega[i]
            s = total[b, c]
            t = s + term
            if abs(s) >= abs(term):
                comp[b, c] += (s - t) + term
            else:
                comp[b, c] += (term - t) + s
            total[b, c] = t
