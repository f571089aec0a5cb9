"""Numba kernel of the probe: compensated per-bin integration of radiance x solid angle."""
import numpy as np

from .._jit import ngjit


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
