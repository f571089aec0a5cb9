"""An independent global pass (shadow-mapped light loop) in float32 NumPy, from export files.

Like numpy_ssao.py this stands for "another project" and does not import hybridocc.  It
implements docs/spec.md, "Global pass", steps 2-5, the way a fragment shader would: every
product and sum in float32, lights accumulated in float32.  The shadow maps are inputs (the
project's own rasterizer makes them), as are the G-buffer and the world positions.
"""
import json
from pathlib import Path

import numpy as np


def load_inputs(export_dir, *, maps_from=None):
    """The global pass's inputs from an export directory.

    ``maps_from`` is another export directory whose (complete) set of shadow maps to use
    instead of this one's, e.g. maps drawn by a different rasterizer.
    """
    export_dir = Path(export_dir)
    index = json.loads((export_dir / "oracle.json").read_text())

    def load(name, directory=export_dir, meta=index):
        return np.load(Path(directory) / meta["arrays"][name]["npy"])

    maps_dir = Path(maps_from) if maps_from is not None else export_dir
    maps_index = json.loads((maps_dir / "oracle.json").read_text())
    n = index["parameters"]["lights"]["count"]
    if list(load("shadow_map_indices", maps_dir, maps_index)) != list(range(n)):
        raise ValueError(f"{maps_dir} does not hold all {n} shadow maps (export with --shadow-maps all)")
    names = ("output_position", "output_normal", "output_albedo", "output_triangle_id", "light_directions",
             "light_irradiance", "light_luminance", "shadow_matrices", "shadow_texel_size", "shadow_depth_range",
             "noise_texture", "noise_shifts")
    inputs = {name: load(name) for name in names}
    inputs["shadow_maps"] = load("shadow_maps", maps_dir, maps_index)
    inputs["eye"] = np.array(index["parameters"]["camera"]["eye"])
    inputs.update(index["parameters"]["shadow"])
    return inputs


def shade_global(inputs, *, accumulate=np.float32):
    """``(global (H, W, 3), visibility (H, W))`` float32, computed in float32.

    ``accumulate`` is the format of the RGB running sum's target, rounded to after each light:
    ``np.float16`` is the half-float render target of a port that blends the lights into one
    (a seeded bug: tests/oracle/test_fed.py)."""
    f = np.float32
    position, normal = inputs["output_position"].astype(f), inputs["output_normal"].astype(f)
    covered = inputs["output_triangle_id"] >= 0
    # step 2: normals towards the camera
    facing = (normal * (inputs["eye"].astype(f) - position)).sum(axis=-1)
    normal = np.where((facing < 0)[..., None], -normal, normal)
    maps, noise, shifts = inputs["shadow_maps"], inputs["noise_texture"], inputs["noise_shifts"]
    matrices = inputs["shadow_matrices"].astype(f)
    texel, depth_range = inputs["shadow_texel_size"].astype(f), inputs["shadow_depth_range"].astype(f)
    radius, bias_texels = f(inputs["noise_radius"]), f(inputs["bias_texels"])
    half_diagonal = f(inputs["half_texel_diagonal"])
    h, w = covered.shape
    res, size = maps.shape[1], noise.shape[0]
    rows, cols = np.mgrid[0:h, 0:w]
    rgb, weight, visible = np.zeros((h, w, 3), f), np.zeros((h, w), f), np.zeros((h, w), f)
    for light, (d, e, y, m) in enumerate(zip(inputs["light_directions"].astype(f), inputs["light_irradiance"].astype(f),
                                             inputs["light_luminance"].astype(f), matrices)):
        cos = (normal * d).sum(axis=-1)
        cos = np.where(covered & (cos > 0), cos, f(0))
        xyz = (position[..., 0:1] * m[:, 0] + position[..., 1:2] * m[:, 1]) + position[..., 2:3] * m[:, 2] + m[:, 3]
        offset = noise[(rows + shifts[light, 0]) % size, (cols + shifts[light, 1]) % size]
        tx = np.floor(xyz[..., 0] + radius * offset[..., 0]).astype(np.int64)
        ty = np.floor(xyz[..., 1] + radius * offset[..., 1]).astype(np.int64)
        inside = (tx >= 0) & (tx < res) & (ty >= 0) & (ty < res)
        with np.errstate(divide="ignore", invalid="ignore"):
            cos_b = np.minimum(cos, f(1))  # clamped: c > 1 by rounding would give NaN
            tan = np.sqrt(f(1) - cos_b * cos_b) / cos_b
            bias = texel[light] * (bias_texels + (half_diagonal + radius) * tan) / depth_range[light]
        stored = maps[light][np.clip(ty, 0, res - 1), np.clip(tx, 0, res - 1)]
        lit = np.where(inside & (xyz[..., 2] - bias > stored), f(0), f(1))
        rgb = (rgb + e * (cos * lit)[..., None]).astype(accumulate).astype(f)
        weight += y * cos
        visible += y * cos * lit
    image = (inputs["output_albedo"] * rgb / f(np.pi)).astype(np.float32)
    visibility = np.where(weight > 0, visible / np.where(weight > 0, weight, f(1)), f(1)).astype(np.float32)
    return image, visibility
