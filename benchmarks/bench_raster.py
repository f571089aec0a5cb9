"""Rasterizer benchmark: the shadow-map pass and the G-buffer pass alone, warm JIT.

The shadow-map pass is what ``shade_global`` rasterizes for the benchmark configuration:
the default scene, ``--lights`` lights sampled from the built-in probe, ``--resolution``^2
maps, drawn in batches of the default size (32 maps) -- the ``global.shadow_maps`` column of
``bench_frame.py`` without the lookups in between.  The G-buffer pass is
``rasterize_coverage`` (coverage, depth, id, barycentrics, facing) and ``rasterize`` (plus the
interpolated normals and albedo) of the default camera at ``--width`` x ``--height``.  Every
time is the fastest of ``--repeats`` runs after one warm-up run (the machine may be shared:
the minimum is the least disturbed run).  Writes ``benchmarks/results/raster.md`` and
``raster.json``.

    python benchmarks/bench_raster.py                 # 128 lights, 512^2, 640 x 480
    python benchmarks/bench_raster.py --repeats 9 --tile-sizes 0 16 32 64
"""
import argparse
import inspect
import json
import os
import platform
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def best_of(fn, repeats):
    fn()  # warm-up (JIT compile or cache load, page faults)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times), times


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lights", type=int, default=128)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tile-sizes", type=int, nargs="*", default=None,
                        help="also time the G-buffer pass at these tile sizes (0 = one tile, serial)")
    parser.add_argument("--no-write", action="store_true", help="print only; leave benchmarks/results alone")
    parser.add_argument("--note", action="append", default=[],
                        help="a line of text appended to raster.md (e.g. a baseline measured before a change)")
    args = parser.parse_args()

    import numba

    import hybridocc as ho
    from hybridocc.stages.raster import rasterize_coverage
    from hybridocc.stages.shadow import default_batch_size, fit_light_frames, iter_shadow_batches

    scene = ho.default_scene()
    lights = ho.sample_probe(ho.default_probe(), args.lights)
    frames = fit_light_frames(lights.directions, scene.bounds, args.resolution)
    batch = default_batch_size(frames.resolution, len(frames))
    camera = ho.frame_bounds(scene.bounds, args.width, args.height)

    def shadow_pass():
        for _ in iter_shadow_batches(scene, frames, batch, reuse=True):
            pass

    rows = []
    t, all_t = best_of(shadow_pass, args.repeats)
    rows.append(("shadow maps", f"{args.lights} x {args.resolution}^2, batches of {batch}", t, all_t,
                 scene.triangle_count * args.lights / t))
    has_tiles = "tile_size" in inspect.signature(rasterize_coverage).parameters
    t, all_t = best_of(lambda: rasterize_coverage(scene, camera), args.repeats)
    rows.append(("G-buffer coverage", f"{args.width} x {args.height}, default tiles", t, all_t,
                 scene.triangle_count / t))
    t, all_t = best_of(lambda: ho.rasterize(scene, camera), args.repeats)
    rows.append(("G-buffer (rasterize)", f"{args.width} x {args.height}, + normals, albedo", t, all_t,
                 scene.triangle_count / t))
    for tile in (args.tile_sizes or []) if has_tiles else []:
        t, all_t = best_of(lambda: rasterize_coverage(scene, camera, tile_size=tile), args.repeats)
        rows.append(("G-buffer coverage", f"tile_size={tile}", t, all_t, scene.triangle_count / t))

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    lines = [
        f"# Rasterizer benchmark: default scene ({scene.triangle_count} triangles)",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, {numba.get_num_threads()} Numba threads, "
        f"Python {platform.python_version()}, Numba {numba.__version__}; load average before "
        f"{load[0]:.2f}.  Seconds, fastest of {args.repeats} after a warm-up run "
        f"(`python benchmarks/bench_raster.py {' '.join(sys.argv[1:])}`).".replace(" `)", "`)"),
        "",
        "| pass | configuration | best s | all runs s | triangles/s |",
        "|---|---|---|---|---|",
    ]
    for name, config, t, all_t, rate in rows:
        lines.append(f"| {name} | {config} | **{t:.3f}** | {' '.join(f'{x:.3f}' for x in all_t)} | "
                     f"{rate / 1e6:.1f} M |")
    if args.note:
        lines += [""] + args.note
    print("\n".join(lines))
    if not args.no_write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "raster.md").write_text("\n".join(lines) + "\n")
        (RESULTS / "raster.json").write_text(json.dumps(
            [dict(name=n, config=c, best_s=t, runs_s=a, triangles_per_s=r) for n, c, t, a, r in rows],
            indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
