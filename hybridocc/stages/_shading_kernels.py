"""Numba kernels of the global pass: position reconstruction, noise texture, light loop.

Contract: :mod:`hybridocc.stages.shading` and docs/spec.md ("Global pass").  Per pixel, the lights
of a batch are visited in index order and added into float64 accumulators, so the sums do not
depend on the batch size or the thread count (rows are the only parallel axis).
"""
import numpy as np
from numba import prange

from .._jit import hash_unit, ngjit, ngjit_parallel
from ._ssao_kernels import view_position

HALF_TEXEL_DIAGONAL = 0.5 * np.sqrt(2.0)  # farthest a point lies from its texel's centre, in texels


@ngjit_parallel
def reconstruct_world(depth, near, far, p00, p11, view_to_world, out):
    """World position of every pixel centre from its NDC depth: out (H, W, 3) float32.

    The view-space point is the local pass's reconstruction (:func:`view_position`: linear
    depth d, then x = x_ndc d / P00, y = y_ndc d / P11, z = -d), taken to world space by the
    (3, 4) camera-to-world matrix, float64, sums left to right.
    """
    height, width = depth.shape
    m = view_to_world
    for row in prange(height):
        for col in range(width):
            x, y, z = view_position(row, col, depth[row, col], width, height, p00, p11, near, far)
            for k in range(3):
                out[row, col, k] = np.float32(((m[k, 0] * x + m[k, 1] * y) + m[k, 2] * z) + m[k, 3])


@ngjit
def flip_towards(n, p, ex, ey, ez, out):
    """out (N, 3) float32: n (N, 3) float64, negated where ``(n . (e - p)) < 0`` (p (N, 3)
    float64, e the eye), the dot product summed left to right."""
    for i in range(n.shape[0]):
        facing = (n[i, 0] * (ex - p[i, 0]) + n[i, 1] * (ey - p[i, 1])) + n[i, 2] * (ez - p[i, 2])
        sign = -1.0 if facing < 0 else 1.0
        for k in range(3):
            out[i, k] = np.float32(sign * n[i, k])


@ngjit
def fill_noise_texture(seed, out):
    """out (S, S, 2) float32: points uniform in the unit disk, by rejection from the hash.

    Texel t = row * S + col tries attempts a = 0, 1, ...: (x, y) = 2 (hash_unit(seed, t, a, k)) - 1
    for k = 0, 1, accepted when x^2 + y^2 < 1.
    """
    size = out.shape[0]
    for t in range(size * size):
        attempt = 0
        while True:
            x = 2.0 * hash_unit(seed, t, attempt, 0) - 1.0
            y = 2.0 * hash_unit(seed, t, attempt, 1) - 1.0
            attempt += 1
            if x * x + y * y < 1.0:
                break
        out[t // size, t % size, 0] = np.float32(x)
        out[t // size, t % size, 1] = np.float32(y)


@ngjit_parallel
def accumulate_lights(position, normal, covered, directions, irradiance, weight, matrices, maps,
                      noise, shifts, noise_radius, bias_texels, texel_size, depth_range,
                      acc_rgb, acc_weight, acc_visible):
    """Add one batch of B lights into the accumulators, each pixel's lights in index order.

    position, normal (H, W, 3) float32 world space, the normal turned towards the camera;
    covered (H, W) bool;
    directions, irradiance (B, 3) float64; weight (B,) float64 luminance of irradiance;
    matrices (B, 3, 4) float64; maps (B, R, R) float32; noise (S, S, 2) float32; shifts (B, 2)
    int64 noise-tile offsets per light (row, col); texel_size, depth_range (B,) float64.
    acc_rgb (H, W, 3), acc_weight, acc_visible (H, W) float64 are updated in place.
    """
    height, width = covered.shape
    n_lights, res = maps.shape[0], maps.shape[1]
    size = noise.shape[0]
    # per light and column: the noise-tile column (col + sc_l) mod S, once per call, not per pixel
    noise_col = np.empty((n_lights, width), np.int64)
    for b in range(n_lights):
        for col in range(width):
            noise_col[b, col] = (col + shifts[b, 1]) % size
    for row in prange(height):
        # the row's covered pixels, their positions and normals in float64, gathered once for
        # all the batch's lights (structure of arrays: no per-light test of uncovered pixels)
        cols = np.empty(width, np.int64)
        pxs, pys, pzs = np.empty(width), np.empty(width), np.empty(width)
        nxs, nys, nzs = np.empty(width), np.empty(width), np.empty(width)
        n_cov = 0
        for col in range(width):
            if covered[row, col]:
                cols[n_cov] = col
                pxs[n_cov], pys[n_cov], pzs[n_cov] = position[row, col, 0], position[row, col, 1], position[row, col, 2]
                nxs[n_cov], nys[n_cov], nzs[n_cov] = normal[row, col, 0], normal[row, col, 1], normal[row, col, 2]
                n_cov += 1
        for b in range(n_lights):
            # the light's constants in locals: loaded once per row, not once per pixel (the
            # compiler cannot keep them in registers itself: the accumulators might alias them)
            m00, m01, m02, m03 = matrices[b, 0, 0], matrices[b, 0, 1], matrices[b, 0, 2], matrices[b, 0, 3]
            m10, m11, m12, m13 = matrices[b, 1, 0], matrices[b, 1, 1], matrices[b, 1, 2], matrices[b, 1, 3]
            m20, m21, m22, m23 = matrices[b, 2, 0], matrices[b, 2, 1], matrices[b, 2, 2], matrices[b, 2, 3]
            dx, dy, dz = directions[b, 0], directions[b, 1], directions[b, 2]
            e0, e1, e2 = irradiance[b, 0], irradiance[b, 1], irradiance[b, 2]
            w_b = weight[b]
            nr = (row + shifts[b, 0]) % size
            for j in range(n_cov):
                col = cols[j]
                px, py, pz = pxs[j], pys[j], pzs[j]
                nx, ny, nz = nxs[j], nys[j], nzs[j]
                cos_l = (nx * dx + ny * dy) + nz * dz
                if cos_l <= 0.0:
                    continue
                xs = ((m00 * px + m01 * py) + m02 * pz) + m03
                ys = ((m10 * px + m11 * py) + m12 * pz) + m13
                zs = ((m20 * px + m21 * py) + m22 * pz) + m23
                nc = noise_col[b, col]
                tx = np.int64(np.floor(xs + noise_radius * np.float64(noise[nr, nc, 0])))
                ty = np.int64(np.floor(ys + noise_radius * np.float64(noise[nr, nc, 1])))
                visible = 1.0
                if 0 <= tx < res and 0 <= ty < res:
                    # the test sits behind the occluder (paper, Fig. 1): a constant part, plus the
                    # depth a plane at this slope gains over the half texel diagonal and the noise
                    cos_b = min(cos_l, 1.0)  # a float32 normal can give c > 1 by rounding: sqrt(<0) = NaN
                    tan_l = np.sqrt(1.0 - cos_b * cos_b) / cos_b
                    bias = texel_size[b] * (bias_texels + (HALF_TEXEL_DIAGONAL + noise_radius) * tan_l) / depth_range[b]
                    if zs - bias > np.float64(maps[b, ty, tx]):
                        visible = 0.0
                acc_rgb[row, col, 0] += e0 * cos_l * visible
                acc_rgb[row, col, 1] += e1 * cos_l * visible
                acc_rgb[row, col, 2] += e2 * cos_l * visible
                acc_weight[row, col] += w_b * cos_l
                acc_visible[row, col] += w_b * cos_l * visible
