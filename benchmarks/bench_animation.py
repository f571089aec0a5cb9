"""Per-frame times of the built-in animations (every frame rendered from scratch).

Warms the JIT with a small render first, then for each animation samples the light list once,
frames the camera on the union of the frames' boxes, and renders ``--frames`` frames spread
over one loop at 640 x 480, 128 lights, 512^2 shadow maps and 16 SSAO samples.  The per-frame
time is the pose evaluation plus every stage of ``render`` (the shadow frames are refitted,
and all shadow maps redrawn, each frame).  Writes ``benchmarks/results/animation.md`` and
``animation.json``.

    python benchmarks/bench_animation.py                 # flag and tube, 6 frames each
    python benchmarks/bench_animation.py --frames 3 --scene flag
"""
import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
STAGES = ("pose", "load", "gbuffer", "global.shadow_maps", "global.shadow_lookup", "local", "combine")
CONFIG = dict(width=640, height=480, lights=128, shadow_resolution=512, ssao_samples=16)


def bench(name, n_frames):
    import numpy as np

    import hybridocc as ho
    from hybridocc import animation as anim

    animation = anim.get_animation(name)
    step = max(1, animation.default_frames // n_frames)
    frames = [k * step for k in range(n_frames)]
    settings = ho.RenderSettings(**CONFIG)
    clock = time.perf_counter()
    lights = ho.sample_probe(ho.default_probe(), settings.lights)
    lights_s = time.perf_counter() - clock
    clock = time.perf_counter()
    camera = anim.animation_camera(animation, frames, width=settings.width, height=settings.height)
    camera_s = time.perf_counter() - clock
    rows = []
    for result in anim.iter_render_animation(animation, frames=frames, settings=settings, camera=camera,
                                             light_list=lights):
        t = result.timings
        rows.append({"frame": result.inputs["animation"]["frame"], "triangles": result.inputs["scene"]["triangles"],
                     "frame_s": sum(v for k, v in t.items() if "." not in k), **{k: t[k] for k in STAGES}})
    frame_s = np.array([r["frame_s"] for r in rows])
    return {"animation": name, "triangles": rows[0]["triangles"], "frames": rows, "lights_once_s": lights_s,
            "camera_once_s": camera_s, "frame_mean_s": float(frame_s.mean()), "frame_min_s": float(frame_s.min()),
            "frame_max_s": float(frame_s.max())}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6, help="frames per animation (default: %(default)s)")
    parser.add_argument("--scene", action="append", choices=("flag", "tube"),
                        help="animation to time, repeatable (default: flag and tube)")
    args = parser.parse_args()
    import numba

    import hybridocc as ho
    from hybridocc import animation as anim

    clock = time.perf_counter()
    anim.render_animation("flag", frames=1, settings=ho.RenderSettings(width=64, height=48, lights=4,
                                                                       shadow_resolution=64, ssao_samples=8))
    warm_s = time.perf_counter() - clock
    # reference under the same load: a still render of the default scene, same settings
    still = ho.render("default", settings=ho.RenderSettings(**CONFIG))
    still_s = sum(v for k, v in still.timings.items() if "." not in k)
    runs = []
    for name in args.scene or ["flag", "tube"]:
        runs.append(bench(name, args.frames))
        print(f"{name}: {runs[-1]['frame_mean_s']:.3f} s per frame (mean of {args.frames})", file=sys.stderr)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines = [
        "# Animation benchmark: built-in animations, every frame rendered from scratch",
        "",
        f"640x480, 128 lights, 512x512 shadow maps, 16 SSAO samples. Machine: {platform.machine()}, "
        f"{numba.get_num_threads()} Numba threads, Python {platform.python_version()}; JIT warm-up "
        f"{warm_s:.1f} s before timing; peak RSS {peak:.0f} MiB. Times in seconds. Once per animation: "
        "sampling the light list and framing the camera on the union of the frames' boxes (which "
        "evaluates every pose). Per frame: the pose (deformation, motion, normals) and every stage "
        "of `render` -- the shadow frames are refitted to the frame's box and all 128 maps redrawn.",
        "",
        f"Command: `python benchmarks/bench_animation.py --frames {args.frames}"
        + "".join(f" --scene {name}" for name in (args.scene or ())) + "`",
        "",
        f"Load average when it ran: {os.getloadavg()[0]:.2f} (other processes share the cores).",
        "",
        "| animation | triangles | lights (once) | camera (once) | frame | " + " | ".join(STAGES) + " | frame total |",
        "|---" * (len(STAGES) + 6) + "|",
    ]
    for run in runs:
        for i, row in enumerate(run["frames"]):
            head = (f"| {run['animation']} | {run['triangles']} | {run['lights_once_s']:.3f} | "
                    f"{run['camera_once_s']:.3f} |" if i == 0 else "| | | | |")
            lines.append(head + f" {row['frame']} | " + " | ".join(f"{row[k]:.3f}" for k in STAGES)
                         + f" | **{row['frame_s']:.3f}** |")
    lines.append("")
    lines.append(f"* reference, same process and settings: a still render of the default scene "
                 f"({still.inputs['scene']['triangles']} triangles) took {still_s:.3f} s.")
    for run in runs:
        lines.append(f"* **{run['animation']}**: {run['frame_mean_s']:.3f} s per frame on average "
                     f"(min {run['frame_min_s']:.3f}, max {run['frame_max_s']:.3f}) over {len(run['frames'])} frames.")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "animation.md").write_text("\n".join(lines) + "\n")
    (RESULTS / "animation.json").write_text(json.dumps({"config": CONFIG, "warmup_s": warm_s, "peak_rss_mib": peak,
                                                        "threads": numba.get_num_threads(), "runs": runs,
                                                        "reference_default_still_s": still_s},
                                                       indent=2) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
