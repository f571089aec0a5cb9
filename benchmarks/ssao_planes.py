"""Planes that SSAO should leave unoccluded (docs/ssao.md, section 8, "Measured"): how many of
their pixels come out below 1, with the default bias and without.

Three sets, printed as the Markdown the section quotes:

* a floor seen from 4 and 20 units at elevations 2 to 60 degrees, 640 x 480, fov 40, radius
  0.5, K = 16, 64, 256;
* a floor from 1 unit at 45 degrees, fov 60, 160 x 120, radius 0.06 (seeds 0 to 3), and the
  same at 640 x 480 (seed 2) and with radii 0.5 and 1;
* 400 random planes (random orientation, distance 0.5 to 60, elevation 1 to 89 degrees, fov 20
  to 90, radius 0.01 to 2 times the distance, near 0.005 to 0.3, far/near 1e2 to 1e5, 64 x 48 to
  320 x 240 and K = 16, 64, 256 cycled together), with the default bias, 0.01 and 0.005 x the
  radius.

The planes' depth buffers are built exactly as the tests build them (tests/stages/test_ssao.py).

    python benchmarks/ssao_planes.py [floors] [close_floor] [random_planes]   # all: about 5 minutes
"""
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "stages"))
from test_ssao import FLOOR, convex_region_depth, floor_camera, ndc_depth

from hybridocc.model.camera import Camera
from hybridocc.stages.ssao import compute_ssao


def below_one(depth, camera, **kw):
    """(count, share of the plane's pixels, minimum) of ao_raw < 1 over the covered pixels."""
    covered = depth < 1.0
    ao = compute_ssao(depth, camera, **kw)[covered]
    return int((ao < 1).sum()), float((ao < 1).mean()), float(ao.min())


def floors():
    rows = []
    for distance in (4.0, 20.0):
        for elevation in (2, 5, 10, 20, 30, 45, 60):
            camera = floor_camera(elevation, distance=distance, fov_y=40.0, width=640, height=480)
            depth = ndc_depth(camera, convex_region_depth(camera, [FLOOR]))
            for k in (16, 64, 256):
                rows.append((distance, elevation, k, below_one(depth, camera, samples=k, radius=0.5),
                             below_one(depth, camera, samples=k, radius=0.5, bias=0.0)))
    failing = [r for r in rows if r[3][0]]
    print(f"floor, 640 x 480, radius 0.5: {len(failing)} of {len(rows)} views have pixels below 1 with the default "
          f"bias (at most {max(r[3][0] for r in rows)} pixels, {100 * max(r[3][1] for r in rows):.2f} % of the "
          f"floor, ao_raw >= {min(r[3][2] for r in rows)}); bias 0: up to {100 * max(r[4][1] for r in rows):.1f} % "
          f"(ao_raw >= {min(r[4][2] for r in rows)})")
    for r in failing:
        print(f"  distance {r[0]:g}, elevation {r[1]}, K {r[2]}: {r[3][0]} pixels, min {r[3][2]}")


def close_floor():
    camera = floor_camera(45.0, distance=1.0, fov_y=60.0, width=160, height=120, near=0.05, far=500.0)
    depth = ndc_depth(camera, convex_region_depth(camera, [FLOOR]))
    seeds = [below_one(depth, camera, radius=0.06, seed=s) for s in range(4)]
    print("floor from 1 unit, 160 x 120, radius 0.06, seeds 0-3:", [s[0] for s in seeds], "of", depth.size,
          "pixels below 1, min", min(s[2] for s in seeds))
    big = camera.with_size(640, 480)
    n, share, _ = below_one(ndc_depth(big, convex_region_depth(big, [FLOOR])), big, radius=0.06, seed=2)
    print(f"  640 x 480, seed 2: {n} ({100 * share:.2f} %)")
    for radius in (0.5, 1.0):
        print(f"  radius {radius}, seeds 0-3:", [below_one(depth, camera, radius=radius, seed=s)[0] for s in range(4)])


def random_planes(count=400, seed=0):
    rng = np.random.default_rng(seed)
    sizes, ks = [(64, 48), (160, 120), (320, 240)], [16, 64, 256]
    totals = {"default": [0, 0], 0.01: [0, 0], 0.005: [0, 0]}
    worst, where, i = 0.0, set(), 0
    while i < count:  # views that see some of their plane (others are drawn again)
        normal = rng.standard_normal(3)
        normal /= np.linalg.norm(normal)
        along = np.cross(normal, rng.standard_normal(3))
        along /= np.linalg.norm(along)
        distance, elevation = rng.uniform(0.5, 60.0), math.radians(rng.uniform(1.0, 89.0))
        eye = distance * (math.cos(elevation) * along + math.sin(elevation) * normal)
        near = rng.uniform(0.005, 0.3)
        width, height = sizes[i % 3]
        camera = Camera(eye=tuple(eye), target=(0.0, 0.0, 0.0), up=tuple(normal), fov_y=rng.uniform(20.0, 90.0),
                        near=near, far=near * 10 ** rng.uniform(2.0, 5.0), width=width, height=height)
        depth = ndc_depth(camera, convex_region_depth(camera, [(tuple(normal), 0.0)]))
        radius = distance * rng.uniform(0.01, 2.0)
        if not (depth < 1.0).any():
            continue
        for bias, total in totals.items():
            kw = {} if bias == "default" else {"bias": bias * radius}
            n, share, _ = below_one(depth, camera, samples=ks[i % 3], radius=radius, **kw)
            total[0] += n
            total[1] += int((depth < 1).sum())
            if bias == "default" and n:
                worst = max(worst, share)
                where.add(f"{width} x {height}, K = {ks[i % 3]}")
        i += 1
    print(f"{count} random planes, share of their pixels below 1: default bias {totals['default'][0] / totals['default'][1]:.1e} "
          f"(views: {', '.join(sorted(where)) or 'none'}; worst view {100 * worst:.1f} %), "
          f"bias 0.01 radius {totals[0.01][0] / totals[0.01][1]:.1e}, 0.005 radius {totals[0.005][0] / totals[0.005][1]:.1e}")


if __name__ == "__main__":
    for part in sys.argv[1:] or ("floors", "close_floor", "random_planes"):
        globals()[part]()
