"""Frame time of the OpenGL client (examples/opengl) on this machine's GL driver beside hybridocc's.

Default scene, 640 x 480, 128 lights, 512^2 shadow maps, 16 SSAO samples.  The client's frame
is everything from the uploaded tables to the final image (host light sampling, G-buffer,
shadow maps in batches of 32 and the light loop, resolve, SSAO, filter, combination,
including readbacks); hybridocc's is ``render``'s stage times.  Each is warmed up once, then
the fastest of ``--repeats`` frames is kept.  Writes benchmarks/results/opengl.md and
opengl.json, with the GL renderer string and the load average.

    python benchmarks/bench_opengl.py [--repeats 3]
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
sys.path.insert(0, str(ROOT / "examples" / "opengl"))
SETTINGS = dict(width=640, height=480, lights=128, shadow_resolution=512, ssao_samples=16)
STAGES = ("lights", "gbuffer", "global.shadow_maps", "global.shadow_lookup", "local", "combine")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import hybridocc as ho
    import hybridocc.testing as testing
    from hybridocc_gl import Inputs, Renderer, context_unavailable

    reason = context_unavailable()
    if reason:
        sys.exit(f"bench_opengl: {reason}")
    load_before = os.getloadavg()
    scene = ho.default_scene()
    settings = ho.RenderSettings(**SETTINGS)
    ho.render(scene, settings=settings)  # warm the JIT
    cpu = []
    for _ in range(args.repeats):
        result = ho.render(scene, settings=settings)
        cpu.append(sum(result.timings[k] for k in STAGES))
    with tempfile.TemporaryDirectory() as cache:
        ref = testing.reference(settings, cache_dir=cache, shadow_maps="none")
        inp = Inputs.from_export(ref.inputs)
    renderer = Renderer()
    renderer.render(inp)  # compile, first upload
    gl, stages = [], None
    for _ in range(args.repeats):
        start = time.perf_counter()
        renderer.render(inp)
        gl.append(time.perf_counter() - start)
        if gl[-1] == min(gl):
            stages = dict(renderer.timings)
    load_after = os.getloadavg()
    out = {"settings": SETTINGS, "gl_renderer": renderer.ctx.info["GL_RENDERER"],
           "gl_version": renderer.ctx.info["GL_VERSION"], "opengl_frame_s": min(gl), "opengl_stages_s": stages,
           "hybridocc_frame_s": min(cpu), "repeats": args.repeats, "cpus": os.cpu_count(),
           "loadavg_before": load_before, "loadavg_after": load_after}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "opengl.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = ["# OpenGL client vs hybridocc, one frame", "",
             f"Default scene, {SETTINGS['width']} x {SETTINGS['height']}, {SETTINGS['lights']} lights, "
             f"{SETTINGS['shadow_resolution']}^2 maps, {SETTINGS['ssao_samples']} SSAO samples; fastest of "
             f"{args.repeats}; {os.cpu_count()} CPUs; load average {load_before[0]:.2f} before, "
             f"{load_after[0]:.2f} after.", "",
             "| implementation | frame (s) |", "|---|---|",
             f"| hybridocc (NumPy/Numba, CPU) | {min(cpu):.3f} |",
             f"| OpenGL client on {out['gl_renderer']} ({out['gl_version']}) | {min(gl):.3f} |", "",
             "OpenGL client stages (s): " + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()), ""]
    (RESULTS / "opengl.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
