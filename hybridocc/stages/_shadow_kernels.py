"""Numba kernels of the shadow maps: orthographic depth-only drawing of every light's map,
lights in parallel, each map drawn serially (docs/rasterization.md, "Shadow maps").

Over the shared core (:mod:`._raster_kernels`: snapping, fill rule, edge functions, depth):
the canonical corners of the drawable triangles made once per frame
(:func:`drawable_triangles`, :func:`triangle_corners`), then per light a vector set-up of
chunks of triangles into integer and float64 records, the triangles listed by the kind of
window that holds their box, and each list drawn by its own specialised loop (rows of one
window of 4, 8 or 16 texels; wide boxes; triangles beyond the float64-exact bound in int64).
A map depends only on its light, never on the batch or the thread that drew it.
"""
import numba as nb
import numpy as np
from numba import prange

from .._jit import JIT_OPTIONS, ngjit, ngjit_distinct, ngjit_parallel, worker_count
from ._raster_kernels import (GUARD_BAND, HALF_PIXEL, SUBPIXELS, affine, canonical_faces, depth_at, edge_setup,
                           pixel_span)

__all__ = ["worker_count"]  # re-exported: stages.shadow sizes its thread split with it

@ngjit
def drawable_triangles(vertices, faces):
    """The canonical corners (T, 3) int32 of the faces that may draw (no two corners at one
    world position), in face order: the per-frame part of the shadow maps, shared by every
    light and every batch (a depth map does not depend on drawing order, section 10)."""
    nf = faces.shape[0]
    canon = np.empty((nf, 3), np.int32)
    odd = np.empty(nf, np.bool_)
    canonical_faces(vertices, faces, canon, odd)
    count = 0
    for t in range(nf):
        count += canon[t, 0] >= 0
    tri = np.empty((count, 3), np.int32)
    k = 0
    for t in range(nf):
        if canon[t, 0] >= 0:
            tri[k, 0], tri[k, 1], tri[k, 2] = canon[t, 0], canon[t, 1], canon[t, 2]
            k += 1
    return tri


@ngjit
def gather_corners(vertices, tri, corners):
    """corners[3 k + c, t] = vertices[tri[t, k], c] (see :func:`triangle_corners`)."""
    for t in range(tri.shape[0]):
        for k in range(3):
            v = tri[t, k]
            for c in range(3):
                corners[3 * k + c, t] = vertices[v, c]


def triangle_corners(vertices, tri):
    """(9, T) float32 world positions x0 y0 z0 x1 y1 z1 x2 y2 z2 of the canonical corners tri
    (T, 3) (:func:`drawable_triangles`) of vertices (V, 3) float32: what the set-up of every
    light reads, made once per frame (one contiguous row per coordinate, so that the set-up
    loop loads them as vectors instead of gathering vertices through indices)."""
    corners = np.empty((9, len(tri)), np.float32)
    gather_corners(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(tri, np.int32), corners)
    return corners


@ngjit
def span_bound(r, a, o, inv_a, col0, lo, hi):
    """Narrow the candidate columns [lo, hi] of a row to those that may pass the edge test
    ``r + a (col - col0) >= o``, conservatively (by one column on each side of the float64
    estimate): the exact integer test still decides every pixel, this only skips pixels that
    certainly fail it.  Returns (lo, hi); lo > hi when none can pass."""
    if a == 0:
        return (lo, hi) if r >= o else (hi + 1, hi)
    t = np.float64(o - r) * inv_a  # the crossing column, minus col0
    t = min(max(t, -2.0), np.float64(hi - col0 + 2))  # keeps the int conversion in range
    if a > 0:
        return max(lo, col0 + np.int64(np.floor(t)) - 1), hi
    return lo, min(hi, col0 + np.int64(np.floor(t)) + 1)


#: the shadow-map windows: a box at most this many texels wide is drawn row by row as one
#: vector of texel centres (:func:`draw_window_rows`) of the narrowest width that holds it;
#: wider boxes in windows of VECTOR_LANES per row (:func:`draw_wide_box`)
WINDOW_WIDTHS = (4, 8, 16)
VECTOR_LANES = WINDOW_WIDTHS[1]
#: snapped |X|, |Y| up to this (2^24, i.e. 65536 texels) keep every snapped coordinate, box
#: bound, area and edge function of a texel centre in a map (R <= 8192) an integer below 2^51,
#: so float64 evaluates them exactly (the vector set-up and drawing); beyond it, int64
FLOAT_EXACT_SNAP = 2.0 ** 24 / SUBPIXELS
#: triangles set up at a time (:func:`set_up_triangles`): their records stay in L1
SETUP_CHUNK = 128
#: rows of the int64 record of a triangle: its kind, the first column of its window, its box
REC_KIND, REC_FIRST, REC_ROW0, REC_ROW1, REC_COL0, REC_COL1 = 0, 1, 2, 3, 4, 5
INT_RECORD = 6
#: rows of the float64 record: the three depth slopes z_k / A, then per edge the value at
#: (first, row0), the steps per column and row and the ownership bias (exact integers)
FREC_S, FREC_R, FREC_A, FREC_B, FREC_O = 0, 3, 6, 9, 12
FLOAT_RECORD = 15
#: triangle kinds: nothing to draw; per window width c (WINDOW_WIDTHS), window_kind(c, rows):
#: one window of that width, 1 .. SHORT_ROWS rows or taller; an exact box wider than the widest
#: window; any box of a triangle beyond FLOAT_EXACT_SNAP (set up again and drawn texel by texel
#: in int64)
KIND_SKIP = 0
SHORT_ROWS = 4
WINDOW_KINDS = SHORT_ROWS + 1  # per window width: 1 .. SHORT_ROWS rows, taller
KIND_TALL = WINDOW_KINDS  # (of the narrowest window)
KIND_WIDE = 1 + len(WINDOW_WIDTHS) * WINDOW_KINDS
KIND_INT64 = KIND_WIDE + 1
N_KINDS = KIND_INT64 + 1


@nb.njit(inline="always", **JIT_OPTIONS)
def window_kind(c, rows):
    """The kind of a box ``rows`` tall in one window of width WINDOW_WIDTHS[c]."""
    return 1 + c * WINDOW_KINDS + min(rows, WINDOW_KINDS) - 1


@nb.njit(inline="always", **JIT_OPTIONS)
def snap_exact(value, limit):
    """:func:`snap` of value clamped to [-limit, limit], kept in float64: ``rint(256 v)`` is an
    integer-valued double, the same integer (so no out-of-range float is ever converted; a
    corner beyond the guard is dropped anyway)."""
    return np.rint(min(max(value, -limit), limit) * SUBPIXELS)


@nb.njit(inline="always", **JIT_OPTIONS)
def texel_span(lo, hi, first, last):
    """:func:`pixel_span` of integer-valued doubles, as int64: ``ceil((lo - 128) / 256)`` and
    ``floor((hi - 128) / 256)`` (exact: a power-of-two scale), lo clamped to [first, last + 1]
    and hi to [first - 1, last] -- the same as [first, last] wherever the box meets the map, and
    an empty box stays empty.  The clamps come before the conversion, so every value converted
    is in range, even for bounds at +-inf, NaN (Numba's ``max(first, NaN)`` is ``first``) or
    beyond 2^63."""
    lo = min(max(np.float64(first), np.ceil((lo - HALF_PIXEL) * (1.0 / SUBPIXELS))), np.float64(last + 1))
    hi = max(min(np.float64(last), np.floor((hi - HALF_PIXEL) * (1.0 / SUBPIXELS))), np.float64(first - 1))
    return np.int64(lo), np.int64(hi)


@nb.njit(inline="always", **JIT_OPTIONS)
def transform_corner(corners, t, c, m, limit):
    """Corner c of triangle t (:func:`triangle_corners`) under light matrix m (3, 4): snapped
    X, Y (int64) and the depth z (float64) -- the int64 path's set-up, one triangle at a time."""
    u, v, w = np.float64(corners[3 * c, t]), np.float64(corners[3 * c + 1, t]), np.float64(corners[3 * c + 2, t])
    x = affine(m[0, 0], m[0, 1], m[0, 2], m[0, 3], u, v, w)
    y = affine(m[1, 0], m[1, 1], m[1, 2], m[1, 3], u, v, w)
    return (np.int64(snap_exact(x, limit)), np.int64(snap_exact(y, limit)),
            affine(m[2, 0], m[2, 1], m[2, 2], m[2, 3], u, v, w))


@nb.njit(inline="always", **JIT_OPTIONS)
def store_edge(floats, k, i, r, a, b, o):
    """Edge k of triangle i into its float64 record."""
    floats[(FREC_R + k) * SETUP_CHUNK + i], floats[(FREC_A + k) * SETUP_CHUNK + i] = r, a
    floats[(FREC_B + k) * SETUP_CHUNK + i], floats[(FREC_O + k) * SETUP_CHUNK + i] = b, np.float64(o)


@ngjit_distinct
def set_up_triangles(corners, start, count, matrix, limit, exact_limit, last_row, last_col, fill_rule, ints,
                     floats):
    """Sections 3-6 for triangles start .. start+count-1 of corners (9, T)
    (:func:`triangle_corners`) under one light's matrix (3, 4) -- transform, snap, box, area,
    orientation, edge functions, depth slopes -- into the records ints (INT_RECORD x
    SETUP_CHUNK) int64 and floats (FLOAT_RECORD x SETUP_CHUNK) float64 (field f of triangle i
    at ``f * SETUP_CHUNK + i``).  Straight-line code with selects: LLVM vectorises the loop.

    All in float64: for a triangle within exact_limit every snapped coordinate, box bound, area
    and edge value is an integer below 2^51, so each operation is exact and gives section 5's
    int64 value (the products and sums of int64 integers, converted).  Kinds: KIND_SKIP for a
    corner outside |x|, |y| <= limit (or NaN), a box without texel centres or a zero area;
    KIND_INT64 for a corner beyond exact_limit (its float record is not used: the int64 path
    sets it up again); else by the box."""
    m00, m01, m02, m03 = matrix[0, 0], matrix[0, 1], matrix[0, 2], matrix[0, 3]
    m10, m11, m12, m13 = matrix[1, 0], matrix[1, 1], matrix[1, 2], matrix[1, 3]
    m20, m21, m22, m23 = matrix[2, 0], matrix[2, 1], matrix[2, 2], matrix[2, 3]
    # in a map narrower than a window, the window is the map's width
    r_map = last_col + 1
    w0, w1, w2 = min(WINDOW_WIDTHS[0], r_map), min(WINDOW_WIDTHS[1], r_map), min(WINDOW_WIDTHS[2], r_map)
    for i in range(count):
        t = np.uint64(start + i)  # unsigned: contiguous vector loads, no negative-index select
        u, v, w = np.float64(corners[0, t]), np.float64(corners[1, t]), np.float64(corners[2, t])
        tx0, ty0 = affine(m00, m01, m02, m03, u, v, w), affine(m10, m11, m12, m13, u, v, w)
        z0 = affine(m20, m21, m22, m23, u, v, w)
        u, v, w = np.float64(corners[3, t]), np.float64(corners[4, t]), np.float64(corners[5, t])
        tx1, ty1 = affine(m00, m01, m02, m03, u, v, w), affine(m10, m11, m12, m13, u, v, w)
        z1 = affine(m20, m21, m22, m23, u, v, w)
        u, v, w = np.float64(corners[6, t]), np.float64(corners[7, t]), np.float64(corners[8, t])
        tx2, ty2 = affine(m00, m01, m02, m03, u, v, w), affine(m10, m11, m12, m13, u, v, w)
        z2 = affine(m20, m21, m22, m23, u, v, w)
        reach = max(max(max(abs(tx0), abs(ty0)), max(abs(tx1), abs(ty1))), max(abs(tx2), abs(ty2)))
        valid = ((abs(tx0) <= limit) & (abs(ty0) <= limit) & (abs(tx1) <= limit)  # False for NaN
                 & (abs(ty1) <= limit) & (abs(tx2) <= limit) & (abs(ty2) <= limit))
        # snapped without snap_exact's clamp: a corner beyond the limit is skipped (valid), and
        # the box's bounds are clamped into range before their conversion (texel_span), even
        # for corners at +-inf, NaN or beyond 2^63; nothing else converts a float to an integer
        x0, y0 = np.rint(tx0 * SUBPIXELS), np.rint(ty0 * SUBPIXELS)
        x1, y1 = np.rint(tx1 * SUBPIXELS), np.rint(ty1 * SUBPIXELS)
        x2, y2 = np.rint(tx2 * SUBPIXELS), np.rint(ty2 * SUBPIXELS)
        col0, col1 = texel_span(min(x0, min(x1, x2)), max(x0, max(x1, x2)), 0, last_col)
        row0, row1 = texel_span(min(y0, min(y1, y2)), max(y0, max(y1, y2)), 0, last_row)
        area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
        neg = area < 0  # orient so that the area is positive: swap corners 1 and 2
        x1, x2 = (x2, x1) if neg else (x1, x2)
        y1, y2 = (y2, y1) if neg else (y1, y2)
        z1, z2 = (z2, z1) if neg else (z1, z2)
        area = -area if neg else area
        exact = reach <= exact_limit
        span = col1 - col0
        window = np.int64(span >= w0) + np.int64(span >= w1)  # the narrowest that holds the box
        width = w0 if span < w0 else (w1 if span < w1 else w2)
        narrow = exact & (span < w2)
        first = min(col0, r_map - width) if narrow else col0  # the window's first column
        cx = np.float64(first * SUBPIXELS + HALF_PIXEL)
        cy = np.float64(row0 * SUBPIXELS + HALF_PIXEL)
        a0, b0, r0, o0 = edge_setup(x1, y1, x2, y2, cx, cy, fill_rule)  # opposite corner 0
        a1, b1, r1, o1 = edge_setup(x2, y2, x0, y0, cx, cy, fill_rule)
        a2, b2, r2, o2 = edge_setup(x0, y0, x1, y1, cx, cy, fill_rule)
        rows = row1 - row0 + 1
        kind = window_kind(window, rows) if narrow else (KIND_WIDE if exact else KIND_INT64)
        drawn = valid & (col0 <= col1) & (row0 <= row1) & ((area != 0) | ~exact)  # int64: its own area test
        ints[REC_KIND * SETUP_CHUNK + i] = kind if drawn else KIND_SKIP
        ints[REC_FIRST * SETUP_CHUNK + i] = first
        ints[REC_ROW0 * SETUP_CHUNK + i] = row0
        ints[REC_ROW1 * SETUP_CHUNK + i] = row1
        ints[REC_COL0 * SETUP_CHUNK + i] = col0
        ints[REC_COL1 * SETUP_CHUNK + i] = col1
        store_edge(floats, 0, i, r0, a0, b0, o0)
        store_edge(floats, 1, i, r1, a1, b1, o1)
        store_edge(floats, 2, i, r2, a2, b2, o2)
        floats[FREC_S * SETUP_CHUNK + i] = z0 / area  # zero area only when skipped (error_model numpy: no raise)
        floats[(FREC_S + 1) * SETUP_CHUNK + i] = z1 / area
        floats[(FREC_S + 2) * SETUP_CHUNK + i] = z2 / area


@nb.njit(inline="always", **JIT_OPTIONS)
def field(record, row, i):
    """Field ``row`` of triangle i (unsigned, so no negative-index select) of a record."""
    return record[np.uint64(row * SETUP_CHUNK) + i]


@nb.njit(inline="always", **JIT_OPTIONS)
def draw_window_rows(flat, r_map, lanes, floats, i, row0, rows, first):
    """Rows row0 .. row0+rows-1 of triangle i in one window of ``lanes`` columns from ``first``,
    each row one vector: the edge functions ``r + a j`` in float64 (exact integers, section 10),
    the depth by section 6's rounding, and a blend instead of a branch per texel."""
    f0, f1, f2 = field(floats, FREC_R, i), field(floats, FREC_R + 1, i), field(floats, FREC_R + 2, i)
    a0, a1, a2 = field(floats, FREC_A, i), field(floats, FREC_A + 1, i), field(floats, FREC_A + 2, i)
    b0, b1, b2 = field(floats, FREC_B, i), field(floats, FREC_B + 1, i), field(floats, FREC_B + 2, i)
    o0, o1, o2 = field(floats, FREC_O, i), field(floats, FREC_O + 1, i), field(floats, FREC_O + 2, i)
    s0, s1, s2 = field(floats, FREC_S, i), field(floats, FREC_S + 1, i), field(floats, FREC_S + 2, i)
    base = np.uint64(row0 * r_map + first)  # unsigned: no negative-index wrap per lane
    for _ in range(rows):
        # a trip count known only at run time, but bounded (lanes = min(r_map, width)): LLVM's
        # loop vectoriser makes it one masked vector of that width, with a j out of the row loop
        # (a constant would be unrolled into scalar code: Numba turns the SLP vectoriser off)
        for j in range(lanes):
            fj = np.float64(j)
            v0, v1, v2 = f0 + a0 * fj, f1 + a1 * fj, f2 + a2 * fj  # E_k, exact
            z = np.float32((v0 * s0 + v1 * s1) + v2 * s2)  # depth_at's rounding
            k = base + np.uint64(j)
            old = flat[k]
            flat[k] = z if (v0 >= o0) & (v1 >= o1) & (v2 >= o2) & (z < old) else old
        base += np.uint64(r_map)
        f0 += b0  # exact: every value is an integer below 2^51
        f1 += b1
        f2 += b2


@nb.njit(inline="always", **JIT_OPTIONS)
def draw_window_kinds(flat, r_map, width, ints, floats, lists, counts, kind0):
    """Every triangle of the kinds kind0 .. kind0+SHORT_ROWS (one window of ``width`` columns)
    of a chunk, kind by kind, so that the row count of the next triangle is predictable: it is
    the kind's up to SHORT_ROWS."""
    for rows_of_kind in range(1, WINDOW_KINDS + 1):
        kind = kind0 + rows_of_kind - 1
        for q in range(counts[kind]):
            i = np.uint64(lists[kind * SETUP_CHUNK + q])
            row0 = field(ints, REC_ROW0, i)
            rows = rows_of_kind if rows_of_kind <= SHORT_ROWS else field(ints, REC_ROW1, i) - row0 + 1
            draw_window_rows(flat, r_map, width, floats, i, row0, rows, field(ints, REC_FIRST, i))


@ngjit
def draw_window_lists(flat, r_map, ints, floats, lists, counts):
    """Every triangle drawn in one window (the kinds before KIND_WIDE) of a chunk (lists, counts
    from :func:`list_kinds`).  Each width's lanes are ``min(r_map, width)``: LLVM then knows the
    loop's largest trip count and makes it one masked vector of that width, with the products
    ``a j`` out of the row loop.  One call per chunk (a call per triangle would update the
    arrays' reference counts each time)."""
    draw_window_kinds(flat, r_map, min(r_map, WINDOW_WIDTHS[0]), ints, floats, lists, counts, window_kind(0, 1))
    draw_window_kinds(flat, r_map, min(r_map, WINDOW_WIDTHS[1]), ints, floats, lists, counts, window_kind(1, 1))
    draw_window_kinds(flat, r_map, min(r_map, WINDOW_WIDTHS[2]), ints, floats, lists, counts, window_kind(2, 1))


@nb.njit(inline="always", **JIT_OPTIONS)
def draw_wide_box(flat, r_map, lanes, ints, floats, i):
    """Triangle i (KIND_WIDE, exact: its box is wider than the widest window) in windows of
    ``lanes`` columns per row, as in :func:`draw_window_rows`, only over the columns
    :func:`span_bound` leaves in each row (its float64 estimates of exact values)."""
    row0, row1 = field(ints, REC_ROW0, i), field(ints, REC_ROW1, i)
    col0, col1 = field(ints, REC_COL0, i), field(ints, REC_COL1, i)
    r0, r1, r2 = field(floats, FREC_R, i), field(floats, FREC_R + 1, i), field(floats, FREC_R + 2, i)
    a0, a1, a2 = field(floats, FREC_A, i), field(floats, FREC_A + 1, i), field(floats, FREC_A + 2, i)
    b0, b1, b2 = field(floats, FREC_B, i), field(floats, FREC_B + 1, i), field(floats, FREC_B + 2, i)
    o0, o1, o2 = field(floats, FREC_O, i), field(floats, FREC_O + 1, i), field(floats, FREC_O + 2, i)
    s0, s1, s2 = field(floats, FREC_S, i), field(floats, FREC_S + 1, i), field(floats, FREC_S + 2, i)
    i0 = 1.0 / a0 if a0 != 0 else 0.0
    i1 = 1.0 / a1 if a1 != 0 else 0.0
    i2 = 1.0 / a2 if a2 != 0 else 0.0
    row_start = np.uint64(row0 * r_map)
    for _ in range(row0, row1 + 1):
        lo, hi = span_bound(r0, a0, o0, i0, col0, col0, col1)
        lo, hi = span_bound(r1, a1, o1, i1, col0, lo, hi)
        lo, hi = span_bound(r2, a2, o2, i2, col0, lo, hi)
        # draw_window_rows' lane loop written out (a shared inline helper: +2-3 s compile)
        for left in range(lo, hi + 1, lanes):
            first = min(left, r_map - lanes)  # at the right border windows overlap: min is idempotent
            d = np.float64(first - col0)
            f0, f1, f2 = r0 + a0 * d, r1 + a1 * d, r2 + a2 * d  # exact integers
            base = row_start + np.uint64(first)
            for j in range(lanes):
                fj = np.float64(j)
                v0, v1, v2 = f0 + a0 * fj, f1 + a1 * fj, f2 + a2 * fj
                z = np.float32((v0 * s0 + v1 * s1) + v2 * s2)
                k = base + np.uint64(j)
                old = flat[k]
                flat[k] = z if (v0 >= o0) & (v1 >= o1) & (v2 >= o2) & (z < old) else old
        row_start += np.uint64(r_map)
        r0 += b0
        r1 += b1
        r2 += b2


@nb.njit(inline="always", **JIT_OPTIONS)
def draw_int64_triangle(flat, r_map, last_row, corners, t, matrix, limit, fill_rule):
    """Triangle t of corners (a corner beyond FLOAT_EXACT_SNAP, or every triangle when the
    tests ask) set up again by sections 4-6 in int64 and drawn texel by texel: one branch per
    texel, a centre is inside when the sign bit of ``(E_0 - o_0) | (E_1 - o_1) | (E_2 - o_2)``
    is clear."""
    x0, y0, z0 = transform_corner(corners, t, 0, matrix, limit)
    x1, y1, z1 = transform_corner(corners, t, 1, matrix, limit)
    x2, y2, z2 = transform_corner(corners, t, 2, matrix, limit)
    col0, col1 = pixel_span(min(x0, min(x1, x2)), max(x0, max(x1, x2)), np.int64(0), r_map - 1)
    row0, row1 = pixel_span(min(y0, min(y1, y2)), max(y0, max(y1, y2)), np.int64(0), last_row)
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if area == 0:
        return
    if area < 0:  # orient so that the area is positive: swap corners 1 and 2
        x1, y1, z1, x2, y2, z2, area = x2, y2, z2, x1, y1, z1, -area
    cx, cy = col0 * SUBPIXELS + HALF_PIXEL, row0 * SUBPIXELS + HALF_PIXEL
    a0, b0, r0, o0 = edge_setup(x1, y1, x2, y2, cx, cy, fill_rule)
    a1, b1, r1, o1 = edge_setup(x2, y2, x0, y0, cx, cy, fill_rule)
    a2, b2, r2, o2 = edge_setup(x0, y0, x1, y1, cx, cy, fill_rule)
    fa = np.float64(area)
    s0, s1, s2 = z0 / fa, z1 / fa, z2 / fa
    row_start = np.uint64(row0 * r_map)
    for _ in range(row0, row1 + 1):
        v0, v1, v2 = r0, r1, r2
        for col in range(col0, col1 + 1):
            if ((v0 - o0) | (v1 - o1) | (v2 - o2)) >= 0:  # inside all three edges
                z = depth_at(v0, v1, v2, s0, s1, s2)
                k = row_start + np.uint64(col)
                if z < flat[k]:
                    flat[k] = z
            v0 += a0
            v1 += a1
            v2 += a2
        row_start += np.uint64(r_map)
        r0 += b0
        r1 += b1
        r2 += b2


@ngjit
def draw_box_lists(flat, r_map, lanes, ints, floats, lists, counts, corners, start, matrix, limit, fill_rule,
                   last_row):
    """Every triangle of kinds KIND_WIDE (:func:`draw_wide_box`) and KIND_INT64
    (:func:`draw_int64_triangle`, triangle start + i of corners) of a chunk."""
    for q in range(counts[KIND_WIDE]):
        draw_wide_box(flat, r_map, lanes, ints, floats, np.uint64(lists[KIND_WIDE * SETUP_CHUNK + q]))
    for q in range(counts[KIND_INT64]):
        draw_int64_triangle(flat, r_map, last_row, corners, start + lists[KIND_INT64 * SETUP_CHUNK + q], matrix,
                            limit, fill_rule)


@ngjit_distinct
def list_kinds(ints, n, lists, counts):
    """Triangles 0 .. n-1 of a chunk listed by kind: lists (N_KINDS x SETUP_CHUNK) int32, the
    first counts[k] entries of row k (a counting sort without branches).  Distinct arrays: the
    count is loaded once and stored once per triangle (without ``noalias`` LLVM reloads it after
    the list store, a second store-to-load wait per triangle: twice the time)."""
    counts[:] = 0
    for i in range(n):
        kind = ints[REC_KIND * SETUP_CHUNK + i]
        c = counts[kind]
        lists[kind * SETUP_CHUNK + c] = i
        counts[kind] = c + 1


#: how far :func:`draw_depth_map` goes (the benchmark's phase profile stops it early)
PHASE_SETUP = 0  # every triangle transformed, snapped and set up (no texel visited)
PHASE_SORT = 1  # + the triangles listed by kind
PHASE_FULL = 2  # + every texel tested and written: the real thing


@nb.njit(inline="always", **JIT_OPTIONS)
def draw_depth_map(corners, matrix, limit, exact_limit, fill_rule, depth, ints, floats, lists, counts, phase):
    """Draw the triangles corners (9, T) (:func:`triangle_corners`) of one light (matrix (3, 4))
    into depth (R, R), SETUP_CHUNK at a time: set them up (:func:`set_up_triangles`, vectorised),
    list them by kind (:func:`list_kinds`), then draw the lists (:func:`draw_window_lists`,
    :func:`draw_box_lists`).  Drawing order does not change a depth map (section 10).
    ``phase`` < PHASE_FULL stops each chunk after that phase and returns a checksum instead
    (for the profile only)."""
    r_map = depth.shape[1]
    flat = depth.reshape(-1)
    lanes = min(VECTOR_LANES, r_map)  # the wide boxes' windows (only maps over 16 texels have wide boxes)
    check = np.int64(0)
    for start in range(0, corners.shape[1], SETUP_CHUNK):
        n = min(SETUP_CHUNK, corners.shape[1] - start)
        set_up_triangles(corners, start, n, matrix, limit, exact_limit, depth.shape[0] - 1, r_map - 1, fill_rule,
                         ints, floats)
        if phase == PHASE_SETUP:
            check += ints[n - 1]
            continue
        list_kinds(ints, n, lists, counts)
        if phase == PHASE_SORT:
            check += counts[KIND_SKIP]
            continue
        draw_window_lists(flat, r_map, ints, floats, lists, counts)
        draw_box_lists(flat, r_map, lanes, ints, floats, lists, counts, corners, start, matrix, limit, fill_rule,
                       depth.shape[0] - 1)
    return check


@nb.njit(inline="always", **JIT_OPTIONS)
def deal_lights(corners, matrices, order, workers, fill_rule, exact_limit, maps, phase, checks):
    """The body of :func:`draw_depth_maps` and :func:`profile_depth_maps` (inlined, so that the
    first compiles with its phase a constant)."""
    limit = GUARD_BAND * maps.shape[1]
    ints = np.empty((workers, INT_RECORD * SETUP_CHUNK), np.int64)
    floats = np.empty((workers, FLOAT_RECORD * SETUP_CHUNK))
    lists = np.empty((workers, N_KINDS * SETUP_CHUNK), np.int32)
    counts = np.empty((workers, N_KINDS), np.int64)
    for w in prange(workers):
        for k in range(w, order.shape[0], workers):
            b = order[k]
            maps[b] = 1.0
            checks[b] = draw_depth_map(corners, matrices[b], limit, exact_limit, fill_rule, maps[b],
                                       ints[w], floats[w], lists[w], counts[w], phase)


@ngjit_parallel
def draw_depth_maps(corners, matrices, order, workers, fill_rule, exact_limit, maps):
    """Orthographic depth maps of the triangles corners (9, T) (:func:`triangle_corners`), one
    per light; see :func:`rasterize_depth_maps`.  Worker w (one per thread,
    :func:`worker_count`) draws the lights order[w], order[w + workers], ... in turn, each map
    serially: dealt out round-robin, so that runs of costly (grazing) lights are shared, with
    its own records (allocated once per call: allocating per light made the threads queue for
    the allocator).  Each worker clears its map to 1 just before drawing it (while it is in
    that core's cache), so maps may arrive uninitialised.  exact_limit: FLOAT_EXACT_SNAP, or
    less to send more triangles down the int64 path (a negative value: all of them; the tests
    compare the two)."""
    deal_lights(corners, matrices, order, workers, fill_rule, exact_limit, maps, PHASE_FULL,
                np.empty(maps.shape[0], np.int64))


@ngjit_parallel
def profile_depth_maps(corners, matrices, order, workers, fill_rule, maps, phase, checks):
    """:func:`draw_depth_maps` stopped after ``phase`` (benchmarks/profile_shadow.py); checks
    (B,) int64 receives each map's checksum of that phase."""
    deal_lights(corners, matrices, order, workers, fill_rule, FLOAT_EXACT_SNAP, maps, phase, checks)
