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

IMAGE_LAYERS = ("triangle_id", "depth", "normal", "albedo", "position", "visibility", "global", "ao_raw", "ao",
                "final")
SHADOW_MAP_TOLERANCE = dict(max_abs=2e-4, position_tolerance=1, max_failing_fraction=1e-3)
LIGHTS_TOLERANCE = dict(max_abs=0.0, max_rel=1e-9, position_tolerance=0, max_failing_fraction=0.0)


def coverage(ref_ids, ids):
    """Comparison of the covered masks, exact (as uint8 images)."""
    return compare((np.asarray(ref_ids) >= 0).astype(np.uint8), (np.asarray(ids) >= 0).astype(np.uint8),
                   max_abs=0, position_tolerance=0, max_failing_fraction=0)


def shadow_maps(ref_maps, maps):
    r = ref_maps.shape[-1]
    return compare(ref_maps.reshape(-1, r), np.ascontiguousarray(maps).reshape(-1, r), **SHADOW_MAP_TOLERANCE)


def lights(ref_irradiance, irradiance):
    return compare(np.asarray(ref_irradiance), np.asarray(irradiance, np.float64), **LIGHTS_TOLERANCE)


def all_layers(ref, frame, maps):
    """{layer: Comparison} for every check, the frame from Renderer.render, maps from Renderer.shadow_maps."""
    out = {"lights": lights(ref.inputs["light_irradiance"], frame["light_irradiance"]),
           "coverage": coverage(ref["triangle_id"], frame["triangle_id"]),
           "shadow_maps": shadow_maps(ref.inputs["shadow_maps"], maps)}
    k = ref.settings.ssao_samples
    for layer in IMAGE_LAYERS:
        out[layer] = compare(ref[layer], frame[layer], layer=layer, ssao_samples=k, nonfinite="fail")
    return out


def failing(results):
    return sorted(name for name, result in results.items() if not result)


__all__ = ["IMAGE_LAYERS", "all_layers", "coverage", "failing", "hybridocc", "lights", "shadow_maps"]
