"""Shadow-map pass side by side: hybridocc against Mesa llvmpipe (software OpenGL) via moderngl.

Both draw the same orthographic depth maps of the same triangles with hybridocc's own light
matrices (:func:`hybridocc.stages.shadow.fit_light_frames`): llvmpipe into one depth-only
framebuffer (DEPTH_TEST LESS, no colour attachment), cleared and redrawn per light, the
vertex shader applying the light's 3 x 4 matrix (x_ndc = 2 x_texel / R - 1, y_ndc =
2 y_texel / R - 1, z_ndc = 2 depth - 1), ``glFinish`` after the last map; hybridocc through
``iter_shadow_batches`` (batches of the default size).  The two run alternately, each keeping
its fastest of ``--repeats``, so a shared machine's load disturbs both alike.  Writes
``benchmarks/results/llvmpipe.md`` and ``llvmpipe.json``.

moderngl is an optional benchmark dependency (``pip install moderngl``; Mesa's EGL and
llvmpipe must be installed); without it, or without an EGL context, the llvmpipe column is
skipped with the reason, and hybridocc's time is still written.

    python benchmarks/bench_llvmpipe.py [--lights 128] [--resolution 512] [--repeats 5]
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

VERTEX_SHADER = """
#version 330
uniform vec4 row_x;
uniform vec4 row_y;
uniform vec4 row_z;
uniform float resolution;
in vec3 position;
void main() {
    vec4 p = vec4(position, 1.0);
    gl_Position = vec4(2.0 * dot(row_x, p) / resolution - 1.0, 2.0 * dot(row_y, p) / resolution - 1.0,
                       2.0 * dot(row_z, p) - 1.0, 1.0);
}
"""
FRAGMENT_SHADER = """
#version 330
void main() {}
"""


class Llvmpipe:
    """A depth-only moderngl renderer of the scene's triangles (raises when no context)."""

    def __init__(self, scene, resolution):
        import moderngl

        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.renderer = self.ctx.info.get("GL_RENDERER", "?")
        self.program = self.ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        vbo = self.ctx.buffer(np.ascontiguousarray(scene.vertices, np.float32).tobytes())
        ibo = self.ctx.buffer(np.ascontiguousarray(scene.faces, np.int32).astype(np.uint32).tobytes())
        self.vao = self.ctx.vertex_array(self.program, [(vbo, "3f", "position")], index_buffer=ibo, index_element_size=4)
        self.fbo = self.ctx.framebuffer(depth_attachment=self.ctx.depth_renderbuffer((resolution, resolution)))
        self.resolution = resolution
        self.moderngl = moderngl

    def draw(self, matrices):
        ctx, program = self.ctx, self.program
        self.fbo.use()
        ctx.viewport = (0, 0, self.resolution, self.resolution)
        ctx.enable(self.moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        program["resolution"].value = float(self.resolution)
        for m in matrices:
            program["row_x"].value = tuple(float(v) for v in m[0])
            program["row_y"].value = tuple(float(v) for v in m[1])
            program["row_z"].value = tuple(float(v) for v in m[2])
            self.fbo.clear(depth=1.0)
            self.vao.render(self.moderngl.TRIANGLES)
        ctx.finish()

    def depth(self):
        """The last map, (R, R) float32 window depth in [0, 1] (for a sanity check)."""
        data = self.fbo.read(attachment=-1, components=1, dtype="f4")
        return np.frombuffer(data, np.float32).reshape(self.resolution, self.resolution)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lights", type=int, default=128)
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    import hybridocc as ho
    from hybridocc.stages.shadow import default_batch_size, fit_light_frames, iter_shadow_batches

    scene = ho.default_scene()
    lights = ho.sample_probe(ho.default_probe(), args.lights)
    frames = fit_light_frames(lights.directions, scene.bounds, args.resolution)
    batch = default_batch_size(frames.resolution, len(frames))
    load_before = os.getloadavg()[0]

    def hybrid():
        last = None
        for _, maps in iter_shadow_batches(scene, frames, batch, reuse=True):
            last = maps[-1]
        return last

    try:
        gl = Llvmpipe(scene, args.resolution)
        skipped = None
    except Exception as exc:  # no moderngl, no EGL, no llvmpipe: the column is skipped
        gl, skipped = None, f"llvmpipe column skipped: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        print(skipped, file=sys.stderr)
    ours_last = hybrid()  # warm-up (JIT cache)
    agreement = None
    if gl is not None:
        gl.draw(frames.matrices)
        theirs = gl.depth()  # GL rows go up from y_window 0 = y_texel 0: the map's own rows
        covered = (ours_last < 1) | (theirs < 1)
        agreement = float(np.mean(np.abs(ours_last[covered] - theirs[covered]) < 1e-3)) if covered.any() else 1.0
    best = {"hybridocc": np.inf, "llvmpipe": np.inf}
    for _ in range(args.repeats):
        start = time.perf_counter()
        hybrid()
        best["hybridocc"] = min(best["hybridocc"], time.perf_counter() - start)
        if gl is not None:
            start = time.perf_counter()
            gl.draw(frames.matrices)
            best["llvmpipe"] = min(best["llvmpipe"], time.perf_counter() - start)
    load_after = os.getloadavg()[0]
    pairs = scene.triangle_count * args.lights
    lines = [
        f"# Shadow-map pass against Mesa llvmpipe: default scene ({scene.triangle_count} triangles), "
        f"{args.lights} maps of {args.resolution}^2",
        "",
        f"`python benchmarks/bench_llvmpipe.py --lights {args.lights} --resolution {args.resolution} "
        f"--repeats {args.repeats}`; {os.cpu_count()} CPUs; load average {load_before:.2f} before, {load_after:.2f} "
        "after; fastest of the repeats, the two renderers alternating.",
        "",
        "| renderer | s | triangles/s |",
        "|---|---|---|",
        f"| hybridocc (Numba, {batch} maps per batch) | **{best['hybridocc']:.3f}** | "
        f"{pairs / best['hybridocc'] / 1e6:.1f} M |",
    ]
    if gl is not None:
        lines += [
            f"| llvmpipe ({gl.renderer}, moderngl, depth-only FBO, glFinish) | **{best['llvmpipe']:.3f}** | "
            f"{pairs / best['llvmpipe'] / 1e6:.1f} M |",
            "",
            f"**Ratio: hybridocc is {best['llvmpipe'] / best['hybridocc']:.2f}x llvmpipe's speed on the same work.**  "
            f"Sanity check: {agreement:.1%} of the last map's covered texels agree within 1e-3 in depth "
            "(llvmpipe transforms in float32 and snaps its own way: bit equality is not expected).",
        ]
    else:
        lines += ["", skipped]
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "llvmpipe.md").write_text(text)
    (RESULTS / "llvmpipe.json").write_text(json.dumps(dict(
        best_s={k: (v if np.isfinite(v) else None) for k, v in best.items()}, lights=args.lights,
        resolution=args.resolution, triangles=scene.triangle_count, load=[load_before, load_after],
        skipped=skipped, agreement=agreement), indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
