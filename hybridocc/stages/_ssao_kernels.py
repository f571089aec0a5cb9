"""Numba kernels of the local pass: sample tables, SSAO and the edge-aware filter.

Every kernel (the functions the public wrappers in :mod:`hybridocc.stages.ssao` call, after they have
validated the input) takes C-contiguous arrays and scalars, writes into preallocated outputs
and returns nothing; the helpers they share (view_depth and view_position, from :mod:`._view_kernels`, ...) return values.  All
arithmetic is float64 (no fastmath, so no reordering or contraction); outputs are stored as
float32 (round to nearest).  ``prange`` runs only over image rows, and every pixel is computed
by the same serial code whatever thread runs it, so the bits do not depend on thread count.
The exact algorithm, including operation order, is specified in docs/ssao.md.
"""
import numpy as np
from numba import prange

from .._jit import hash_unit, ngjit, ngjit_parallel
from ._view_kernels import view_depth, view_position

#: hash stream tags (ASCII "SAOK", "SAOR") put in the high 32 bits of the first counter word,
#: so the kernel and rotation draws never share counters with each other or another stage
KERNEL_STREAM = 0x53414F4B << 32
ROTATION_STREAM = 0x53414F52 << 32
#: smallest sample radius (fraction of the SSAO radius): samples nearer the centre than the
#: depth bias can never be found occluded, so they would only dilute every pixel's count
MIN_SAMPLE_RADIUS = 0.1


@ngjit
def draw_in_ball(seed, stream_index, dims, out):
    """Rejection-sample a point of the open unit ``dims``-ball (3 or 4) into ``out[:dims]``.

    Attempt ``a`` uses ``hash_unit(seed, stream_index, a, axis)`` for axis 0..dims-1, mapped to
    [-1, 1) by ``2 u - 1``.  Coordinates are multiples of 2**-23, so the squared norm is exact
    in float64 and the test ``0 < r2 < 1`` is exact.  Returns ``(r2, accepted attempt)``.
    """
    attempt = np.int64(0)  # int64, not a literal: one compiled hash_unit (_jit.hash_unit)
    while True:
        r2 = 0.0
        for axis in range(dims):
            x = 2.0 * hash_unit(seed, stream_index, attempt, axis) - 1.0
            out[axis] = x
            r2 += x * x
        if 0.0 < r2 < 1.0:
            return r2, attempt
        attempt += 1


@ngjit
def generate_sample_kernel(seed, out):
    """Fill ``out`` ((K, 3) float32, K even) with K/2 ball samples and their negatives."""
    half = out.shape[0] // 2
    v = np.empty(4)
    for i in range(half):
        index = KERNEL_STREAM + i
        r2, attempt = draw_in_ball(seed, index, np.int64(3), v)
        u = hash_unit(seed, index, attempt, np.int64(3))  # 4th axis of the accepted attempt
        # radius 0.1 + 0.9 u^2: denser towards the centre (the paper's distance attenuation),
        # but never so near it that the depth bias decides the test
        scale = MIN_SAMPLE_RADIUS + (1.0 - MIN_SAMPLE_RADIUS) * (u * u)
        length = np.sqrt(r2)
        for axis in range(3):
            out[i, axis] = (v[axis] / length) * scale
            out[i + half, axis] = -out[i, axis]  # negation is exact: point symmetry holds bitwise


@ngjit
def generate_dither_rotations(seed, out):
    """Fill ``out`` ((T, T, 3, 3) float32) with one rotation per tile cell; T = 1 -> identity."""
    tile = out.shape[0]
    q = np.empty(4)
    for r in range(tile):
        for c in range(tile):
            if tile == 1:
                q[0], q[1], q[2], q[3] = 1.0, 0.0, 0.0, 0.0  # no dithering: kernel as generated
            else:
                n2, _ = draw_in_ball(seed, ROTATION_STREAM + r * tile + c, np.int64(4), q)
                norm = np.sqrt(n2)
                for k in range(4):
                    q[k] = q[k] / norm
            w, x, y, z = q[0], q[1], q[2], q[3]
            xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
            m = out[r, c]  # the rotation matrix of the unit quaternion (w, x, y, z)
            m[0, 0], m[0, 1], m[0, 2] = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
            m[1, 0], m[1, 1], m[1, 2] = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
            m[2, 0], m[2, 1], m[2, 2] = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)


@ngjit_parallel
def reconstruct_view_positions(depth, near, far, p00, p11, out):
    """``out[r, c] = view_position(r, c, depth[r, c])``; out is (H, W, 3) float32."""
    height, width = depth.shape
    for r in prange(height):
        for c in range(width):
            x, y, z = view_position(r, c, depth[r, c], width, height, p00, p11, near, far)
            out[r, c, 0], out[r, c, 1], out[r, c, 2] = x, y, z


@ngjit
def scale_rotated_kernel(kernel, rotations, radius):
    """Offsets ``radius * (R k)`` for every dither cell and sample: (T, T, K, 3) float64.

    Each component is ``radius * ((R[i,0] k0 + R[i,1] k1) + R[i,2] k2)`` with the float32
    tables widened to float64; tabulated once so the per-pixel loop only adds them to P.
    """
    tile, n = rotations.shape[0], kernel.shape[0]
    offsets = np.empty((tile, tile, n, 3))
    for a in range(tile):
        for b in range(tile):
            rot = rotations[a, b]
            for s in range(n):
                k0, k1, k2 = np.float64(kernel[s, 0]), np.float64(kernel[s, 1]), np.float64(kernel[s, 2])
                for i in range(3):
                    row = np.float64(rot[i, 0]) * k0 + np.float64(rot[i, 1]) * k1 + np.float64(rot[i, 2]) * k2
                    offsets[a, b, s, i] = radius * row
    return offsets


@ngjit
def linearise_depth(depth, near, far, out):
    """``out[r, c] = view_depth(depth[r, c])`` into (H, W) float64 scratch (serial: ~1 ms at VGA).

    Tabulated once per kernel call so the sample and tap loops read a depth instead of dividing.
    """
    for r in range(depth.shape[0]):
        for c in range(depth.shape[1]):
            out[r, c] = view_depth(depth[r, c], near, far)


@ngjit_parallel
def estimate_occlusion(depth, kernel, rotations, near, far, p00, p11, radius, bias, out):
    """Raw SSAO: ``out[r, c] = min(1, 2 (K - hits) / K)``, 1 on background; out (H, W) float32.

    depth (H, W) float32 NDC; kernel (K, 3) float32; rotations (T, T, 3, 3) float32.
    A sample S = P + offset is occluded iff it is at or beyond the near plane, lands on a
    non-background pixel (floor of its window coordinates) and ``bias < d_s - d_buf < radius``.
    """
    height, width = depth.shape
    n, tile = kernel.shape[0], rotations.shape[0]
    offsets = scale_rotated_kernel(kernel, rotations, radius)
    lin = np.empty((height, width))
    linearise_depth(depth, near, far, lin)
    for r in prange(height):
        for c in range(width):
            z = depth[r, c]
            if z == 1.0:
                out[r, c] = 1.0
                continue
            px, py, pz = view_position(r, c, z, width, height, p00, p11, near, far)
            cell = offsets[r % tile, c % tile]
            hits = 0
            for s in range(n):
                sx, sy, ds = px + cell[s, 0], py + cell[s, 1], -(pz + cell[s, 2])
                if not ds >= near:
                    continue  # behind the camera or in front of the near plane: never hidden
                x_win = (p00 * sx / ds + 1.0) * 0.5 * width
                y_win = (1.0 - p11 * sy / ds) * 0.5 * height
                if not (0.0 <= x_win < width and 0.0 <= y_win < height):
                    continue  # off screen: no depth information, counted as unoccluded
                row, col = int(y_win), int(x_win)  # int() of a non-negative float is floor()
                if depth[row, col] == 1.0:
                    continue  # background never occludes
                diff = ds - lin[row, col]
                # lower bound: self-occlusion by the pixel's own surface; upper bound: the
                # range check, occluders far in front of the sphere do not count (no halos)
                if bias < diff < radius:
                    hits += 1
            # 2 (1 - f) with f = hits / K; clamped: a flat or convex surface has hits <= K/2
            out[r, c] = min(2.0 * (n - hits) / n, 1.0)


@ngjit_parallel
def filter_occlusion(ao_raw, depth, taps, near, far, tolerance, out):
    """Edge-aware tent filter: ``out[p] = sum w_q ao[q] / sum w_q`` over the (2h+1)^2 window.

    ``w_q = taps[dy + h] * taps[dx + h]`` if q is inside the image, not background, and
    ``|d_q - d_p| <= tolerance * d_p`` (linear view depths), else 0; sums in row-major tap
    order.  Background -> 1.  ao_raw, depth (H, W) float32; taps (2h+1,) float64 small
    integers; out (H, W) float32.
    """
    height, width = depth.shape
    h = taps.shape[0] // 2
    lin = np.empty((height, width))
    linearise_depth(depth, near, far, lin)
    for r in prange(height):
        for c in range(width):
            if depth[r, c] == 1.0:
                out[r, c] = 1.0
                continue
            dp = lin[r, c]
            limit = tolerance * dp
            acc = 0.0
            wsum = 0.0
            for rr in range(max(r - h, 0), min(r + h + 1, height)):
                wy = taps[rr - r + h]
                for cc in range(max(c - h, 0), min(c + h + 1, width)):
                    if depth[rr, cc] == 1.0 or abs(lin[rr, cc] - dp) > limit:
                        continue  # background or across a depth edge: weight 0
                    w = wy * taps[cc - c + h]
                    acc += w * np.float64(ao_raw[rr, cc])
                    wsum += w
            out[r, c] = acc / wsum  # wsum >= taps[h]^2 > 0: the centre always counts
