"""How far this example's float32 stages, fed with the oracle's own inputs, are from the oracle.

For each configuration: per fed layer, the failing pixels at the fed tolerance
(``hybridocc.oracle.fed``; single tests flipped by float32 rounding) and the largest
``|error| / threshold`` over the other pixels (how much of the derived bound is used).  The
figures of docs/oracle.md, "Fed stages"::

    python examples/gpu_oracle_test/measure_fed.py            # 96 x 72 to 160 x 120
    python examples/gpu_oracle_test/measure_fed.py --large    # also 320 x 240 and 640 x 480 (minutes)
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy_global  # noqa: E402
import numpy_ssao  # noqa: E402

from hybridocc.oracle.compare import compare  # noqa: E402
from hybridocc.oracle.fed import fed_tolerance_of  # noqa: E402
from hybridocc.testing import reference  # noqa: E402

COURTYARD = str(Path(__file__).resolve().parents[2] / "data" / "courtyard.glb")
SCENES = {"default": dict(scene="default", ssao_radius=0.94), "fins": dict(scene="fins", ssao_radius=0.42),
          "courtyard": dict(scene=COURTYARD, ssao_radius=0.6, crease_angle=180.0)}
SMALL = {"96x72": dict(width=96, height=72, lights=16, shadow_resolution=128),
         "160x120": dict(width=160, height=120, lights=32, shadow_resolution=256)}
LARGE = {"320x240": dict(width=320, height=240, lights=64, shadow_resolution=512),
         "640x480": dict(width=640, height=480, lights=64, shadow_resolution=512)}


def stages(ref):
    """The example's float32 stages, each fed with the oracle's inputs."""
    inputs = numpy_ssao.load_inputs(ref.path)
    image, visibility = numpy_global.shade_global(numpy_global.load_inputs(ref.path))
    return {"visibility": visibility, "global": image, "ao_raw": numpy_ssao.ssao(inputs, precision=np.float32),
            "ao": numpy_ssao.filter_ao(ref["ao_raw"], inputs, precision=np.float32),
            "final": ref["global"] * ref["ao"][..., None]}


def used_share(ref_image, candidate, tolerance):
    """The largest |error| / threshold over the pixels within the threshold (0 where it is 0)."""
    a, b = ref_image.astype(np.float64), candidate.astype(np.float64)
    threshold = tolerance.max_abs + tolerance.max_rel * np.abs(a)
    error = np.abs(a - b)
    inside = (error <= threshold) & (threshold > 0)
    return float(np.max(np.where(inside, error / np.where(threshold > 0, threshold, 1), 0)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--large", action="store_true", help="also 320 x 240 and 640 x 480")
    parser.add_argument("--cache", default="out/measure_fed", help="reference cache (default out/measure_fed)")
    args = parser.parse_args(argv)
    sizes = dict(SMALL, **(LARGE if args.large else {}))
    for scene, fields in SCENES.items():
        for size, settings in sizes.items():
            ref = reference(None, cache_dir=args.cache, shadow_maps="all", ssao_samples=16, **fields, **settings)
            parts = []
            for layer, candidate in stages(ref).items():
                tolerance = fed_tolerance_of(ref, layer)
                result = compare(ref[layer], candidate, layer=layer, tolerance=tolerance, nonfinite="fail")
                parts.append(f"{layer} {result.failing} failing, {used_share(ref[layer], candidate, tolerance):.2g} "
                             f"of the bound")
            pixels = ref["depth"].size
            print(f"{scene} {size} ({pixels} pixels, {ref.settings.lights} lights): " + "; ".join(parts), flush=True)


if __name__ == "__main__":
    main()
