"""The rasterizer's shared core: the rules every drawing of triangles follows, for the G-buffer
(:mod:`._gbuffer_kernels`) and for every shadow map (:mod:`._shadow_kernels`).

The contract is docs/rasterization.md; every formula below is written there, in the same
order of operations, so that another implementation (or tests/raster_reference.py, which is
written from that text alone) reproduces the bits.  Shared by both drawings:

* corners in the triangle's *canonical order* (world position, lexicographic), so that no
  result depends on which corner a face lists first or on its winding;
* corners snapped to 1/256 pixel, round half to even; 64-bit integer edge functions at pixel
  centres (+0.5), top-left fill rule; zero-area triangles and pieces draw nothing;
* depth ``z = float32((E0 s0 + E1 s1) + E2 s2)`` with ``s_k = z_k / A``; test LESS, fragments
  of a pixel arrive in triangle index order, so equal depths go to the lower index.
"""
import numpy as np

from .._jit import ngjit

SUBPIXEL_BITS = 8
SUBPIXELS = 1 << SUBPIXEL_BITS  # 256 steps per pixel
HALF_PIXEL = SUBPIXELS // 2  # pixel centres sit at +0.5
GUARD_BAND = 64.0  # after clipping |x|, |y| <= 64 w, i.e. |x_ndc|, |y_ndc| <= 64

FILL_TOP_LEFT = 0  # Direct3D 10+/Vulkan/OpenGL: edges on the top or left of a triangle own their pixels
FILL_BOTTOM_RIGHT = 1  # the mirror rule, for comparisons with rasterizers that use it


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
def depth_at(v0, v1, v2, s0, s1, s2):
    """Section 6: f32((E0 s0 + E1 s1) + E2 s2), the E converted to float64."""
    return np.float32((np.float64(v0) * s0 + np.float64(v1) * s1) + np.float64(v2) * s2)
