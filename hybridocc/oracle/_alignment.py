"""The alignment test of :func:`hybridocc.oracle.compare.compare`: is the candidate shifted?

The position tolerance forgives a pixel whose match lies one pixel away, which is what a raster
tie on an edge needs -- and also what a whole image moved by one pixel gives.  This test tells
the two apart by counting, for every integer offset o = (drow, dcol) with
``max(|drow|, |dcol|) <= R``, the pixels p at which ``candidate[p + o]`` fails the element test
against ``reference[p]`` (with p's threshold):

* ``n(0)``, the identity, over the pixels at least 2R from every border;
* ``n(o)`` for o != 0 over the pixels at least R from every border, so that ``p + o`` is inside.

The identity's region is the smaller one, so that every candidate pixel the identity counts is
also counted, at ``p = q - o``, by every other offset -- but not necessarily *over the
threshold* there: where the image varies by less than the threshold per pixel (a ramp), a wrong
candidate pixel read one pixel over may match its neighbour's reference, so an offset can count
fewer pixels than the identity without any shift.  The candidate therefore **looks shifted by
o** (:func:`looks_shifted`), for the offset with the smallest count (the nearest first on ties,
as :func:`hybridocc.oracle._window_match.window_matches` orders them), when both

* ``2 n(o) < n(0)``: it explains the candidate at least twice as well as the identity, and
* ``n(0) - n(o) > max_failing_fraction * P``, P the pixels of the image: it explains more
  pixels than the failing allowance forgives anyway.

Images smaller than ``4R + 1`` pixels in either direction have no identity region; the test is
then skipped (``None``).
"""
__all__ = ["alignment_counts", "looks_shifted", "offsets"]


def looks_shifted(alignment, allowed):
    """Whether ``alignment`` (of :func:`alignment_counts`) says the candidate is shifted, ``allowed``
    being the failing allowance in pixels (``max_failing_fraction * P``)."""
    explained = alignment["identity"] - alignment["best"]
    return 2 * alignment["best"] < alignment["identity"] and explained > allowed


def offsets(radius):
    """Every offset but (0, 0) of the (2R + 1)^2 window, nearest first (Chebyshev, then
    Manhattan radius, then row-major)."""
    return sorted(((dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1) if dy or dx),
                  key=lambda o: (max(abs(o[0]), abs(o[1])), abs(o[0]) + abs(o[1]), o))


def alignment_counts(fa, fb, threshold, radius, element_ok, keys=None):
    """``{"radius", "identity", "best_offset", "best", "counts"}`` of the module docstring, or None.

    Parameters
    ----------
    fa, fb, threshold : numpy.ndarray (H, W, C) float64
        Reference, candidate and the reference's per-element threshold.
    radius : int >= 1
        R: the offsets searched.
    element_ok : callable
        ``element_ok(ref, cand, thr, key_ref, key_cand)`` -> (h, w) bool, the pixel test.
    keys : (numpy.ndarray, numpy.ndarray) (H, W, C) int64, optional
        ULP keys of the reference and the candidate, when the test uses them.
    """
    h, w = fa.shape[:2]
    if min(h, w) < 4 * radius + 1:
        return None

    def count(margin, dy, dx):
        rows, cols = slice(margin, h - margin), slice(margin, w - margin)
        moved = slice(margin + dy, h - margin + dy), slice(margin + dx, w - margin + dx)
        key_ref = key_cand = None
        if keys is not None:
            key_ref, key_cand = keys[0][rows, cols], keys[1][moved]
        return int((~element_ok(fa[rows, cols], fb[moved], threshold[rows, cols], key_ref, key_cand)).sum())

    identity = count(2 * radius, 0, 0)
    counts = {o: count(radius, *o) for o in offsets(radius)}
    best_offset = min(counts, key=lambda o: counts[o])  # min keeps the first (nearest) of equal counts
    return {"radius": radius, "identity": identity, "best_offset": best_offset, "best": counts[best_offset],
            "counts": counts}
