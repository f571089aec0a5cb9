"""Numba kernels of the rasterizer: one core for the G-buffer and every shadow map.

The contract is docs/rasterization.md; every formula below is written there, in the same
order of operations, so that another implementation (or tests/raster_reference.py, which is
written from that text alone) reproduces the bits.  In short:

* corners in the triangle's *canonical order* (world position, lexicographic), so that no
  result depends on which corner a face lists first or on its winding;
* G-buffer: Sutherland-Hodgman clipping in homogeneous space (near, far, guard band), the
  clipped polygon fanned from its first corner;
* corners snapped to 1/256 pixel, round half to even; 64-bit integer edge functions at pixel
  centres (+0.5), top-left fill rule; zero-area triangles and pieces draw nothing;
* depth ``z = float32((E0 s0 + E1 s1) + E2 s2)`` with ``s_k = z_k / A``; test LESS, fragments
  of a pixel arrive in triangle index order, so equal depths go to the lower index;
* perspective-correct weights ``b_k = (sum_j E_j q_j beta_jk) / (sum_j E_j q_j)`` of the
  original triangle's canonical corners, attributes interpolated from them in canonical order;
* the G-buffer is drawn in screen tiles in parallel (each tile draws its triangles in index
  order, so the buffers do not depend on the tile size or the thread count); shadow maps are
  parallel over lights.
"""
import numba as nb
import numpy as np
from numba import prange

from .._jit import JIT_OPTIONS, ngjit, ngjit_distinct, ngjit_parallel, worker_count
from ..errors import ParameterError

SUBPIXEL_BITS = 8
SUBPIXELS = 1 << SUBPIXEL_BITS  # 256 steps per pixel
HALF_PIXEL = SUBPIXELS // 2  # pixel centres sit at +0.5
GUARD_BAND = 64.0  # after clipping |x|, |y| <= 64 w, i.e. |x_ndc|, |y_ndc| <= 64
NDC_LIMIT = 65.0  # hard guard on clipped corners (round-off): beyond it the triangle is dropped

FILL_TOP_LEFT = 0  # Direct3D 10+/Vulkan/OpenGL: edges on the top or left of a triangle own their pixels
FILL_BOTTOM_RIGHT = 1  # the mirror rule, for comparisons with rasterizers that use it

KIND_NONE = 0  # draws nothing: coincident corners, rejected, or zero snapped area
KIND_WHOLE = 1  # every corner inside every clip plane: drawn from its snapped vertices
KIND_CLIPPED = 2  # crosses a clip plane: drawn as the fan of its clipped polygon

N_PLANES = 6  # near z >= 0, far z <= w, x >= -g w, x <= g w, y >= -g w, y <= g w
POLY_COLUMNS = 7  # clipped-polygon corner: x, y, z, w (clip space), beta0, beta1, beta2
POLY_CAPACITY = 48  # a convex triangle clipped by 6 planes has <= 9 corners; room for round-off

#: the default G-buffer tile side in pixels (benchmarks/bench_raster.py)
DEFAULT_TILE_SIZE = 64


# --------------------------------------------------------------------------- shared core

@ngjit
def snap(value):
    """Window coordinate (pixels, float64) -> int64 fixed point with 8 fractional bits.

    ``rint(value * 256)``: the product is exact (a power of two), and ``rint`` rounds to the
    nearest integer, halves to even (IEEE roundToIntegralTiesToEven) -- exact, no double rounding.
    """
    return np.int64(np.rint(value * SUBPIXELS))


@ngjit
def owns_edge(dx, dy, fill_rule):
    """Whether an edge with direction (dx, dy) (y down, triangle on its right) owns pixels on it.

    With positive area orientation, a *top* edge is horizontal and runs in +x, a *left* edge
    runs up (dy < 0).  Written with bitwise operators, so it compiles without branches.
    """
    top_left = (dy < 0) | ((dy == 0) & (dx > 0))
    return top_left ^ (fill_rule != FILL_TOP_LEFT)


@ngjit
def edge_setup(xa, ya, xb, yb, cx, cy, fill_rule):
    """Edge a->b: (step per column, step per row, value at the centre (cx, cy), ownership bias).

    The value is ``E_ab(P) = (Xb - Xa)(Py - Ya) - (Yb - Ya)(Px - Xa)``; a centre is inside the edge
    when ``E >= bias`` (bias 0 on an owned edge, 1 otherwise: E == 0 counts only there).
    """
    dx, dy = xb - xa, yb - ya
    bias = np.int64(1) - np.int64(owns_edge(dx, dy, fill_rule))
    return -dy * SUBPIXELS, dx * SUBPIXELS, dx * (cy - ya) - dy * (cx - xa), bias


@ngjit
def pixel_span(lo, hi, first, last):
    """First and last pixel index whose centre c * 256 + 128 lies in [lo, hi], clamped to
    [first, last]."""
    # arithmetic shifts are floor divisions by 256 (and much cheaper than 64-bit division)
    return max(first, -((HALF_PIXEL - lo) >> SUBPIXEL_BITS)), min(last, (hi - HALF_PIXEL) >> SUBPIXEL_BITS)


@ngjit
def precedes(xa, ya, za, a, xb, yb, zb, b):
    """Canonical corner order: world position (x, y, z) lexicographic, then vertex index.

    Scalars only (no array argument per call) and bitwise operators (no branches: the outcomes
    are random)."""
    return (xa < xb) | ((xa == xb) & ((ya < yb) | ((ya == yb) & ((za < zb) | ((za == zb) & (a < b))))))


@ngjit
def sort_corners(a, xa, ya, za, b, xb, yb, zb, c, xc, yc, zc):
    """Three corners (index, world position) in canonical order: (c0, c1, c2, odd, coincident).

    ``odd``: the sort is an odd permutation of the given order (the winding is reversed);
    ``coincident``: two corners share a world position (the triangle draws nothing).  A
    three-element sorting network whose swaps are selects; scalars only."""
    s0 = precedes(xb, yb, zb, b, xa, ya, za, a)
    a, xa, ya, za, b, xb, yb, zb = (b, xb, yb, zb, a, xa, ya, za) if s0 else (a, xa, ya, za, b, xb, yb, zb)
    s1 = precedes(xc, yc, zc, c, xb, yb, zb, b)
    b, xb, yb, zb, c, xc, yc, zc = (c, xc, yc, zc, b, xb, yb, zb) if s1 else (b, xb, yb, zb, c, xc, yc, zc)
    s2 = precedes(xb, yb, zb, b, xa, ya, za, a)
    a, xa, ya, za, b, xb, yb, zb = (b, xb, yb, zb, a, xa, ya, za) if s2 else (a, xa, ya, za, b, xb, yb, zb)
    coincident = ((xa == xb) & (ya == yb) & (za == zb)) | ((xb == xc) & (yb == yc) & (zb == zc))
    return a, b, c, s0 ^ s1 ^ s2, coincident


@ngjit
def canonical_faces(vertices, faces, canon, odd):
    """Every face's corners in canonical order: canon (F, 3) int32, with -1 in column 0 where two
    corners share a world position; odd (F,) bool (see :func:`sort_corners`).

    Serial: a few milliseconds for 100k faces, and one parallel region less to wake the
    worker threads for (which can cost more than that on a busy machine)."""
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        c0, c1, c2, o, coincident = sort_corners(a, vertices[a, 0], vertices[a, 1], vertices[a, 2],
                                                 b, vertices[b, 0], vertices[b, 1], vertices[b, 2],
                                                 c, vertices[c, 0], vertices[c, 1], vertices[c, 2])
        canon[t, 0] = -1 if coincident else c0
        canon[t, 1] = c1
        canon[t, 2] = c2
        odd[t] = o


@ngjit
def affine(m0, m1, m2, m3, x, y, z):
    """One matrix row applied to (x, y, z, 1): ((m0 x + m1 y) + m2 z) + m3, float64, no FMA.

    The row is passed as scalars: kernels load their matrix once, not per vertex (an array
    argument per call costs reference-count updates, which the threads would contend for)."""
    return ((m0 * x + m1 * y) + m2 * z) + m3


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


@ngjit
def depth_at(v0, v1, v2, s0, s1, s2):
    """Section 6: f32((E0 s0 + E1 s1) + E2 s2), the E converted to float64."""
    return np.float32((np.float64(v0) * s0 + np.float64(v1) * s1) + np.float64(v2) * s2)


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


def rasterize_depth_maps(vertices, faces, matrices, fill_rule, maps, exact_limit=FLOAT_EXACT_SNAP):
    """Orthographic depth maps, one per light, lights in parallel (each map drawn serially).

    vertices (V, 3) float32, faces (F, 3) int32, matrices (B, 3, 4) float64 world ->
    (x_texel, y_texel, depth); maps (B, R, R) float32, cleared to 1 by the kernel.  No clipping:
    a triangle with a corner outside |x|, |y| <= 64 R (never, for frames fitted to the scene)
    is dropped, which keeps every edge function inside int64.  (Callers drawing several
    batches of one scene call :func:`drawable_triangles` and :func:`triangle_corners` once and
    :func:`draw_depth_maps` per batch.)
    """
    if not maps.flags.c_contiguous:  # the vector rows address each map as R x R contiguous texels
        raise ParameterError("shadow maps must be one C-contiguous (B, R, R) float32 array")
    n = maps.shape[0]
    corners = triangle_corners(vertices, drawable_triangles(vertices, faces))
    draw_depth_maps(corners, np.ascontiguousarray(matrices, np.float64), np.arange(n), worker_count(n), fill_rule,
                    float(exact_limit), maps)


# --------------------------------------------------------------------------- G-buffer

@ngjit
def plane_distance(p, x, y, z, w):
    """Signed distance of a clip-space point to clip plane p (inside when >= 0)."""
    if p == 0:
        return z  # near: z >= 0
    if p == 1:
        return w - z  # far: z <= w
    if p == 2:
        return x + GUARD_BAND * w  # x >= -g w
    if p == 3:
        return GUARD_BAND * w - x  # x <= g w
    if p == 4:
        return y + GUARD_BAND * w  # y >= -g w
    return GUARD_BAND * w - y  # y <= g w


@ngjit
def outside_mask(x, y, z, w):
    """Bit p set when the point lies outside clip plane p."""
    mask = 0
    for p in range(N_PLANES):
        if not plane_distance(p, x, y, z, w) >= 0:  # nan counts as outside
            mask |= 1 << p
    return mask


@ngjit
def window_x(x, w, width):
    """x_win = (x / w + 1) * (W / 2), float64."""
    return (x / w + 1.0) * (0.5 * width)


@ngjit
def window_y(y, w, height):
    """y_win = (1 - y / w) * (H / 2), float64: rows go down."""
    return (1.0 - y / w) * (0.5 * height)


@ngjit
def clip_against(poly, count, p, out):
    """Clip the polygon poly[:count] against plane p (Sutherland-Hodgman) into out; new count.

    Rows are (x, y, z, w, beta0, beta1, beta2).  On a crossing edge the new corner is
    interpolated from the inside corner I towards the outside one O, ``t = d_I / (d_I - d_O)``,
    ``p = I + t (O - I)`` per column, and then put exactly on the plane (near: z = 0; far:
    z = w; guard band: x or y = -+64 w), so the result does not depend on which way round the
    edge was walked and every corner satisfies the plane exactly.
    """
    n = 0
    for i in range(count):
        j = i + 1 if i + 1 < count else 0
        da = plane_distance(p, poly[i, 0], poly[i, 1], poly[i, 2], poly[i, 3])
        db = plane_distance(p, poly[j, 0], poly[j, 1], poly[j, 2], poly[j, 3])
        if da >= 0:
            if n < POLY_CAPACITY:
                for c in range(POLY_COLUMNS):
                    out[n, c] = poly[i, c]
            n += 1
        if (da >= 0) != (db >= 0):
            if da >= 0:
                ii, oo, di, do = i, j, da, db
            else:
                ii, oo, di, do = j, i, db, da
            t = di / (di - do)
            if n < POLY_CAPACITY:
                for c in range(POLY_COLUMNS):
                    out[n, c] = poly[ii, c] + t * (poly[oo, c] - poly[ii, c])
                w = out[n, 3]
                if p == 0:
                    out[n, 2] = 0.0
                elif p == 1:
                    out[n, 2] = w
                elif p == 2:
                    out[n, 0] = -(GUARD_BAND * w)
                elif p == 3:
                    out[n, 0] = GUARD_BAND * w
                elif p == 4:
                    out[n, 1] = -(GUARD_BAND * w)
                else:
                    out[n, 1] = GUARD_BAND * w
            n += 1
    return n


@ngjit
def clip_triangle(clip, c0, c1, c2, mask, poly, scratch):
    """Clip the triangle (c0, c1, c2) (canonical order; clip (V, 4)) against the planes in
    ``mask`` (the OR of its corners' outside masks), in plane order; result in poly, returns the
    corner count (0 when fewer than 3 corners remain, or a corner has w <= 0, or the polygon
    outgrew POLY_CAPACITY, which a convex polygon cannot)."""
    corners = (c0, c1, c2)
    for k in range(3):
        for c in range(4):
            poly[k, c] = clip[corners[k], c]
        for c in range(3):
            poly[k, 4 + c] = 1.0 if c == k else 0.0
    count = np.int64(3)  # not the literal 3, which makes Numba compile clip_against for it too
    for p in range(N_PLANES):
        if mask & (1 << p):
            count = clip_against(poly, count, p, scratch)
            if count > POLY_CAPACITY:
                return 0
            for k in range(count):
                for c in range(POLY_COLUMNS):
                    poly[k, c] = scratch[k, c]
            if count < 3:
                return 0
    for k in range(count):
        if not poly[k, 3] > 0:
            return 0
    return count


@ngjit
def project_polygon(poly, count, width, height, px, py, pz, pq):
    """Snapped window coordinates, NDC depth z / w and q = 1 / w of each polygon corner.

    Returns False when a corner's |x / w| or |y / w| exceeds NDC_LIMIT (or is NaN): the hard
    guard that keeps every edge function inside int64 whatever the round-off of clipping.
    """
    for k in range(count):
        w = poly[k, 3]
        xn = poly[k, 0] / w
        yn = poly[k, 1] / w
        if not (abs(xn) <= NDC_LIMIT and abs(yn) <= NDC_LIMIT):
            return False
        px[k] = snap((xn + 1.0) * (0.5 * width))
        py[k] = snap((1.0 - yn) * (0.5 * height))
        pz[k] = poly[k, 2] / w
        pq[k] = 1.0 / w
    return True


@ngjit
def polygon_setup(px, py, count):
    """(doubled signed area by the shoelace formula, any fan piece of non-zero area,
    min x, max x, min y, max y) of a snapped polygon, all exact int64."""
    area = np.int64(0)
    any_piece = False
    for k in range(count):
        m = k + 1 if k + 1 < count else 0
        area += px[k] * py[m] - px[m] * py[k]
    for k in range(1, count - 1):
        m = k + 1
        if (px[k] - px[0]) * (py[m] - py[0]) - (py[k] - py[0]) * (px[m] - px[0]) != 0:
            any_piece = True
    x_lo, x_hi, y_lo, y_hi = px[0], px[0], py[0], py[0]
    for k in range(1, count):
        x_lo, x_hi = min(x_lo, px[k]), max(x_hi, px[k])
        y_lo, y_hi = min(y_lo, py[k]), max(y_hi, py[k])
    return area, any_piece, x_lo, x_hi, y_lo, y_hi


@ngjit_parallel
def rasterize_gbuffer(vertices, faces, attributes, view_projection, fill_rule, tile_size,
                      depth, tri_id, bary, front, attr_out):
    """G-buffer: every triangle through ``view_projection``, tiles in parallel.

    vertices (V, 3) float32, faces (F, 3) int32, attributes (V, C) float32 (C may be 0),
    view_projection (4, 4) float64, tile_size (pixels; <= 0: one tile, drawn serially).
    Outputs, cleared by the caller: depth (H, W) float32 (1.0), tri_id (H, W) int32 (-1);
    written on covered pixels: bary (H, W, 2) float32 weights of the face's corners 1 and 2,
    front (H, W) bool, attr_out (H, W, C) float32 interpolated attributes.

    Three parallel regions: the per-vertex transform, the per-triangle set-up (canonical
    order, clipping, bounding box), then the tiles, each drawing its triangles in index order
    and then resolving its pixels (facing, barycentrics, attributes).  Every vertex, triangle
    and tile writes only its own entries.
    """
    height, width = depth.shape
    nv, nf = vertices.shape[0], faces.shape[0]
    # 1. per vertex: clip coordinates, outside mask; window position of vertices inside all planes
    clip = np.empty((nv, 4))
    mask = np.empty(nv, np.int32)
    sx = np.zeros(nv, np.int64)
    sy = np.zeros(nv, np.int64)
    sz = np.zeros(nv)
    sq = np.zeros(nv)
    m = view_projection
    m00, m01, m02, m03, m10, m11, m12, m13 = m[0, 0], m[0, 1], m[0, 2], m[0, 3], m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    m20, m21, m22, m23, m30, m31, m32, m33 = m[2, 0], m[2, 1], m[2, 2], m[2, 3], m[3, 0], m[3, 1], m[3, 2], m[3, 3]
    for i in prange(nv):  # each vertex independent
        x, y, z = np.float64(vertices[i, 0]), np.float64(vertices[i, 1]), np.float64(vertices[i, 2])
        cx = affine(m00, m01, m02, m03, x, y, z)
        cy = affine(m10, m11, m12, m13, x, y, z)
        cz = affine(m20, m21, m22, m23, x, y, z)
        cw = affine(m30, m31, m32, m33, x, y, z)
        clip[i, 0], clip[i, 1], clip[i, 2], clip[i, 3] = cx, cy, cz, cw
        bits = outside_mask(cx, cy, cz, cw)
        if bits == 0 and not cw > 0:
            bits = 1  # w <= 0 with 0 <= z <= w: only the point (0, 0, 0, 0); treated as outside near
        mask[i] = bits
        if bits == 0:
            sx[i] = snap(window_x(cx, cw, width))
            sy[i] = snap(window_y(cy, cw, height))
            sz[i] = cz / cw
            sq[i] = 1.0 / cw
    # 2. per triangle: canonical corners, kind, facing, the range of tiles its box touches
    side = tile_size if tile_size > 0 else max(width, height)
    ntx = (width + side - 1) // side
    nty = (height + side - 1) // side
    canon = np.empty((nf, 3), np.int32)
    kind = np.zeros(nf, np.int8)
    facing = np.zeros(nf, np.bool_)
    tiles = np.empty((nf, 4), np.int64)  # first and last tile row, first and last tile column
    for t in prange(nf):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        c0, c1, c2, odd, coincident = sort_corners(a, vertices[a, 0], vertices[a, 1], vertices[a, 2],
                                                   b, vertices[b, 0], vertices[b, 1], vertices[b, 2],
                                                   c, vertices[c, 0], vertices[c, 1], vertices[c, 2])
        canon[t, 0], canon[t, 1], canon[t, 2] = c0, c1, c2
        if coincident:
            continue
        m_or = mask[c0] | mask[c1] | mask[c2]
        if mask[c0] & mask[c1] & mask[c2]:
            continue  # all corners outside one plane
        if m_or == 0:
            x0, y0, x1, y1, x2, y2 = sx[c0], sy[c0], sx[c1], sy[c1], sx[c2], sy[c2]
            area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
            if area == 0:
                continue
            x_lo, x_hi = min(x0, x1, x2), max(x0, x1, x2)
            y_lo, y_hi = min(y0, y1, y2), max(y0, y1, y2)
            k = KIND_WHOLE
        else:
            poly = np.empty((POLY_CAPACITY, POLY_COLUMNS))
            scratch = np.empty((POLY_CAPACITY, POLY_COLUMNS))
            count = clip_triangle(clip, c0, c1, c2, m_or, poly, scratch)
            if count < 3:
                continue
            px = np.empty(count, np.int64)
            py = np.empty(count, np.int64)
            pz = np.empty(count)
            pq = np.empty(count)
            if not project_polygon(poly, count, width, height, px, py, pz, pq):
                continue
            area, any_piece, x_lo, x_hi, y_lo, y_hi = polygon_setup(px, py, count)
            if not any_piece:
                continue
            k = KIND_CLIPPED
        col0, col1 = pixel_span(x_lo, x_hi, np.int64(0), width - 1)
        row0, row1 = pixel_span(y_lo, y_hi, np.int64(0), height - 1)
        if col0 > col1 or row0 > row1:
            continue
        kind[t] = k
        facing[t] = (area > 0) if odd else (area < 0)  # face-order area < 0: counter-clockwise in NDC
        tiles[t, 0], tiles[t, 1], tiles[t, 2], tiles[t, 3] = row0 // side, row1 // side, col0 // side, col1 // side
    # 3. bin the triangles into tiles, in index order
    n_tiles = ntx * nty
    start = np.zeros(n_tiles + 1, np.int64)
    for t in range(nf):
        if kind[t] != KIND_NONE:
            for ty in range(tiles[t, 0], tiles[t, 1] + 1):
                for tx in range(tiles[t, 2], tiles[t, 3] + 1):
                    start[ty * ntx + tx + 1] += 1
    for i in range(n_tiles):
        start[i + 1] += start[i]
    fill = start[:n_tiles].copy()
    lists = np.empty(start[n_tiles], np.int32)
    for t in range(nf):
        if kind[t] != KIND_NONE:
            for ty in range(tiles[t, 0], tiles[t, 1] + 1):
                for tx in range(tiles[t, 2], tiles[t, 3] + 1):
                    lists[fill[ty * ntx + tx]] = t
                    fill[ty * ntx + tx] += 1
    # 4. draw: tiles in parallel, each tile its triangles in index order.  The piece loop is
    # written out here (no helper taking the output arrays per triangle: passing an array
    # costs reference-count updates, which the threads would contend for)
    n_attr = attributes.shape[1]
    for i in prange(n_tiles):
        ty, tx = i // ntx, i % ntx
        row_lo, col_lo = ty * side, tx * side
        row_hi, col_hi = min(row_lo + side, height) - 1, min(col_lo + side, width) - 1
        # the perspective-correct canonical weights of the fragment each pixel holds
        weights = np.empty((row_hi - row_lo + 1, col_hi - col_lo + 1, 3))
        poly = np.empty((POLY_CAPACITY, POLY_COLUMNS))
        scratch = np.empty((POLY_CAPACITY, POLY_COLUMNS))
        px = np.empty(POLY_CAPACITY, np.int64)
        py = np.empty(POLY_CAPACITY, np.int64)
        pz = np.empty(POLY_CAPACITY)
        pq = np.empty(POLY_CAPACITY)
        for j in range(start[i], start[i + 1]):
            t = lists[j]
            c0, c1, c2 = canon[t, 0], canon[t, 1], canon[t, 2]
            whole = kind[t] == KIND_WHOLE
            n_pieces = 1
            if not whole:
                count = clip_triangle(clip, c0, c1, c2, mask[c0] | mask[c1] | mask[c2], poly, scratch)
                project_polygon(poly, count, width, height, px, py, pz, pq)
                n_pieces = count - 2
            for piece in range(n_pieces):
                # the piece's corners: the triangle's own, or the fan (0, piece + 1, piece + 2)
                if whole:
                    x0, y0, z0, q0, b00, b01, b02 = sx[c0], sy[c0], sz[c0], sq[c0], 1.0, 0.0, 0.0
                    x1, y1, z1, q1, b10, b11, b12 = sx[c1], sy[c1], sz[c1], sq[c1], 0.0, 1.0, 0.0
                    x2, y2, z2, q2, b20, b21, b22 = sx[c2], sy[c2], sz[c2], sq[c2], 0.0, 0.0, 1.0
                else:
                    k1, k2 = piece + 1, piece + 2
                    x0, y0, z0, q0, b00, b01, b02 = px[0], py[0], pz[0], pq[0], poly[0, 4], poly[0, 5], poly[0, 6]
                    x1, y1, z1, q1 = px[k1], py[k1], pz[k1], pq[k1]
                    b10, b11, b12 = poly[k1, 4], poly[k1, 5], poly[k1, 6]
                    x2, y2, z2, q2 = px[k2], py[k2], pz[k2], pq[k2]
                    b20, b21, b22 = poly[k2, 4], poly[k2, 5], poly[k2, 6]
                area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
                if area == 0:
                    continue
                if area < 0:  # orient so that the area is positive: swap corners 1 and 2
                    x1, y1, z1, q1, b10, b11, b12, x2, y2, z2, q2, b20, b21, b22 = \
                        x2, y2, z2, q2, b20, b21, b22, x1, y1, z1, q1, b10, b11, b12
                    area = -area
                col0, col1 = pixel_span(min(x0, x1, x2), max(x0, x1, x2), col_lo, col_hi)
                row0, row1 = pixel_span(min(y0, y1, y2), max(y0, y1, y2), row_lo, row_hi)
                if col0 > col1 or row0 > row1:
                    continue
                cx = np.int64(col0) * SUBPIXELS + HALF_PIXEL
                cy = np.int64(row0) * SUBPIXELS + HALF_PIXEL
                a0, s_row0, r0, o0 = edge_setup(x1, y1, x2, y2, cx, cy, fill_rule)  # opposite corner 0
                a1, s_row1, r1, o1 = edge_setup(x2, y2, x0, y0, cx, cy, fill_rule)
                a2, s_row2, r2, o2 = edge_setup(x0, y0, x1, y1, cx, cy, fill_rule)
                fa = np.float64(area)
                s0, s1, s2 = z0 / fa, z1 / fa, z2 / fa
                for row in range(row0, row1 + 1):
                    v0, v1, v2 = r0, r1, r2
                    for col in range(col0, col1 + 1):
                        if v0 >= o0 and v1 >= o1 and v2 >= o2:
                            z = depth_at(v0, v1, v2, s0, s1, s2)
                            if z < depth[row, col]:
                                e0, e1, e2 = np.float64(v0), np.float64(v1), np.float64(v2)
                                w0, w1, w2 = e0 * q0, e1 * q1, e2 * q2
                                total = (w0 + w1) + w2
                                depth[row, col] = z
                                tri_id[row, col] = t
                                weights[row - row_lo, col - col_lo, 0] = ((w0 * b00 + w1 * b10) + w2 * b20) / total
                                weights[row - row_lo, col - col_lo, 1] = ((w0 * b01 + w1 * b11) + w2 * b21) / total
                                weights[row - row_lo, col - col_lo, 2] = ((w0 * b02 + w1 * b12) + w2 * b22) / total
                        v0 += a0
                        v1 += a1
                        v2 += a2
                    r0 += s_row0
                    r1 += s_row1
                    r2 += s_row2
        # 5. resolve the tile: facing, face-order barycentrics, attributes in canonical order
        for row in range(row_lo, row_hi + 1):
            for col in range(col_lo, col_hi + 1):
                t = tri_id[row, col]
                if t < 0:
                    continue
                c0, c1, c2 = canon[t, 0], canon[t, 1], canon[t, 2]
                w0 = weights[row - row_lo, col - col_lo, 0]
                w1 = weights[row - row_lo, col - col_lo, 1]
                w2 = weights[row - row_lo, col - col_lo, 2]
                front[row, col] = facing[t]
                for j in range(2):
                    v = faces[t, j + 1]
                    bary[row, col, j] = np.float32(w0 if v == c0 else (w1 if v == c1 else w2))
                for a in range(n_attr):
                    attr_out[row, col, a] = np.float32((w0 * np.float64(attributes[c0, a])
                                                        + w1 * np.float64(attributes[c1, a]))
                                                       + w2 * np.float64(attributes[c2, a]))


@nb.njit(inline="always", **JIT_OPTIONS)
def unit_row(v, out, i):
    """out[i] = v[i] (its first 3 values) over their length ``sqrt((x^2 + y^2) + z^2)`` in
    float64, rounded to float32; 0 where the length is 0."""
    x, y, z = np.float64(v[i, 0]), np.float64(v[i, 1]), np.float64(v[i, 2])
    length = np.sqrt((x * x + y * y) + z * z)
    ok = length > 0
    out[i, 0] = np.float32(x / length) if ok else 0.0
    out[i, 1] = np.float32(y / length) if ok else 0.0
    out[i, 2] = np.float32(z / length) if ok else 0.0


@ngjit
def normalize_rows(v, out):
    """out (N, 3) float32: each row of v (N, 3) float32 or float64 over its length
    (:func:`unit_row`)."""
    for i in range(v.shape[0]):
        unit_row(v, out, i)


@ngjit_parallel
def split_attributes(attr, normal, albedo):
    """The G-buffer's interpolated attributes attr (N, 3 + A) float32 into normal (N, 3) float32,
    the first three over their length (:func:`unit_row`), and albedo (N, A) float32, the rest
    as they are: one pass instead of two copies and a normalisation; rows in parallel."""
    for i in prange(attr.shape[0]):
        unit_row(attr, normal, i)
        for a in range(albedo.shape[1]):
            albedo[i, a] = attr[i, 3 + a]
