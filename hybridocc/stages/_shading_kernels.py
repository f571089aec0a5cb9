"""Numba kernels of the global pass: position reconstruction, noise texture, light loop.

Contract: :mod:`hybridocc.stages.shading` and docs/spec.md ("Global pass").  Per pixel, the lights
of a batch are visited in index order and added into float64 accumulators, so the sums do not
depend on the batch size or the thread count (rows are the only parallel axis).
"""
import numpy as np
from numba import prange

from .._jit import hash_unit, ngjit, ngjit_distinct, ngjit_parallel
from ._view_kernels import view_position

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


@ngjit_parallel
def flip_towards(n, p, ex, ey, ez, out):
    """out (N, 3) float32: n (N, 3), negated where ``(n . (e - p)) < 0`` (p (N, 3), e the eye),
    in float64 (float32 inputs widened per element), the dot product summed left to right;
    rows in parallel (each independent)."""
    for i in prange(n.shape[0]):
        nx, ny, nz = np.float64(n[i, 0]), np.float64(n[i, 1]), np.float64(n[i, 2])
        facing = (nx * (ex - np.float64(p[i, 0])) + ny * (ey - np.float64(p[i, 1]))) + nz * (ez - np.float64(p[i, 2]))
        sign = -1.0 if facing < 0 else 1.0
        out[i, 0], out[i, 1], out[i, 2] = np.float32(sign * nx), np.float32(sign * ny), np.float32(sign * nz)


@ngjit_parallel
def finish_global(albedo, acc_rgb, acc_weight, acc_visible, image, visibility):
    """The global pass's outputs from its sums (:func:`accumulate_lights`): image (H, W, 3)
    float32 = ``(albedo acc_rgb) / pi`` in float64 (albedo (H, W, 3) float32 or float64, widened
    per element); visibility (H, W) float32 = ``acc_visible / acc_weight`` in float64, or 1 where
    ``acc_weight > 0`` fails (no light reaches the pixel).  One pass instead of six array
    operations (each a full-image temporary); rows in parallel (each pixel independent)."""
    height, width = acc_weight.shape
    for row in prange(height):
        for col in range(width):
            for k in range(3):
                image[row, col, k] = np.float32(np.float64(albedo[row, col, k]) * acc_rgb[row, col, k] / np.pi)
            weight = acc_weight[row, col]
            visibility[row, col] = np.float32(acc_visible[row, col] / weight) if weight > 0 else np.float32(1.0)


@ngjit
def fill_noise_texture(seed, out):
    """out (S, S, 2) float32: points uniform in the unit disk, by rejection from the hash.

    Texel t = row * S + col tries attempts a = 0, 1, ...: (x, y) = 2 (hash_unit(seed, t, a, k)) - 1
    for k = 0, 1, accepted when x^2 + y^2 < 1.
    """
    size = out.shape[0]
    for t in range(size * size):
        attempt = np.int64(0)  # int64, not literals: one compiled hash_unit (_jit.hash_unit)
        while True:
            x = 2.0 * hash_unit(seed, t, attempt, np.int64(0)) - 1.0
            y = 2.0 * hash_unit(seed, t, attempt, np.int64(1)) - 1.0
            attempt += 1
            if x * x + y * y < 1.0:
                break
        out[t // size, t % size, 0] = np.float32(x)
        out[t // size, t % size, 1] = np.float32(y)


#: a row's covered pixels in segments of this many: a light that no normal of a segment can
#: face is not looked up there (:func:`face_away`, :func:`facing_runs`)
SEGMENT = 16


@ngjit
def segment_count(n):
    """How many segments n covered pixels make (the last one may be short)."""
    return (n + SEGMENT - 1) // SEGMENT


@ngjit
def bound_segments(n, nx, ny, nz, bounds):
    """bounds (7, ceil(n / SEGMENT)) float64 of the n covered pixels' normals nx, ny, nz (n,):
    per segment the least and the greatest of each component, and 1 where every component is
    finite (0: the segment is always looked up; Numba's min and max would pass over a NaN)."""
    for s in range(segment_count(n)):
        lo_x = lo_y = lo_z = np.inf
        hi_x = hi_y = hi_z = -np.inf
        finite = True
        for j in range(s * SEGMENT, min(n, s * SEGMENT + SEGMENT)):
            x, y, z = nx[j], ny[j], nz[j]
            finite &= np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
            lo_x, lo_y, lo_z = min(lo_x, x), min(lo_y, y), min(lo_z, z)
            hi_x, hi_y, hi_z = max(hi_x, x), max(hi_y, y), max(hi_z, z)
        bounds[0, s], bounds[1, s], bounds[2, s] = lo_x, lo_y, lo_z
        bounds[3, s], bounds[4, s], bounds[5, s] = hi_x, hi_y, hi_z
        bounds[6, s] = 1.0 if finite else 0.0


@ngjit_distinct
def face_away(n_bounds, bounds, directions_t, away):
    """away (B, n_bounds) float64: 1 where every pixel of segment s (:func:`bound_segments`)
    certainly faces away from light b (directions_t (3, >= B): d_b's components as rows), else 0.

    Certainly: every pixel's float64 ``c = (n_x d_x + n_y d_y) + n_z d_z`` is < 0.  The bound
    ``u = (max(lo_x d_x, hi_x d_x) + max(lo_y d_y, hi_y d_y)) + max(lo_z d_z, hi_z d_z)`` is
    computed in the same order, and rounding never reverses an order: each of a pixel's
    rounded products is at most the larger rounded product of its component's bounds, and a
    rounded sum grows with each term, so ``c <= u`` in floating point itself (subnormals and
    overflow included) -- ``u < 0`` proves ``c < 0`` without a margin.  A NaN ``c`` needs an
    infinite product, which makes ``u`` infinite or NaN; non-finite normals (the segment's flag)
    and directions are never left out.  Vectorised across the lights."""
    dx, dy, dz = directions_t[0], directions_t[1], directions_t[2]
    for s in range(n_bounds):
        lo_x, lo_y, lo_z = bounds[0, s], bounds[1, s], bounds[2, s]
        hi_x, hi_y, hi_z = bounds[3, s], bounds[4, s], bounds[5, s]
        finite = bounds[6, s] != 0.0
        for b in range(away.shape[0]):
            upper = ((max(lo_x * dx[b], hi_x * dx[b]) + max(lo_y * dy[b], hi_y * dy[b]))
                     + max(lo_z * dz[b], hi_z * dz[b]))
            sure = finite & np.isfinite(dx[b]) & np.isfinite(dy[b]) & np.isfinite(dz[b])
            away[b, s] = 1.0 if sure & (upper < 0.0) else 0.0


@ngjit
def facing_runs(n, away, runs):
    """The runs of the n covered pixels of a row where some pixel may face the light (away
    (n_bounds,) one light's row of :func:`face_away`): pixels runs[2 r] .. runs[2 r + 1] - 1
    for r below the count returned, neighbouring segments merged into one run."""
    count = np.int64(0)
    for s in range(segment_count(n)):
        if away[s] != 0.0:
            continue
        start, stop = s * SEGMENT, min(n, s * SEGMENT + SEGMENT)
        if count > 0 and runs[2 * count - 1] == start:
            runs[2 * count - 1] = stop
        else:
            runs[2 * count], runs[2 * count + 1] = start, stop
            count += 1
    return count


@ngjit_distinct
def look_up_row(runs, n_runs, px, py, pz, nx, ny, nz, noise_col, noise_row, size, shift, m, d, e, w_b, depth, res,
                noise_radius, bias_texels, texel_size, depth_range, acc_r, acc_g, acc_b, acc_w, acc_v):
    """One light's lookups for a row's covered pixels in the runs j = runs[2 r] .. runs[2 r + 1]
    - 1, r < n_runs (:func:`facing_runs`: every other pixel faces away from the light, and its
    sums stay as they are), added into their accumulators.

    px .. nz (n,) float64 positions and normals; noise_col (n,) int64 each pixel's column mod S;
    noise_row (2 S,) float32 the light's noise-tile row, interleaved x, y; shift its column
    offset in [0, S); m (3, 4) map matrix, d direction, e (3,) irradiance, w_b luminance;
    depth (R * R,) float32 the light's map; acc_r .. acc_v (n,) float64, updated.

    Straight-line code with selects (LLVM vectorises it across pixels; fastmath stays off, so
    each lane does the operations of the scalar expression, in its order).  An unlit pixel
    (c <= 0) keeps its sums: the select, not the arithmetic, skips it.
    """
    m00, m01, m02, m03 = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    m10, m11, m12, m13 = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    m20, m21, m22, m23 = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    dx, dy, dz = d[0], d[1], d[2]
    e0, e1, e2 = e[0], e[1], e[2]
    slope = HALF_TEXEL_DIAGONAL + noise_radius
    res_f = np.float64(res)
    for r in range(n_runs):
        first = np.uint64(runs[2 * r])  # unsigned: no negative-index select per lane
        for i in range(runs[2 * r + 1] - runs[2 * r]):
            j = first + np.uint64(i)
            cos_l = (nx[j] * dx + ny[j] * dy) + nz[j] * dz
            xs = ((m00 * px[j] + m01 * py[j]) + m02 * pz[j]) + m03
            ys = ((m10 * px[j] + m11 * py[j]) + m12 * pz[j]) + m13
            zs = ((m20 * px[j] + m21 * py[j]) + m22 * pz[j]) + m23
            nc = noise_col[j] + shift  # (col + shift) mod S without a division per lane
            nc = nc - size if nc >= size else nc
            # clamped to [-1, R] before the conversion, which changes no texel index or outcome but
            # converts no out-of-range float (a huge noise radius) and no NaN (max(-1, NaN) is -1)
            ox, oy = np.float64(noise_row[np.uint64(2 * nc)]), np.float64(noise_row[np.uint64(2 * nc + 1)])
            tx = np.int64(np.floor(min(max(-1.0, xs + noise_radius * ox), res_f)))
            ty = np.int64(np.floor(min(max(-1.0, ys + noise_radius * oy), res_f)))
            inside = (tx >= 0) & (tx < res) & (ty >= 0) & (ty < res)  # outside the map: lit
            k = np.uint64(ty * res + tx) if inside else np.uint64(0)  # unsigned: no negative-index select
            # the test sits behind the occluder (paper, Fig. 1): a constant part, plus the depth a
            # plane at this slope gains over the half texel diagonal and the noise
            cos_b = min(cos_l, 1.0)  # a float32 normal can give c > 1 by rounding: sqrt(<0) = NaN
            tan_l = np.sqrt(1.0 - cos_b * cos_b) / cos_b
            bias = texel_size * (bias_texels + slope * tan_l) / depth_range
            visible = 0.0 if inside & (zs - bias > np.float64(depth[k])) else 1.0
            unlit = cos_l <= 0.0
            acc_r[j] = acc_r[j] if unlit else acc_r[j] + e0 * cos_l * visible
            acc_g[j] = acc_g[j] if unlit else acc_g[j] + e1 * cos_l * visible
            acc_b[j] = acc_b[j] if unlit else acc_b[j] + e2 * cos_l * visible
            acc_w[j] = acc_w[j] if unlit else acc_w[j] + w_b * cos_l
            acc_v[j] = acc_v[j] if unlit else acc_v[j] + w_b * cos_l * visible


@ngjit_parallel
def accumulate_lights(position, normal, covered, directions, irradiance, weight, matrices, maps,
                      noise, shifts, noise_radius, bias_texels, texel_size, depth_range, workers,
                      acc_rgb, acc_weight, acc_visible):
    """Add one batch of B lights into the accumulators, each pixel's lights in index order.

    position, normal (H, W, 3) float32 world space, the normal turned towards the camera;
    covered (H, W) bool;
    directions, irradiance (B, 3) float64; weight (B,) float64 luminance of irradiance;
    matrices (B, 3, 4) float64; maps (B, R, R) float32; noise (S, S, 2) float32; shifts (B, 2)
    int64 noise-tile offsets per light (row, col); texel_size, depth_range (B,) float64; workers
    >= 1.  acc_rgb (H, W, 3), acc_weight, acc_visible (H, W) float64 are updated in place.  All
    arrays C-contiguous (maps and noise are addressed flat).

    Worker w of ``workers`` (:func:`hybridocc._jit.worker_count` of H) takes rows w,
    w + workers, ...: neighbouring rows, which read neighbouring texels of the same maps, run
    at the same time (the image in two halves ran 1.1-1.2x slower and balanced worse).  Per row
    the covered pixels are gathered once into float64 columns (structure of arrays) with their
    sums, every light of the batch is added by :func:`look_up_row`, and the sums are written
    back; no bit depends on ``workers``.
    """
    height, width = covered.shape
    n_lights, res = maps.shape[0], maps.shape[1]
    size = noise.shape[0]
    n_bounds_max = segment_count(width)
    cols_of = np.empty((workers, width), np.int64)
    noise_cols_of = np.empty((workers, width), np.int64)
    columns_of = np.empty((workers, 11, width))  # allocated once: per row, threads queue for the allocator
    bounds_of = np.empty((workers, 7, n_bounds_max))
    runs_of = np.empty((workers, 2 * n_bounds_max), np.int64)
    away_of = np.empty((workers, n_lights, n_bounds_max))
    directions_t = np.ascontiguousarray(directions.T)
    for w in prange(workers):
        cols, noise_col, columns = cols_of[w], noise_cols_of[w], columns_of[w]
        bounds, runs, away = bounds_of[w], runs_of[w], away_of[w]
        px, py, pz, nx, ny, nz = columns[0], columns[1], columns[2], columns[3], columns[4], columns[5]
        acc_r, acc_g, acc_b, acc_w, acc_v = columns[6], columns[7], columns[8], columns[9], columns[10]
        for row in range(w, height, workers):
            n = np.int64(0)  # not the literal 0, which makes Numba compile look_up_row for it too
            for col in range(width):
                if covered[row, col]:
                    cols[n], noise_col[n] = col, col % size
                    px[n], py[n], pz[n] = position[row, col, 0], position[row, col, 1], position[row, col, 2]
                    nx[n], ny[n], nz[n] = normal[row, col, 0], normal[row, col, 1], normal[row, col, 2]
                    acc_r[n], acc_g[n], acc_b[n] = acc_rgb[row, col, 0], acc_rgb[row, col, 1], acc_rgb[row, col, 2]
                    acc_w[n], acc_v[n] = acc_weight[row, col], acc_visible[row, col]
                    n += 1
            if n == 0:
                continue
            bound_segments(n, nx, ny, nz, bounds)
            face_away(segment_count(n), bounds, directions_t, away)
            for b in range(n_lights):
                n_runs = facing_runs(n, away[b], runs)
                if n_runs == 0:
                    continue
                look_up_row(runs, n_runs, px, py, pz, nx, ny, nz, noise_col,
                            noise[(row + shifts[b, 0]) % size].reshape(-1), size, shifts[b, 1] % size, matrices[b],
                            directions[b], irradiance[b], weight[b], maps[b].reshape(-1), res, noise_radius,
                            bias_texels, texel_size[b], depth_range[b], acc_r, acc_g, acc_b, acc_w, acc_v)
            for j in range(n):
                col = cols[j]
                acc_rgb[row, col, 0], acc_rgb[row, col, 1], acc_rgb[row, col, 2] = acc_r[j], acc_g[j], acc_b[j]
                acc_weight[row, col], acc_visible[row, col] = acc_w[j], acc_v[j]
