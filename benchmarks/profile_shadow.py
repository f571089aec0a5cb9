"""Profile of a frame: per-stage times, and inside the shadow-map pass, where the time goes.

Stages: the ``timings`` of :func:`hybridocc.render` (default scene, 640 x 480, 16 SSAO
samples, ``--lights`` lights, ``--resolution``^2 maps), fastest of ``--repeats`` frames.

Shadow-map pass: the shadow kernel run with its ``phase`` argument stopping every triangle
after one phase (hybridocc.stages._shadow_kernels.PHASE_*), on the same batches as a frame:

* set-up: every triangle's corners transformed and snapped, its box, area, edge functions and
  depth slopes into records, SETUP_CHUNK triangles at a time (the vectorised loop), no texel visited;
* sort: + each chunk's triangles listed by kind (empty; per window width of 4, 8 or 16
  columns 1-4 rows or taller; wider; int64);
* full: + every candidate texel tested, depth computed and written.

Beside them, the production kernel (``draw_depth_maps``: the same work, compiled with its phase
a constant) on the same batches: the headline triangles/s.  The runs are interleaved (set-up,
sort, full, kernel, set-up, ...) and each keeps its fastest repeat, so a load that changes
during the run disturbs them alike; the load average is recorded.  Writes ``benchmarks/results/profile.md`` and ``profile.json``.

    python benchmarks/profile_shadow.py [--lights 128] [--resolution 512] [--repeats 5]
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
STAGES = ("load", "lights", "gbuffer", "global.shadow_maps", "global.shadow_lookup", "local", "combine")


def stage_times(lights, resolution, repeats):
    import hybridocc as ho

    scene = ho.default_scene()
    ho.render(scene, lights=4, shadow_resolution=64)  # JIT warm-up
    best = None
    for _ in range(repeats):
        timings = ho.render(scene, lights=lights, shadow_resolution=resolution).timings
        if best is None or sum(timings[s] for s in STAGES) < sum(best[s] for s in STAGES):
            best = timings
    return {s: best[s] for s in STAGES}


def shadow_phases(lights, resolution, repeats):
    import hybridocc as ho
    from hybridocc.stages import _raster_kernels as C, _shadow_kernels as S
    from hybridocc.stages.shadow import default_batch_size, fit_light_frames

    scene = ho.default_scene()
    frames = fit_light_frames(ho.sample_probe(ho.default_probe(), lights).directions, scene.bounds, resolution)
    batch = default_batch_size(resolution, lights)
    S.drawable_triangles(scene.vertices, scene.faces)  # compile or load from the cache
    start = time.perf_counter()
    corners = S.triangle_corners(scene.vertices, S.drawable_triangles(scene.vertices, scene.faces))
    per_frame = time.perf_counter() - start
    phases = {"set-up": S.PHASE_SETUP, "sort": S.PHASE_SORT, "full": S.PHASE_FULL, "kernel": None}
    matrices = [np.ascontiguousarray(frames.matrices[s:s + batch]) for s in range(0, lights, batch)]
    maps = np.ones((batch, resolution, resolution), np.float32)
    checks = np.empty(batch, np.int64)
    best, best_cpu = {}, {}
    for repeat in range(repeats + 1):  # the first round compiles / loads the cache
        for name, phase in phases.items():
            elapsed = cpu = 0.0
            for m in matrices:
                start, start_cpu = time.perf_counter(), cpu_seconds()
                if phase is None:  # the production kernel
                    S.draw_depth_maps(corners, m, np.arange(len(m)), S.worker_count(len(m)), C.FILL_TOP_LEFT,
                                      S.FLOAT_EXACT_SNAP, maps[:len(m)])
                else:
                    S.profile_depth_maps(corners, m, np.arange(len(m)), S.worker_count(len(m)), C.FILL_TOP_LEFT,
                                         maps[:len(m)], phase, checks[:len(m)])
                elapsed += time.perf_counter() - start
                cpu += cpu_seconds() - start_cpu
            if repeat:
                best[name] = min(best.get(name, np.inf), elapsed)
                best_cpu[name] = min(best_cpu.get(name, np.inf), cpu)
    return per_frame, best, best_cpu, scene.triangle_count


def cpu_seconds():
    """User + system CPU time of this process, all threads (waiting for a core does not count)."""
    t = os.times()
    return t.user + t.system


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lights", type=int, default=128)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    stages = stage_times(args.lights, args.resolution, args.repeats)
    per_frame, phases, phases_cpu, triangles = shadow_phases(args.lights, args.resolution, args.repeats)
    load_after = os.getloadavg()[0]
    frame = sum(stages.values())
    lines = [
        f"# Frame profile: default scene ({triangles} triangles), 640 x 480, {args.lights} lights, "
        f"{args.resolution}^2 maps, 16 SSAO samples",
        "",
        f"`python benchmarks/profile_shadow.py --lights {args.lights} --resolution {args.resolution} "
        f"--repeats {args.repeats}`; {os.cpu_count()} CPUs; load average {load_before:.2f} before, "
        f"{load_after:.2f} after (the machine may be shared: times are the fastest repeat).",
        "",
        "## Stages (fastest frame)",
        "",
        "| stage | s | share |",
        "|---|---|---|",
    ]
    lines += [f"| {s} | {t:.3f} | {t / frame:.0%} |" for s, t in stages.items()]
    lines += [f"| **frame** | **{frame:.3f}** | |", ""]
    lines += [
        "## Inside the shadow-map pass",
        "",
        "The kernel stopped after each phase (cumulative time; the increment is the phase's cost), "
        "wall clock and CPU time (both threads; on a shared machine the steadier of the two: time spent "
        "waiting for a core does not count). "
        f"Per frame, before any light: the drawable triangles' canonical corners (9, T) {per_frame * 1e3:.1f} ms.",
        "",
        "| phase | cumulative wall s | phase wall s | cumulative CPU s | phase CPU s | CPU share | "
        "CPU ns per triangle-light |",
        "|---|---|---|---|---|---|---|",
    ]
    previous = previous_cpu = 0.0
    pairs = triangles * args.lights
    for name, t in phases.items():
        if name == "kernel":
            continue
        c = phases_cpu[name]
        lines.append(f"| {name} | {t:.3f} | {t - previous:.3f} | {c:.3f} | {c - previous_cpu:.3f} | "
                     f"{(c - previous_cpu) / phases_cpu['full']:.0%} | {(c - previous_cpu) / pairs * 1e9:.1f} |")
        previous, previous_cpu = t, c
    lines.append(f"\nShadow pass, the production kernel (`draw_depth_maps`) on the same batches: "
                 f"**{phases['kernel']:.3f} s** wall, {phases_cpu['kernel']:.3f} s CPU: "
                 f"**{pairs / phases['kernel'] / 1e6:.1f} M triangles/s** (the phase kernel's full run: "
                 f"{pairs / phases['full'] / 1e6:.1f} M; its phase is a run-time value).")
    RESULTS.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines) + "\n"
    notes = Path(__file__).resolve().parent / "profile_notes.md"
    if notes.exists():
        text += "\n" + notes.read_text()
    (RESULTS / "profile.md").write_text(text)
    (RESULTS / "profile.json").write_text(json.dumps(dict(stages=stages, shadow_phases=phases,
                                                          shadow_phases_cpu=phases_cpu, per_frame_s=per_frame,
                                                          load=[load_before, load_after], lights=args.lights,
                                                          resolution=args.resolution), indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
