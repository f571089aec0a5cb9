"""An independent SSAO + edge-aware filter in plain NumPy, fed from ``hybridocc export`` files.

This module stands for "another project": it does not import hybridocc.  It reads the export
directory with ``json`` and ``numpy.load`` only, and implements docs/ssao.md sections 5-7
vectorised over the image (one pass per kernel sample / filter tap), the way a compute shader
would run one thread per pixel.

``precision=np.float64`` follows the specification's arithmetic exactly and is expected to give
hybridocc's bits; ``precision=np.float32`` does every operation in float32, as a typical
shader would, and is expected to differ in a few samples (see test_against_hybridocc.py).
"""
import json
from pathlib import Path

import numpy as np


def load_inputs(export_dir):
    """What the SSAO pass needs, from an export directory: tables, depth and parameters."""
    export_dir = Path(export_dir)
    index = json.loads((export_dir / "oracle.json").read_text())
    params = index["parameters"]

    def load(name):
        return np.load(export_dir / index["arrays"][name]["npy"])

    return {
        "depth": load("output_depth"),  # (H, W) float32 NDC depth, 1.0 = background
        "kernel": load("ssao_kernel"),  # (K, 3) float32
        "rotations": load("ssao_rotations"),  # (T, T, 3, 3) float32
        "taps": load("ssao_filter_taps"),  # (2 (T // 2) + 1,) float64
        "near": params["camera"]["near"], "far": params["camera"]["far"],
        "p00": params["camera"]["p00"], "p11": params["camera"]["p11"],
        "radius": params["ssao"]["radius"], "bias": params["ssao"]["bias"],
        "depth_tolerance": params["ssao"]["depth_tolerance"],
    }


def _linear_depth(z, near, far, f):
    """View depth d = n f / (f - z (f - n)); the background (z == 1) is pinned to far."""
    z = z.astype(f)
    d = f(near) * f(far) / (f(far) - z * (f(far) - f(near)))
    return np.where(z == 1, f(far), d).astype(f)


def ssao(inputs, *, precision=np.float64):
    """Raw dithered ambient occlusion ``ao_raw`` (H, W) float32 (docs/ssao.md sections 5, 6)."""
    f = precision
    depth = inputs["depth"]
    kernel, rotations = inputs["kernel"].astype(f), inputs["rotations"].astype(f)
    near, far, p00, p11 = (f(inputs[k]) for k in ("near", "far", "p00", "p11"))
    radius, bias = f(inputs["radius"]), f(inputs["bias"])
    h, w = depth.shape
    n, tile = len(kernel), rotations.shape[0]
    rows, cols = np.mgrid[0:h, 0:w]
    lin = _linear_depth(depth, near, far, f)
    x_ndc = (f(2) * (cols + f(0.5)).astype(f)) / f(w) - f(1)
    y_ndc = f(1) - (f(2) * (rows + f(0.5)).astype(f)) / f(h)
    px, py, pz = (x_ndc * lin) / p00, (y_ndc * lin) / p11, -lin
    # radius * (R k) per dither cell and sample, sums left to right: (T, T, K, 3)
    offsets = radius * ((rotations[:, :, None, :, 0] * kernel[None, None, :, None, 0]
                         + rotations[:, :, None, :, 1] * kernel[None, None, :, None, 1])
                        + rotations[:, :, None, :, 2] * kernel[None, None, :, None, 2])
    cell = offsets[rows % tile, cols % tile]  # (H, W, K, 3)
    hits = np.zeros((h, w), np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        for s in range(n):
            sx, sy = px + cell[:, :, s, 0], py + cell[:, :, s, 1]
            ds = -(pz + cell[:, :, s, 2])
            x_win = ((p00 * sx) / ds + f(1)) * f(0.5) * f(w)
            y_win = (f(1) - (p11 * sy) / ds) * f(0.5) * f(h)
            on = (ds >= near) & (x_win >= 0) & (x_win < w) & (y_win >= 0) & (y_win < h)
            r = np.where(on, y_win, 0).astype(np.int64)  # floor of a non-negative value
            c = np.where(on, x_win, 0).astype(np.int64)
            diff = ds - lin[r, c]
            hits += on & (depth[r, c] != 1) & (bias < diff) & (diff < radius)
    ao = np.minimum((f(2) * (n - hits).astype(f)) / f(n), f(1)).astype(np.float32)
    ao[depth == 1] = 1
    return ao


def filter_ao(ao_raw, inputs, *, precision=np.float64):
    """The edge-aware tent filter: ``ao`` (H, W) float32 (docs/ssao.md section 7)."""
    f = precision
    depth, taps = inputs["depth"], inputs["taps"].astype(f)
    lin = _linear_depth(depth, f(inputs["near"]), f(inputs["far"]), f)
    limit = f(inputs["depth_tolerance"]) * lin
    h, w = depth.shape
    half = len(taps) // 2
    acc, wsum = np.zeros((h, w), f), np.zeros((h, w), f)
    for dy in range(-half, half + 1):  # taps in row-major order, like the kernel's loops
        for dx in range(-half, half + 1):
            rows = slice(max(0, -dy), min(h, h - dy))  # pixels p whose neighbour q = p + (dy, dx) exists
            cols = slice(max(0, -dx), min(w, w - dx))
            q_rows, q_cols = slice(rows.start + dy, rows.stop + dy), slice(cols.start + dx, cols.stop + dx)
            keep = (depth[q_rows, q_cols] != 1) & (np.abs(lin[q_rows, q_cols] - lin[rows, cols]) <= limit[rows, cols])
            weight = taps[dy + half] * taps[dx + half]
            acc[rows, cols] += np.where(keep, weight * ao_raw[q_rows, q_cols].astype(f), f(0))
            wsum[rows, cols] += np.where(keep, weight, f(0))
    with np.errstate(invalid="ignore"):
        ao = (acc / wsum).astype(np.float32)
    ao[depth == 1] = 1
    return ao
