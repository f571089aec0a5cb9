"""What this project's tests demand of each layer, beside hybridocc's default tolerances.

Layers of the oracle's render (depth ... final) use ``hybridocc.oracle.compare.DEFAULT_TOLERANCES``
(through ``assert_matches_reference``).  Three checks have no default there and are ours:

* ``coverage``: which pixels are covered (triangle_id >= 0), exact.  Coverage is integer
  arithmetic on snapped vertices (docs/rasterization.md, section 5); llvmpipe differs from
  the oracle on 0 pixels of every configuration here.  The default ``triangle_id``
  tolerance cannot see a fill-rule change (a one-pixel shift of an edge is what its position
  tolerance forgives), this check can.
* ``shadow_maps``: every exported map as one image: depth threshold 2e-4, position tolerance
  1 texel, and 0.1 % of texels may fail (measured: 0.031 % of texels over 2e-4, the worst
  3.7e-3 -- a GPU interpolates depth over its own float32 vertex positions; docs/oracle.md).
* ``lights``: the lights' irradiance, relative 1e-9 (the host sums the same float64
  products; measured 2.2e-16).
"""
import numpy as np

import hybridocc
from hybridocc import compare
from hybridocc.oracle.fed import fed_tolerance_of

IMAGE_LAYERS = ("triangle_id", "depth", "normal", "albedo", "position", "visibility", "global", "ao_raw", "ao",
                "final")
SHADOW_MAP_TOLERANCE = dict(max_abs=2e-4, position_tolerance=1, max_failing_fraction=1e-3)
LIGHTS_TOLERANCE = dict(max_abs=0.0, max_rel=1e-9, position_tolerance=0, max_failing_fraction=0.0)


def coverage(ref_ids, ids):
    """Comparison of the covered masks, exact (as uint8 images)."""
    return compare((np.asarray(ref_ids) >= 0).astype(np.uint8), (np.asarray(ids) >= 0).astype(np.uint8),
                   max_abs=0, position_tolerance=0, max_failing_fraction=0)


def stacked(maps, separator):
    """(L, R, R) maps as one (L (R + 1) - 1, R) image, each map below the previous one with a row
    of ``separator`` between them: a value no texel holds, so that the position tolerance cannot
    match a texel of one map with a texel of the next (the separator rows match themselves,
    L - 1 rows of L (R + 1) - 1)."""
    maps = np.asarray(maps)
    r = maps.shape[-1]
    out = np.full((maps.shape[0], r + 1, r), separator, maps.dtype)
    out[:, :r] = maps
    return out.reshape(-1, r)[:-1]


def map_coverage(ref_maps, maps):
    """Comparison of the maps' covered texels (depth < 1), exact but for texels within one texel
    of a covered edge of the reference.  The GPU transforms the vertices in float32 and the
    oracle in float64 (docs/rasterization.md, sections 4 and 12), so a snapped corner can differ
    by one subpixel and flip a texel centre that lies that close to an edge (measured: 1 texel of
    655 360 on default-40l-b16-k12, light 39, texel (29, 125)); a hole or a culled face is not
    near an edge."""
    return compare(stacked((np.asarray(ref_maps) < 1).astype(np.uint8), 2),
                   stacked((np.asarray(maps) < 1).astype(np.uint8), 2),
                   max_abs=0, position_tolerance=1, max_failing_fraction=0)


def shadow_maps(ref_maps, maps):
    """Every map at SHADOW_MAP_TOLERANCE, as one image (:func:`stacked`; depths are in [0, 1],
    the separator is 2)."""
    return compare(stacked(ref_maps, 2.0), stacked(np.ascontiguousarray(maps), 2.0), **SHADOW_MAP_TOLERANCE)


def lights(ref_irradiance, irradiance):
    return compare(np.asarray(ref_irradiance), np.asarray(irradiance, np.float64), **LIGHTS_TOLERANCE)


def near_far(ref):
    """The reference camera's (near, far): compare() tests the depth layer in view depth with it."""
    cam = ref.inputs.meta["parameters"]["camera"]
    return float(cam["near"]), float(cam["far"])


def layer(ref, name, image):
    """The default check of one image layer of the oracle's render."""
    extra = {"near_far": near_far(ref)} if name == "depth" else {}
    return compare(ref[name], image, layer=name, ssao_samples=ref.settings.ssao_samples, nonfinite="fail", **extra)


def all_layers(ref, frame, maps):
    """{layer: Comparison} for every check, the frame from Renderer.render, maps from Renderer.shadow_maps."""
    out = {"lights": lights(ref.inputs["light_irradiance"], frame["light_irradiance"]),
           "coverage": coverage(ref["triangle_id"], frame["triangle_id"]),
           "shadow_maps": shadow_maps(ref.inputs["shadow_maps"], maps)}
    for name in IMAGE_LAYERS:
        out[name] = layer(ref, name, frame[name])
    return out


FED_LAYERS = ("position", "visibility", "global", "ao_raw", "ao", "final")


def fed_outputs(renderer, ref, inp):
    """Each stage fed with the oracle's own inputs: the light loop with its G-buffer, every map and
    the exported lights; SSAO with its depth; the filter with its ao_raw; the combination with its
    global and ao."""
    out = renderer.global_pass(inp, ref.buffers, inp.light_directions, inp.light_irradiance,
                               maps=ref.inputs["shadow_maps"])
    out["ao_raw"] = renderer.ssao(inp, ref["depth"])
    out["ao"] = renderer.filter(inp, ref["ao_raw"], ref["depth"])
    out["final"] = renderer.combine(inp, ref["global"], ref["ao"])
    return {name: out[name] for name in FED_LAYERS}


def fed_layers(ref, fed):
    """{layer: Comparison} of the fed stages' outputs, at hybridocc's fed-stage tolerances
    (``hybridocc.oracle.fed``: exact for SSAO counts, the filter at these K and the combination,
    float32 bounds for the light loop; docs/oracle.md, "Fed stages")."""
    return {name: compare(ref[name], fed[name], tolerance=fed_tolerance_of(ref, name), nonfinite="fail")
            for name in FED_LAYERS}


def failing(results):
    return sorted(name for name, result in results.items() if not result)


__all__ = ["FED_LAYERS", "IMAGE_LAYERS", "all_layers", "coverage", "failing", "fed_layers", "fed_outputs", "hybridocc",
           "layer", "lights", "map_coverage", "stacked", "near_far", "shadow_maps"]
