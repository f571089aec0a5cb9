"""Can the comparison be fooled by a shifted image?  The alignment test and the over-threshold cap
measured against one-pixel shifts and against the correct GL client (docs/oracle.md, "Comparing").

For every configuration the GL client is tested on (examples/opengl/tests/configurations.py: its
``CONFIGS`` and the "edges" scene), the oracle's own reference of every layer is compared with
itself shifted by one pixel in each of the 8 directions (the vacated row and column filled by
replicating the edge, dtypes kept), under

* the **old** rule: the layer's tolerance without the alignment test and the over-threshold cap
  (``shift_test=False, max_over_threshold_fraction=1``), depth in NDC (5e-4);
* the **new** default: ``compare(ref, cand, layer=..., near_far=...)``.

It reports the share of pixels over the threshold (before the position tolerance), the share
failing after it, the alignment counts and both verdicts.  Then the same at 640 x 480 (the
default scene and settings) for final, global, depth, normal and ao; a candidate magnified by
one pixel across the image (every pixel displaced by less than one pixel, no single offset: what
the cap is for); and, when a GL context is available, the correct client's margins: its worst
over-threshold share, the ratio of the best other offset's count to the identity's, and its
view-depth relative error.

    python benchmarks/shift_study.py [--cache DIR] [--no-client] [--no-large]

Writes ``benchmarks/results/shift_study.md`` and ``shift_study.json``.  About a minute on 2 cores
with a warm cache (the 640 x 480 render is most of a cold one).
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
GL = HERE.parent / "examples" / "opengl"
sys.path[:0] = [str(GL), str(GL / "tests")]

import hybridocc  # noqa: E402
import hybridocc.testing as testing  # noqa: E402
from hybridocc.oracle.compare import compare  # noqa: E402

import configurations as C  # noqa: E402  (examples/opengl/tests)

LAYERS = ("triangle_id", "depth", "normal", "albedo", "position", "visibility", "global", "ao_raw", "ao", "final")
LARGE_LAYERS = ("final", "global", "depth", "normal", "ao")
DIRECTIONS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]


def shifted(image, dy, dx):
    """``image`` with its content moved by (dy, dx) pixels; the vacated edge replicates the border."""
    h, w = image.shape[:2]
    rows = np.clip(np.arange(h) - dy, 0, h - 1)
    cols = np.clip(np.arange(w) - dx, 0, w - 1)
    return np.ascontiguousarray(image[rows][:, cols])


def magnified(image):
    """``image`` magnified about its top-left corner so that it spans one more pixel each way:
    pixel p reads ``floor((p + 0.5) N / (N + 1))`` -- every pixel moves by 0 to 1 pixel."""
    h, w = image.shape[:2]
    rows = np.floor((np.arange(h) + 0.5) * h / (h + 1)).astype(int)
    cols = np.floor((np.arange(w) + 0.5) * w / (w + 1)).astype(int)
    return np.ascontiguousarray(image[rows][:, cols])


def planes(ref):
    camera = ref.inputs.camera
    return camera.near, camera.far


def old_rule(ref_layer, cand, layer, k):
    return compare(ref_layer, cand, layer=layer, ssao_samples=k, shift_test=False, max_over_threshold_fraction=1.0,
                   nonfinite="fail")


def new_rule(ref_layer, cand, layer, k, near_far):
    return compare(ref_layer, cand, layer=layer, ssao_samples=k, near_far=near_far, nonfinite="fail")


def figures(result):
    al = result.alignment
    return {"over": result.over_threshold_fraction, "failing": result.failing_fraction, "passed": bool(result),
            "shifted": None if result.shifted is None else list(result.shifted),
            "capped": result.over_threshold_capped, "identity": None if al is None else al["identity"],
            "best": None if al is None else al["best"], "best_offset": None if al is None else list(al["best_offset"]),
            "uninformative": result.uninformative is not None}


def shift_rows(name, ref, layers):
    """Per layer: the figures of the 8 shifts under the old and the new rule."""
    k, near_far = ref.settings.ssao_samples, planes(ref)
    out = {}
    for layer in layers:
        rows = []
        for dy, dx in DIRECTIONS:
            cand = shifted(ref[layer], dy, dx)
            rows.append({"direction": [dy, dx], "old": figures(old_rule(ref[layer], cand, layer, k)),
                         "new": figures(new_rule(ref[layer], cand, layer, k, near_far))})
        out[layer] = rows
        print(f"  {name:22s} {layer:12s} over {min(r['new']['over'] for r in rows):.2%}..."
              f"{max(r['new']['over'] for r in rows):.2%}, old passes {sum(r['old']['passed'] for r in rows)}/8, "
              f"new passes {sum(r['new']['passed'] for r in rows)}/8", flush=True)
    return out


def client_rows(refs):
    """The correct client's whole frame against every reference: per configuration and layer."""
    from hybridocc_gl import Inputs, Renderer, context_unavailable, create_context

    reason = context_unavailable()
    if reason is not None:
        print(f"no GL context ({reason}): the client's margins are not measured")
        return None
    renderer = Renderer(create_context())
    out = {}
    for name, ref in refs:
        frame = renderer.render(Inputs.from_export(ref.inputs))
        k, near_far = ref.settings.ssao_samples, planes(ref)
        rows = {layer: figures(new_rule(ref[layer], frame[layer], layer, k, near_far)) for layer in LAYERS}
        depth_ref, depth_gl = (np.asarray(x, np.float64) for x in (ref["depth"], frame["depth"]))
        near, far = near_far
        scene = (depth_ref < 1) & (depth_gl < 1)
        z_ref, z_gl = (near * far / (far - d * (far - near)) for d in (depth_ref, depth_gl))
        rows["depth"]["view_depth_max_rel"] = float((np.abs(z_gl - z_ref) / z_ref)[scene].max())
        rows["depth"]["ndc_max_abs"] = float(np.abs(depth_gl - depth_ref)[scene].max())
        rows["depth"]["background_differs"] = int(((depth_ref == 1) != (depth_gl == 1)).sum())
        out[name] = rows
    return out


def pct(x):
    return f"{100 * x:.3g} %"


def write_markdown(path, data):
    lines = ["# Shift study: one-pixel shifts against the comparison rule", "",
             f"Command: `{data['command']}` ({data['seconds']:.0f} s; hybridocc {data['version']}).", "",
             "Each reference layer compared with itself shifted by one pixel in each of the 8 directions "
             "(edge replicated).  *over*: share of pixels over the threshold before the position tolerance "
             "(least and most of the 8); *failing*: after it (most of the 8); *old passes*: shifts that pass "
             "without the alignment test and the cap (depth in NDC 5e-4); *new passes*: shifts that pass the "
             "new default; *caught by*: how the new rule fails them (A alignment test, C over-threshold cap, "
             "F failing fraction).", ""]

    def table(rows_by_config, layers):
        lines.append("| configuration | layer | over (least .. most) | failing (most) | old passes | new passes "
                     "| caught by | alignment: identity (least) / best other (most) |")
        lines.append("|---|---|---|---|---|---|---|---|")
        for config, by_layer in rows_by_config.items():
            for layer in layers:
                rows = by_layer[layer]
                new = [r["new"] for r in rows]
                old = [r["old"] for r in rows]
                how = set()
                for r in new:
                    if r["shifted"]:
                        how.add("A")
                    if r["capped"]:
                        how.add("C")
                    if r["failing"] > 0.001:
                        how.add("F")
                counts = [(r["identity"], r["best"]) for r in new if r["identity"] is not None]
                worst = (min(c[0] for c in counts), max(c[1] for c in counts)) if counts else None
                note = " (constant: uninformative)" if new[0]["uninformative"] else ""
                lines.append(f"| {config} | `{layer}`{note} | {pct(min(r['over'] for r in new))} .. "
                             f"{pct(max(r['over'] for r in new))} | {pct(max(r['failing'] for r in new))} | "
                             f"{sum(r['passed'] for r in old)}/8 | {sum(r['passed'] for r in new)}/8 | "
                             f"{''.join(sorted(how)) or '-'} | "
                             f"{'' if worst is None else f'{worst[0]} / {worst[1]}'} |")
    lines += ["## The GL client's configurations", ""]
    table(data["shifts"], LAYERS)
    if data.get("large"):
        lines += ["", "## 640 x 480, the default scene and settings", ""]
        table(data["large"], LARGE_LAYERS)
    lines += ["", "## Magnified by one pixel across the image (`final`)", "",
              "Pixel p reads the reference at floor((p + 0.5) N / (N + 1)): every pixel displaced by 0 to 1 "
              "pixel, so no single offset explains it.", "",
              "| configuration | over | failing | passes without alignment test and cap | alignment: identity / best "
              "| passes the new default |", "|---|---|---|---|---|---|"]
    for config, row in data["magnified"].items():
        lines.append(f"| {config} | {pct(row['new']['over'])} | {pct(row['new']['failing'])} | "
                     f"{'yes' if row['old']['passed'] else 'no'} | {row['new']['identity']} / {row['new']['best']} | "
                     f"{'yes' if row['new']['passed'] else 'no'} |")
    client = data.get("client")
    if client:
        lines += ["", "## The correct GL client (whole frame), under the new default", "",
                  "Alignment counts: pixels over the threshold at the identity (most over the configurations), at "
                  "the best other offset (least), and the least ratio best / identity where the identity counts "
                  "any (the test flags a ratio under 1/2).", "",
                  "| layer | worst over | worst failing | identity (most) | best other (least) | least best / identity "
                  "| passes everywhere |", "|---|---|---|---|---|---|---|"]
        for layer in LAYERS:
            rows = [client[c][layer] for c in client]
            ratios = [r["best"] / r["identity"] for r in rows if r["identity"]]
            least = f"{min(ratios):.3g}" if ratios else "(identity 0)"
            lines.append(f"| `{layer}` | {pct(max(r['over'] for r in rows))} | {pct(max(r['failing'] for r in rows))} "
                         f"| {max(r['identity'] for r in rows)} | {min(r['best'] for r in rows)} | {least} "
                         f"| {'yes' if all(r['passed'] and not r['shifted'] for r in rows) else 'NO'} |")
        depth = [client[c]["depth"] for c in client]
        lines += ["", f"Depth: view-depth relative error at most {max(r['view_depth_max_rel'] for r in depth):.3g} "
                      f"(NDC: {max(r['ndc_max_abs'] for r in depth):.3g}); background pixels that differ: "
                      f"{sum(r['background_differs'] for r in depth)}."]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", default="/tmp/hybridocc-shift-study", help="reference cache (default: %(default)s)")
    ap.add_argument("--no-client", action="store_true", help="skip the GL client's margins")
    ap.add_argument("--no-large", action="store_true", help="skip the 640 x 480 render")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    factory = lambda **kw: testing.reference(cache_dir=args.cache, **kw)  # noqa: E731
    refs = [(name, C.reference(factory, name)) for name in C.CONFIGS] + [("edges", C.edges_reference(factory))]
    data = {"command": "python benchmarks/shift_study.py" + "".join(f" {a}" for a in (argv or sys.argv[1:])),
            "version": hybridocc.__version__,
            "shifts": {}, "magnified": {}}
    for name, ref in refs:
        data["shifts"][name] = shift_rows(name, ref, LAYERS)
        k = ref.settings.ssao_samples
        cand = magnified(ref["final"])
        data["magnified"][name] = {"old": figures(old_rule(ref["final"], cand, "final", k)),
                                   "new": figures(new_rule(ref["final"], cand, "final", k, planes(ref)))}
    if not args.no_large:
        large = factory(scene="default", width=640, height=480)
        data["large"] = {"default-640x480": shift_rows("default-640x480", large, LARGE_LAYERS)}
        k = large.settings.ssao_samples
        cand = magnified(large["final"])
        data["magnified"]["default-640x480"] = {"old": figures(old_rule(large["final"], cand, "final", k)),
                                                "new": figures(new_rule(large["final"], cand, "final", k,
                                                                        planes(large)))}
    if not args.no_client:
        data["client"] = client_rows(refs)
    data["seconds"] = time.perf_counter() - start
    out = HERE / "results"
    (out / "shift_study.json").write_text(json.dumps(data, separators=(",", ":")) + "\n")
    write_markdown(out / "shift_study.md", data)
    print(f"wrote {out / 'shift_study.md'} ({data['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
