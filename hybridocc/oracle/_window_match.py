"""The position-tolerance search of :func:`hybridocc.oracle.compare.compare`, bounded.

Reference pixel p is *matched forward* when some candidate pixel q with
``|q.row - p.row| <= d`` and ``|q.col - p.col| <= d`` passes every channel's test against p's
reference value and threshold; candidate pixel p is *matched backward* when some reference
pixel q in the same window passes with q's threshold.  The answer is exact, as a search of all
(2d + 1)^2 offsets would give, but the search only visits pixels that can still match:

1. a pixel that passes at its own position is matched;
2. a windowed minimum/maximum filter (``scipy.ndimage``, linear in the image size for any d)
   refuses, per channel, the pixels whose interval ``[ref - thr, ref + thr]`` (forward) or value
   (backward) lies outside the window's range: no pixel of the window can pass there;
3. only the remaining pixels are tried, offset by offset from the nearest outwards, and each
   leaves the search once matched.

So the cost is linear in the image for pixels decided by 1 or 2, about (2k + 1)^2 for a pixel
whose nearest match is k away, and (2d + 1)^2 only for pixels whose window range overlaps their
interval but that have no match at all.
With a ULP tolerance, step 2 is skipped (a ULP match is not an interval of values).
"""
import numpy as np

from ._alignment import offsets

__all__ = ["window_matches"]


def _window_range(values, low_fill, high_fill, finite, d):
    size = (2 * d + 1, 2 * d + 1, 1)
    from scipy import ndimage  # lazy, like trimesh: only a position tolerance needs it

    lows = ndimage.minimum_filter(np.where(finite, values, low_fill), size=size, mode="constant", cval=low_fill)
    highs = ndimage.maximum_filter(np.where(finite, values, high_fill), size=size, mode="constant", cval=high_fill)
    return lows, highs


def _possible(pixel_ok, fa, fb, threshold, d, backward):
    """Pixels for which step 2 cannot exclude a match (see the module docstring)."""
    with np.errstate(invalid="ignore", over="ignore"):
        if not backward:  # candidate values in p's window against p's interval
            finite = np.isfinite(fb)
            lows, highs = _window_range(fb, np.inf, -np.inf, finite, d)
            lo, hi = fa - threshold, fa + threshold
            keep = ~(np.isfinite(lo) & np.isfinite(hi)) | ((lows <= hi) & (highs >= lo))
        else:  # p's candidate value against the reference intervals of its window
            lo_ref, hi_ref = fa - threshold, fa + threshold
            lows, _ = _window_range(lo_ref, np.inf, -np.inf, np.isfinite(lo_ref), d)
            _, highs = _window_range(hi_ref, np.inf, -np.inf, np.isfinite(hi_ref), d)
            keep = ~np.isfinite(fb) | ((lows <= fb) & (highs >= fb))
    return keep.all(axis=2) & ~pixel_ok


def window_matches(pixel_ok, fa, fb, threshold, keys, d, element_ok, *, prune=True):
    """``(forward, backward)`` (H, W) bool: the matches of the module docstring.

    ``element_ok(ref, cand, thr, key_ref, key_cand)`` is the per-pixel test on (N, C) rows.
    """
    h, w = pixel_ok.shape
    ka, kb = keys if keys is not None else (None, None)
    out = []
    for backward in (False, True):
        matched = pixel_ok.copy()
        todo = _possible(pixel_ok, fa, fb, threshold, d, backward) if prune else ~pixel_ok
        rows, cols = np.nonzero(todo)
        for dy, dx in offsets(d):  # nearest first: a pixel displaced by k leaves after about (2k + 1)^2
            if len(rows) == 0:
                break
            qr, qc = rows + dy, cols + dx
            inside = (qr >= 0) & (qr < h) & (qc >= 0) & (qc < w)
            if not inside.any():
                continue
            pr, pc, qr, qc = rows[inside], cols[inside], qr[inside], qc[inside]
            if not backward:
                ok = element_ok(fa[pr, pc], fb[qr, qc], threshold[pr, pc],
                                None if ka is None else ka[pr, pc], None if kb is None else kb[qr, qc])
            else:
                ok = element_ok(fa[qr, qc], fb[pr, pc], threshold[qr, qc],
                                None if ka is None else ka[qr, qc], None if kb is None else kb[pr, pc])
            if ok.any():
                matched[pr[ok], pc[ok]] = True
                still = ~matched[rows, cols]
                rows, cols = rows[still], cols[still]
        out.append(matched)
    return out[0], out[1]
