"""How frame time grows with triangles and lights: a table and the linear costs it implies.

Scenes: :func:`hybridocc.scenes.sphere_scene` tessellated to about 10 k, 100 k and 1 M
triangles (icosphere subdivisions and ground cells); 640 x 480, 512^2 maps, 16 SSAO samples.
Rows: triangles at 128 lights, then lights 32 .. 4096 at 100 k triangles.  Each stage's time is its
fastest over ``--repeats`` rounds after a warm-up, a round rendering every row once.  From the rows the script fits

    shadow_maps  = a0 + c_l lights + c_tl (triangles x lights)   (per triangle-light cost)
    shadow_lookup = b0 + c_pl (covered pixels x lights)    (per pixel-light cost)

by least squares (relative errors) and lists each row's cost per unit: a super-linear term would show as a
per-unit cost that grows along the table.  The shadow-map fit has a per-light term too
(clearing an R x R map and transforming the vertices cost the same for few triangles as for
many): shadow_maps = a0 + c_l lights + c_tl (triangles x lights).  ``--from-json`` rewrites
the table and fit from a saved ``scaling.json`` without measuring.  Writes ``benchmarks/results/scaling.md`` and
``scaling.json``.

    python benchmarks/bench_scaling.py [--quick] [--repeats 3]
"""
import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SCENES = {"10k": dict(subdivisions=4, ground_cells=50), "100k": dict(subdivisions=5, ground_cells=200),
          "1M": dict(subdivisions=7, ground_cells=580)}
STAGES = ("lights", "gbuffer", "global.shadow_maps", "global.shadow_lookup", "local", "combine")


def rows_for(quick):
    if quick:
        return [("10k", 128), ("100k", 128), ("100k", 32), ("100k", 512)]
    return [("10k", 128), ("100k", 128), ("1M", 128), ("100k", 32), ("100k", 512), ("100k", 4096)]


def fit(y, *x):
    """Least-squares y = c0 + c1 x1 + c2 x2 + ... in relative terms (each row weighted by 1 / y,
    so that the short rows count as much as the long ones); returns (c0, c1, ...)."""
    a = np.stack([np.ones_like(x[0]), *x], axis=1)
    return np.linalg.lstsq(a / y[:, None], np.ones_like(y), rcond=None)[0]


def measure(rows, repeats):
    """Each row's fastest time per stage over ``repeats`` rounds; a round renders every row
    once, so that a noisy minute of a shared machine costs one repeat of each row instead of
    every repeat of one row."""
    import hybridocc as ho
    from hybridocc.scenes import sphere_scene

    scenes = {name: sphere_scene(**SCENES[name]) for name in dict.fromkeys(name for name, _ in rows)}
    ho.render(scenes[rows[0][0]], lights=4, shadow_resolution=64)  # JIT warm-up
    best, covered = [None] * len(rows), [0] * len(rows)
    for round_ in range(repeats):
        for k, (name, lights) in enumerate(rows):
            result = ho.render(scenes[name], lights=lights)
            times = {s: result.timings[s] for s in STAGES}
            best[k] = times if best[k] is None else {s: min(best[k][s], times[s]) for s in STAGES}
            covered[k] = int((result["triangle_id"] >= 0).sum())
            print(f"round {round_ + 1}: {name} {lights}: {sum(times.values()):.3f} s", file=sys.stderr)
    return [dict(scene=name, triangles=scenes[name].triangle_count, lights=lights, covered_pixels=px,
                 frame_s=sum(times.values()), timings=times) for (name, lights), times, px in zip(rows, best, covered)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="fewer, smaller rows (no 1 M, no more than 512 lights)")
    parser.add_argument("--from-json", help="rewrite scaling.md from this scaling.json instead of measuring")
    args = parser.parse_args()
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        results, (load_before, load_after) = saved["rows"], saved["load"]
    else:
        load_before, results = os.getloadavg()[0], measure(rows_for(args.quick), args.repeats)
        load_after = os.getloadavg()[0]
    tl = np.array([r["triangles"] * r["lights"] for r in results], np.float64)
    pl = np.array([r["covered_pixels"] * r["lights"] for r in results], np.float64)
    maps = np.array([r["timings"]["global.shadow_maps"] for r in results])
    lookup = np.array([r["timings"]["global.shadow_lookup"] for r in results])
    n_lights = np.array([r["lights"] for r in results], np.float64)
    a0, c_l, c_tl = fit(maps, n_lights, tl)
    b0, c_pl = fit(lookup, pl)
    maps_fit = a0 + c_l * n_lights + c_tl * tl
    lines = [
        "# Scaling: frame time against triangles and lights (sphere scenes, 640 x 480, 512^2 maps)",
        "",
        f"`python benchmarks/bench_scaling.py{' --quick' if args.quick else ''} --repeats {args.repeats}`; "
        f"{os.cpu_count()} CPUs; load average {load_before:.2f} before, {load_after:.2f} after.  Seconds, fastest "
        "of the repeats per stage (rounds over all rows; frame = the sum of the fastest stages).",
        "",
        "| triangles | lights | covered px | shadow maps | lookups | other stages | frame | ns per tri-light (maps) "
        "| ns per px-light (lookups) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r, m, lk, t, p in zip(results, maps, lookup, tl, pl):
        other = r["frame_s"] - m - lk
        lines.append(f"| {r['triangles']} | {r['lights']} | {r['covered_pixels']} | {m:.3f} | {lk:.3f} | {other:.3f} | "
                     f"**{r['frame_s']:.3f}** | {m / t * 1e9:.2f} | {lk / p * 1e9:.2f} |")
    lines += [
        "",
        f"Least-squares fit: shadow maps = {a0:.4f} s + {c_l * 1e3:.3f} ms x lights + {c_tl * 1e9:.2f} ns x "
        "triangles x lights; "
        f"lookups = {b0:.4f} s + {c_pl * 1e9:.2f} ns x covered pixels x lights (wall-clock ns on "
        f"{os.cpu_count()} cores).  Largest relative residual: maps "
        f"{np.max(np.abs(maps - maps_fit) / maps):.0%}, lookups {np.max(np.abs(lookup - (b0 + c_pl * pl)) / lookup):.0%}.",
    ]
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "scaling.md").write_text(text)
    (RESULTS / "scaling.json").write_text(json.dumps(dict(rows=results, fit=dict(
        maps_s=a0, per_light_s=c_l, per_triangle_light_s=c_tl, lookups_s=b0, per_pixel_light_s=c_pl), load=[load_before, load_after]),
        indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
