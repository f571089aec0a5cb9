"""Measure the client against the oracle: the per-layer table and the seeded-bug table (Markdown).

    python examples/opengl/measure.py [--cache DIR] [--bugs-only | --layers-only]

Uses the configurations of tests/configurations.py and the checks of tests/checks.py (the
same as the tests), references from hybridocc.testing's cache (default
examples/opengl/.pytest_cache/d/hybridocc, the one the tests fill).
"""
import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE / "tests")]

import hybridocc.testing as testing  # noqa: E402
from hybridocc.oracle.compare import default_tolerance  # noqa: E402

import checks  # noqa: E402
import configurations as C  # noqa: E402
from hybridocc_gl import BUGS, Inputs, Renderer, create_context  # noqa: E402

ORDER = [*C.CONFIGS, "edges"]


def references(cache):
    factory = lambda **kw: testing.reference(cache_dir=cache, **kw)  # noqa: E731
    for name in ORDER:
        yield name, (C.edges_reference(factory) if name == "edges" else C.reference(factory, name))


def _tol(layer, k):
    t = default_tolerance(layer, ssao_samples=k)
    parts = [f"{t.max_abs:g}"] + ([f"+ {t.max_rel:g} rel"] if t.max_rel else [])
    return " ".join(parts) + f", pos {t.position_tolerance}, {100 * t.max_failing_fraction:g} %"


def layer_table(refs, ctx):
    r = Renderer(ctx)
    rows = {}
    for name, ref in refs:
        inp = Inputs.from_export(ref.inputs)
        whole = r.render(inp)
        maps = r.shadow_maps(inp, ref.inputs["shadow_map_indices"])
        fed = r.global_pass(inp, ref.buffers, inp.light_directions, inp.light_irradiance,
                            maps=ref.inputs["shadow_maps"])
        fed["ao_raw"] = r.ssao(inp, ref["depth"])
        fed["ao"] = r.filter(inp, ref["ao_raw"], ref["depth"])
        fed["final"] = r.combine(inp, ref["global"], ref["ao"])
        res = checks.all_layers(ref, whole, maps)
        res_fed = {k: checks.compare(ref[k], fed[k], layer=k, ssao_samples=ref.settings.ssao_samples)
                   for k in ("position", "visibility", "global", "ao_raw", "ao", "final")}
        for layer, c in res.items():
            row = rows.setdefault(layer, {"max": 0.0, "over": 0.0, "fail": 0.0, "fed": None, "ok": True})
            row["max"] = max(row["max"], c.max_abs_error)
            row["over"] = max(row["over"], c.over_threshold_fraction)
            row["fail"] = max(row["fail"], c.failing_fraction)
            row["ok"] &= bool(c)
            if layer in res_fed:
                f = res_fed[layer]
                row["fed"] = max(row["fed"] or 0.0, f.max_abs_error)
                row["ok"] &= bool(f)
    k = 16
    print("| layer | default tolerance (abs, rel, position, failing) | max abs error, whole frame | "
          "max abs error, fed with the oracle's inputs | worst share over the threshold / failing | passes |")
    print("|---|---|---|---|---|---|")
    for layer, row in rows.items():
        tol = _tol(layer, k) if layer in checks.IMAGE_LAYERS else "tests/checks.py"
        fed = "" if row["fed"] is None else f"{row['fed']:.2g}"
        print(f"| `{layer}` | {tol} | {row['max']:.2g} | {fed} | {100 * row['over']:.3g} % / "
              f"{100 * row['fail']:.3g} % | {'yes' if row['ok'] else 'NO'} |")


def bug_table(refs, ctx):
    refs = list(refs)
    print("| seeded bug (`HYBRIDOCC_GL_BUG=`) | what it does | layers failing at the default tolerances "
          "(configurations failing, of 7) |")
    print("|---|---|---|")
    for bug, (what, touched) in BUGS.items():
        r = Renderer(ctx, bugs={bug})
        count = {}
        for name, ref in refs:
            inp = Inputs.from_export(ref.inputs)
            out = r.render(inp)
            maps = r.shadow_maps(inp, ref.inputs["shadow_map_indices"])
            for layer in checks.failing(checks.all_layers(ref, out, maps)):
                count[layer] = count.get(layer, 0) + 1
        cells = ", ".join(f"{layer} ({n})" for layer, n in count.items()) or "NONE"
        print(f"| `{bug}` | {what} | {cells} |", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", default=str(HERE / ".pytest_cache" / "d" / "hybridocc"))
    ap.add_argument("--bugs-only", action="store_true")
    ap.add_argument("--layers-only", action="store_true")
    args = ap.parse_args()
    ctx = create_context()
    refs = list(references(args.cache))
    if not args.bugs_only:
        layer_table(refs, ctx)
        print()
    if not args.layers_only:
        bug_table(refs, ctx)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
