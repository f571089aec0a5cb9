"""Measure the client against the oracle: the per-layer table and the seeded-bug table (Markdown).

    python examples/opengl/measure.py [--cache DIR] [--bugs-only | --layers-only] [--bugs A,B]

Uses the configurations of tests/configurations.py (each with its Renderer batch size) and
the checks of tests/checks.py (the same as the tests), references from hybridocc.testing's
cache (default examples/opengl/.pytest_cache/d/hybridocc, the one the tests fill).  Every
table of the README's and docs/oracle.md's "GL client" sections comes from here.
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
from hybridocc_gl import BUG_CLASSES, BUGS, Inputs, Renderer, create_context  # noqa: E402

ORDER = [*C.CONFIGS, "edges"]


def references(cache):
    factory = lambda **kw: testing.reference(cache_dir=cache, **kw)  # noqa: E731
    for name in ORDER:
        yield name, (C.edges_reference(factory) if name == "edges" else C.reference(factory, name))


def _tol(layer):
    t = default_tolerance(layer)
    abs_part = "2/K" if layer == "ao_raw" else f"{t.max_abs:g}"
    parts = ([abs_part] if t.max_abs or not t.max_rel or layer == "ao_raw" else []) + \
        ([f"{'+ ' if t.max_abs else ''}{t.max_rel:g} rel"] if t.max_rel else [])
    if layer == "depth":
        parts.append("(view depth)")
    cap = getattr(t, "max_over_threshold_fraction", None)
    cap = "" if cap is None else f", {100 * cap:g} % over"
    return " ".join(parts) + f", pos {t.position_tolerance}, {100 * t.max_failing_fraction:g} %{cap}"


class Renderers:
    """One compiled Renderer per (bugs, batch size)."""

    def __init__(self, ctx):
        self.ctx, self.cache = ctx, {}

    def get(self, bugs, name):
        key = (frozenset(bugs), C.batch_size(name))
        if key not in self.cache:
            self.cache[key] = Renderer(self.ctx, bugs=key[0], batch_size=key[1])
        return self.cache[key]

    def release(self):
        for r in self.cache.values():
            r.release()
        self.cache.clear()


def run(renderer, ref, fed=True):
    """(whole-frame checks, fed-stage checks or {}) of one renderer on one reference."""
    inp = Inputs.from_export(ref.inputs)
    whole = checks.all_layers(ref, renderer.render(inp), renderer.shadow_maps(inp, ref.inputs["shadow_map_indices"]))
    return whole, (checks.fed_layers(ref, checks.fed_outputs(renderer, ref, inp)) if fed else {})


def layer_table(refs, renderers):
    rows = {}
    for name, ref in refs:
        res, res_fed = run(renderers.get((), name), ref)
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
    print(f"Over the {len(ORDER)} configurations ({', '.join(ORDER)}).\n")
    print("| layer | default tolerance (abs, rel, position, failing) | max abs error, whole frame | "
          "max abs error, fed with the oracle's inputs | worst share over the threshold / failing | passes |")
    print("|---|---|---|---|---|---|")
    for layer, row in rows.items():
        tol = _tol(layer) if layer in checks.IMAGE_LAYERS else "tests/checks.py"
        fed = "" if row["fed"] is None else f"{row['fed']:.2g}"
        largest = "(ids)" if layer == "triangle_id" else f"{row['max']:.2g}"
        print(f"| `{layer}` | {tol} | {largest} | {fed} | {100 * row['over']:.3g} % / "
              f"{100 * row['fail']:.3g} % | {'yes' if row['ok'] else 'NO'} |")


def _share(c):
    """'failing share / allowed share', and why else it fails: shifted, or over the cap."""
    allowed = c.tolerance.max_failing_fraction
    text = f"{c.failing} px / 0" if allowed == 0 else f"{100 * c.failing_fraction:.3g} % / {100 * allowed:g} %"
    cap = getattr(c.tolerance, "max_over_threshold_fraction", None)
    if cap is not None:
        text += f", {100 * c.over_threshold_fraction:.3g} % over / cap {100 * cap:g} %"
    if getattr(c, "shifted", None) is not None:
        text += f", looks shifted by {tuple(int(v) for v in c.shifted)}"
    return text


def _margin(results):
    """The failing comparison furthest over its allowance (or, if none fails, the touched layer
    closest to failing): 'configuration layer: failing share / allowed share, ...'."""
    def ratio(c):
        allowed = c.tolerance.max_failing_fraction
        cap = getattr(c.tolerance, "max_over_threshold_fraction", None)
        fail = c.failing_fraction / allowed if allowed else float(c.failing) * 1e6
        return max(fail, c.over_threshold_fraction / cap if cap else 0.0), c.over_threshold_fraction
    failing = [(k, c) for k, c in results if not c]
    key, c = max(failing or results, key=lambda kc: ratio(kc[1]))
    return f"{key}: {_share(c)}" + ("" if failing else " (passes)")


def _rules(whole, fed):
    """Which rules fail: the failing share (after the position tolerance), the alignment test, the
    over-threshold cap, a fed-stage tolerance."""
    rules = []
    if any(c.failing > c.tolerance.max_failing_fraction * c.pixels or c.nonfinite.get("pixels") for c in whole):
        rules.append("failing share")
    if any(getattr(c, "shifted", None) is not None for c in whole):
        rules.append("alignment")
    if any(getattr(c, "over_threshold_capped", False) for c in whole):
        rules.append("cap")
    if any(not c for c in fed):
        rules.append("fed")
    return ", ".join(rules) or "none"


def bug_table(refs, renderers, bugs):
    refs = list(refs)
    n = len(refs)
    print(f"| seeded bug (`HYBRIDOCC_GL_BUG=`) | class | what it does | layers failing, whole frame "
          f"(configurations failing, of {n}) | fed stages failing (of {n - 1}) | rules that fail it | margin: worst "
          "failing / allowed |")
    print("|---|---|---|---|---|---|---|")
    for bug in bugs:
        what, touched = BUGS[bug]
        count, count_fed, results, whole, fed = {}, {}, [], [], []
        for name, ref in refs:
            res, res_fed = run(renderers.get({bug}, name), ref, fed=name != "edges")
            whole += list(res.values())
            fed += list(res_fed.values())
            for tally, r, where in ((count, res, name), (count_fed, res_fed, f"{name} fed")):
                for layer in checks.failing(r):
                    tally[layer] = tally.get(layer, 0) + 1
                results += [(f"{where} {k}", c) for k, c in r.items() if k in touched]
        cells = [", ".join(f"{layer} ({k})" for layer, k in tally.items()) or "none" for tally in (count, count_fed)]
        print(f"| `{bug}` | {BUG_CLASSES[bug]} | {what} | {cells[0]} | {cells[1]} | {_rules(whole, fed)} | "
              f"{_margin(results)} |", flush=True)
        renderers.release()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", default=str(HERE / ".pytest_cache" / "d" / "hybridocc"))
    ap.add_argument("--bugs-only", action="store_true")
    ap.add_argument("--layers-only", action="store_true")
    ap.add_argument("--bugs", default="", help="comma-separated seeded bugs (default: all)")
    args = ap.parse_args()
    bugs = [b for b in args.bugs.split(",") if b] or list(BUGS)
    unknown = set(bugs) - set(BUGS)
    if unknown:
        ap.error(f"unknown seeded bug(s) {sorted(unknown)}")
    renderers = Renderers(create_context())
    refs = list(references(args.cache))
    if not args.bugs_only:
        layer_table(refs, renderers)
        print()
    if not args.layers_only:
        bug_table(refs, renderers, bugs)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
