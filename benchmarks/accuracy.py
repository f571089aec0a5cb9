"""Accuracy of hybrid self shadowing against the ray-cast ground truth (hybridocc.truth).

Design (about 4-8 minutes on 2 cores, 4.2 in the committed run; shadow-map cost does not shrink with the
image, so the sweep, not the image, is what is budgeted):

* scenes: the built-in ``default``, ``sphere``, ``plane`` and the study's thin-occluder
  ``fins`` (:mod:`hybridocc.scenes.study`), each under the built-in default probe (a sky with a
  strong sun: the "unbalanced" probe), 320 x 240, the automatic camera;
* per scene, a full **lights x shadow resolution** grid, {32, 128, 512, 2048} x
  {128, 256, 512, 1024}, with the lookup noise on (radius 1.5 texels), plus the noise **off**
  along both axes through the baseline (128 lights, 512^2): 23 renders;
* every render gives three images for free: **hybrid** = global x ao (local part on),
  **global only** (local part off) and **AO alone x unshadowed light** = ao x the global pass
  with visibility 1 (same N lights);
* truth level "probe" (the target; M = 4096 stratified samples x 2 repeats per pixel, error
  measured from the repeats' spread) and level "lights" for each N (exact visibility of the
  same lights: isolates the shadow-map error);
* a control: every scene under a **uniform** white probe (balanced), baseline
  configuration only, to see whether AO alone is competitive when the probe has no sun;
* metrics per image against the truth: relative RMSE, mean absolute error (linear units),
  SSIM (scikit-image, Wang et al. settings, data range = truth max - min), and time per frame
  (gbuffer + global + local + combine as the pipeline reports them, on the sweep worker that
  rendered the entry: one Numba thread on the default local cluster; 'lights' is per probe);
* light bleeding (fins): the region where the global part's visibility exceeds the exact
  visibility of the same lights by more than 0.05; errors there with and without the local
  part, and the signed relative bias ``mean(x - y) / mean(y)``.

The renders and truths are one sweep (:mod:`hybridocc.sweep`, docs/sweep.md) into a store:
they run on a local Dask cluster (or ``--scheduler``), and a rerun with ``--store DIR`` skips what
is there; the metrics are computed afterwards from the store's entries.

Writes ``benchmarks/results/accuracy.md``, ``accuracy.json``, ``accuracy.png`` (curves) and
``accuracy_fins.png`` (bleeding images).

    python benchmarks/accuracy.py            # the study (about 4-8 min on 2 cores)
    python benchmarks/accuracy.py --quick    # a 1-minute smoke run (small images and sweeps)
    python benchmarks/accuracy.py --store refs/accuracy --workers 2   # keep the store; resume
"""
import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
LIGHTS = (32, 128, 512, 2048)
RESOLUTIONS = (128, 256, 512, 1024)
BASE_LIGHTS, BASE_RES = 128, 512
NOISE_ON, NOISE_OFF = 1.5, 0.0
SCENES = ("default", "sphere", "plane", "fins")
BLEED_THRESHOLD = 0.05


def configurations(lights, resolutions, base_lights, base_res):
    """The sweep: the full grid with noise on, plus noise off through the baseline."""
    configs = [(n, r, NOISE_ON) for n in lights for r in resolutions]
    configs += [(n, base_res, NOISE_OFF) for n in lights]
    configs += [(base_lights, r, NOISE_OFF) for r in resolutions if r != base_res]
    return configs


def sweep_spec(scenes, *, width, height, samples, repeats, configs):
    """The study's renders and truths as a sweep spec (listed entries): per scene and probe the
    truth at level "probe", the truth at level "lights" for each N, and the renders; the
    uniform probe gets the baseline only.  The truths come first: they are the longest entries,
    so starting them first balances the workers."""
    truths, lights_truths, renders = [], [], []
    for name in scenes:
        for probe, grid in (("uniform", [(BASE_LIGHTS, BASE_RES, NOISE_ON)]), ("default", configs)):
            truths.append({"scene": name, "probe": probe, "method": "truth", "level": "probe", "samples": samples,
                           "repeats": repeats})
            lights_truths += [{"scene": name, "probe": probe, "method": "truth", "level": "lights", "lights": n}
                              for n in sorted({n for n, _, _ in grid})]
            renders += [{"scene": name, "probe": probe, "method": "render", "lights": n, "shadow_res": r,
                         "noise_radius": noise} for n, r, noise in grid]
    return {"sweep": {"name": "accuracy"}, "fixed": {"width": width, "height": height},
            "entries": truths + lights_truths + renders}


def entry_lookup(spec, keys, store):
    """``(scene, probe, what) -> StoreEntry`` for the points of ``spec`` (``what``: "truth_probe",
    ("truth_lights", N) or (N, R, noise))."""
    table = {}
    for point, key in zip(spec["entries"], keys):
        if point["method"] == "render":
            what = (point["lights"], point["shadow_res"], point["noise_radius"])
        else:
            what = "truth_probe" if point["level"] == "probe" else ("truth_lights", point["lights"])
        table[(point["scene"], point["probe"], what)] = store.entry(key)
    return table


def relative_bias(image, reference, mask):
    x = np.asarray(image, np.float64)[mask]
    y = np.asarray(reference, np.float64)[mask]
    return float((x - y).mean() / y.mean()) if mask.any() and y.mean() > 0 else float("nan")


def study_scene(name, probe, probe_name, *, width, height, samples, repeats, configs, log, entries, exact_ao=None):
    """Metrics of one scene from its truths and renders in the store (``entries``, see
    :func:`entry_lookup`); returns (rows, scene summary, images for figures).

    ``exact_ao``: (H, W) ray-cast ambient occlusion (the visibility of the truth under a uniform
    probe); adds the variant "ideal_ao" = exact AO x the truth's unshadowed light.
    """
    import hybridocc as ho
    from hybridocc import truth

    scene = ho.get_scene(name)
    cam = ho.frame_bounds(scene.bounds, width, height)
    g = ho.rasterize(scene, cam)
    covered = g.covered
    entry = entries[(name, probe_name, "truth_probe")]
    tb, manifest = entry.outputs, entry.manifest
    truth_b_s = sum(manifest["timings_s"].values())
    stats = manifest["truth"]
    ref = tb["final"]
    log(f"  {name}/{probe_name}: truth level probe, M = {samples} x {repeats}: {truth_b_s:.1f} s, "
        f"{stats['rays'] / 1e6:.1f} M rays, relative standard error {stats['relative_stderr']:.2e}")
    summary = {"scene": name, "probe": probe_name, "triangles": int(scene.triangle_count),
               "covered_pixels": int(covered.sum()), "truth_probe_s": truth_b_s, "truth": stats}
    lights_needed = sorted({n for n, _, _ in configs})
    light_sets, truth_a, unshadowed = {}, {}, {}
    summary["truth_lights_s"] = {}
    for n in lights_needed:
        light_sets[n] = ho.sample_probe(probe, n)
        entry = entries[(name, probe_name, ("truth_lights", n))]
        truth_a[n] = entry.outputs
        summary["truth_lights_s"][n] = sum(entry.manifest["timings_s"].values())
        clock = time.perf_counter()
        unshadowed[n] = (truth.unshadowed_global(g, cam, light_sets[n]), time.perf_counter() - clock)
        light_error = truth.error_metrics(truth_a[n]["global"], ref)
        summary.setdefault("exact_visibility_lights", {})[n] = light_error
    log(f"  {name}/{probe_name}: truth level lights for N = {lights_needed}: "
        f"{sum(summary['truth_lights_s'].values()):.1f} s")
    rows = []
    images = {"truth": ref, "truth_stderr": tb["stderr"], "visibility": tb["visibility"]}
    if exact_ao is not None:
        m = truth.error_metrics(tb["unshadowed"] * exact_ao[..., None], ref)
        rows.append({"scene": name, "probe": probe_name, "lights": None, "shadow_res": None, "noise": None,
                     "variant": "ideal_ao", "frame_s": None, "rel_rmse": m["rel_rmse"], "mae": m["mae"],
                     "ssim": m["ssim"], "rel_bias": relative_bias(tb["unshadowed"] * exact_ao[..., None], ref,
                                                                  covered)})
    for n, res, noise in configs:
        entry = entries[(name, probe_name, (n, res, noise))]
        r, t = entry.outputs, entry.manifest["timings_s"]
        frame_hybrid = t["gbuffer"] + t["global"] + t["local"] + t["combine"]
        unsh, unsh_s = unshadowed[n]
        ao_only = unsh * r["ao"][..., None]
        variants = {
            "hybrid": (r["final"], frame_hybrid),
            "global": (r["global"], t["gbuffer"] + t["global"]),
            "ao_only": (ao_only, t["gbuffer"] + t["local"] + unsh_s),
        }
        bleed = covered & (r["visibility"] > truth_a[n]["visibility"] + BLEED_THRESHOLD)
        for variant, (image, seconds) in variants.items():
            if variant == "ao_only" and (res, noise) != (BASE_RES, NOISE_ON):
                continue  # AO alone does not depend on the shadow maps: once per N
            m = truth.error_metrics(image, ref)
            row = {"scene": name, "probe": probe_name, "lights": n, "shadow_res": res if variant != "ao_only" else None,
                   "noise": noise if variant != "ao_only" else None, "variant": variant, "frame_s": seconds,
                   "rel_rmse": m["rel_rmse"], "mae": m["mae"], "ssim": m["ssim"],
                   "rel_bias": relative_bias(image, ref, covered)}
            if variant == "global":
                row["rel_rmse_vs_lights_truth"] = truth.error_metrics(image, truth_a[n]["global"])["rel_rmse"]
            if variant != "ao_only":
                row["bleed_fraction"] = float(bleed.sum() / covered.sum())
                if bleed.sum() >= 10:
                    mb = truth.error_metrics(image, ref, mask=bleed)
                    row.update(bleed_rel_rmse=mb["rel_rmse"], bleed_mae=mb["mae"],
                               bleed_rel_bias=relative_bias(image, ref, bleed),
                               rest_rel_rmse=truth.error_metrics(image, ref, mask=covered & ~bleed)["rel_rmse"])
            rows.append(row)
            if variant == "hybrid":
                hybrid_rel = m["rel_rmse"]
        if name == "fins" and (n, res) in ((BASE_LIGHTS, 128), (BASE_LIGHTS, BASE_RES)) and noise == NOISE_ON:
            images[f"global_{res}"], images[f"hybrid_{res}"], images[f"bleed_{res}"] = r["global"], r["final"], bleed
            images["ao"], images["ao_only"] = r["ao"], ao_only
        log(f"    N = {n:4d}, R = {res:4d}, noise {noise:.1f}: {frame_hybrid:.2f} s/frame, hybrid rel. RMSE "
            f"{hybrid_rel:.4f}")
    return rows, summary, images


# ---------------------------------------------------------------------------------------------
# report


def _fmt(x, digits=4):
    if x is None:
        return "-"
    if isinstance(x, float) and not np.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def _find(rows, **keys):
    for row in rows:
        if all(row.get(k) == v for k, v in keys.items()):
            return row
    return None


def _slope(xs, ys):
    ok = [(x, y) for x, y in zip(xs, ys) if y is not None and y > 0]
    return float(np.polyfit(np.log([x for x, _ in ok]), np.log([y for _, y in ok]), 1)[0]) if len(ok) >= 2 else None


def findings(rows, summaries, base_lights, base_res, lights, resolutions):
    """The three questions (and the noise), answered from the numbers; the sentences are chosen by the data."""
    out = []
    # 1. light bleeding ---------------------------------------------------------------------
    fins = [r for r in rows if r["scene"] == "fins" and r["probe"] == "default"]
    lines, pairs = [], []
    for res in resolutions:
        for noise in (NOISE_ON, NOISE_OFF):
            g = _find(fins, lights=base_lights, shadow_res=res, noise=noise, variant="global")
            h = _find(fins, lights=base_lights, shadow_res=res, noise=noise, variant="hybrid")
            if g is None or h is None or "bleed_rel_rmse" not in g:
                continue
            pairs.append((res, noise, g, h))
            lines.append(f"| {res} | {noise:.1f} | {100 * g['bleed_fraction']:.2f} % | {_fmt(g['bleed_rel_rmse'])} | "
                         f"{_fmt(h['bleed_rel_rmse'])} | {_fmt(g['bleed_rel_bias'], 3)} | {_fmt(h['bleed_rel_bias'], 3)} | "
                         f"{_fmt(g['rest_rel_rmse'])} | {_fmt(h['rest_rel_rmse'])} | {_fmt(g['rel_rmse'])} | "
                         f"{_fmt(h['rel_rmse'])} |")
    out.append("### 1. Does the local part reduce light bleeding? (thin-occluder scene `fins`)\n")
    out.append(f"Bleeding region: covered pixels where the global part's visibility exceeds the exact visibility of "
               f"the same {base_lights} lights by more than {BLEED_THRESHOLD} (light the shadow maps let through).  "
               "Errors against the probe truth; 'bias' is mean(x - y) / mean(y) over the region (positive = too "
               "bright); 'rest' = the other covered pixels; 'whole' = all covered pixels.\n")
    out.append("| shadow res | noise | region | rel. RMSE global | rel. RMSE hybrid | bias global | bias hybrid | "
               "rest: global | rest: hybrid | whole: global | whole: hybrid |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|")
    out.extend(lines)
    if pairs:
        n = len(pairs)
        bias_down = sum(h["bleed_rel_bias"] < g["bleed_rel_bias"] for _, _, g, h in pairs)
        rmse_down = sum(h["bleed_rel_rmse"] < g["bleed_rel_rmse"] for _, _, g, h in pairs)
        rest_up = sum(h["rest_rel_rmse"] > g["rest_rel_rmse"] for _, _, g, h in pairs)
        whole_down = [(r, nz) for r, nz, g, h in pairs if h["rel_rmse"] < g["rel_rmse"]]
        cut = [1 - h["bleed_rel_bias"] / g["bleed_rel_bias"] for _, _, g, h in pairs if g["bleed_rel_bias"] > 0]
        still = sum(h["bleed_rel_bias"] > 0 for _, _, g, h in pairs)
        verdict = "Yes, partly" if bias_down == n else "Only sometimes" if bias_down else "No"
        out.append(f"\n**{verdict}.**  In the bleeding region the local part lowers the excess brightness in "
                   f"{bias_down} of {n} configurations (it removes {100 * min(cut):.0f}-{100 * max(cut):.0f} % of the "
                   f"bias) and the rel. RMSE in {rmse_down} of {n}: the SSAO darkens the contact areas where the "
                   f"shadow-map bias lets light through.  It never removes the bleeding (the bias stays positive in "
                   f"{still} of {n}), and it darkens correctly lit pixels too: outside the region the error grows in "
                   f"{rest_up} of {n} configurations (over-occlusion, which the paper names as the method's main "
                   f"problem).  Over the whole image the hybrid beats the global part alone only in "
                   f"{len(whole_down)} of {n} configurations"
                   + (f" ({', '.join(f'{r}^2 noise {nz:g}' for r, nz in whole_down)}), i.e. where bleeding is "
                      "widespread." if whole_down else "."))
    # 2. hybrid vs AO alone -----------------------------------------------------------------
    out.append("\n### 2. Does hybrid beat AO alone under an unbalanced probe?\n")
    out.append(f"Baseline: {base_lights} lights, {base_res}^2 maps, noise 1.5.  'SSAO alone' = the local part x "
               "unshadowed light from the same lights (what the pipeline shows without its global part); "
               "'ideal AO alone' = exact ray-cast ambient occlusion (cosine-weighted, unbounded distance: the "
               "truth's visibility under a uniform probe) x the exact unshadowed light -- the best any AO can do, "
               "so its error is that of the AO assumption itself (light arriving evenly), and it is exact under a "
               "uniform probe.\n")
    out.append("| scene | probe | hybrid rel. RMSE | SSAO alone rel. RMSE | ideal AO alone rel. RMSE | hybrid SSIM | "
               "SSAO alone SSIM | ideal AO SSIM | hybrid better than SSAO alone? |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    wins = {"default": [0, 0], "uniform": [0, 0]}
    ratio_ssao, ratio_ideal = [], []
    for s in summaries:
        h = _find(rows, scene=s["scene"], probe=s["probe"], lights=base_lights, shadow_res=base_res, noise=NOISE_ON,
                  variant="hybrid")
        a = _find(rows, scene=s["scene"], probe=s["probe"], lights=base_lights, variant="ao_only")
        if h is None or a is None:
            continue
        ideal = _find(rows, scene=s["scene"], probe=s["probe"], variant="ideal_ao") or {}
        tie = abs(h["rel_rmse"] - a["rel_rmse"]) <= 1e-3 * max(h["rel_rmse"], a["rel_rmse"])
        better = h["rel_rmse"] < a["rel_rmse"] and not tie
        if not tie:
            wins[s["probe"]][0] += better
            wins[s["probe"]][1] += 1
            if s["probe"] == "default":
                ratio_ssao.append(a["rel_rmse"] / h["rel_rmse"])
                if ideal:
                    ratio_ideal.append(ideal["rel_rmse"] / h["rel_rmse"])
        ideal_rmse = _fmt(ideal.get("rel_rmse")) if ideal else "exact by construction"
        out.append(f"| {s['scene']} | {s['probe']} | {_fmt(h['rel_rmse'])} | {_fmt(a['rel_rmse'])} | {ideal_rmse} | "
                   f"{_fmt(h['ssim'])} | {_fmt(a['ssim'])} | {_fmt(ideal.get('ssim')) if ideal else '-'} | "
                   f"{'tie' if tie else 'yes' if better else 'no'} |")
    w, n = wins["default"]
    text = (f"\n**{'Yes' if n and w == n else 'Partly' if w else 'No'}.**  Under the default (sun) probe the hybrid is "
            f"closer to the truth than SSAO alone in {w} of {n} scenes that cast shadows (the plane is a tie: nothing "
            "to shadow, nothing for SSAO to find)")
    if ratio_ssao:
        text += f", with {min(ratio_ssao):.1f}-{max(ratio_ssao):.1f}x smaller rel. RMSE"
    text += "."
    if ratio_ideal:
        text += (f"  Even ideal, ray-cast AO has {min(ratio_ideal):.1f}-{max(ratio_ideal):.1f}x the hybrid's error "
                 "there: that is the paper's Fig. 2 argument -- AO assumes light arrives evenly, and a strong sun "
                 "breaks it.")
    w2, n2 = wins["uniform"]
    if n2:
        text += (f"  Under the uniform probe (control) ideal AO is exact, yet the pipeline's SSAO alone still loses "
                 f"in {w2} of {n2} scenes: most of SSAO alone's error is its short radius (it misses the large "
                 "shadows), not the probe.")
    out.append(text)
    # 3. lights -----------------------------------------------------------------------------
    out.append("\n### 3. How does the error fall with the number of lights?\n")
    out.append(f"Relative RMSE against the probe truth at {base_res}^2 maps, noise 1.5.  'exact' = the same lights "
               "with exact visibility (truth level 'lights'): the light-discretisation error alone.  Slope = "
               "least-squares exponent of rel. RMSE ~ N^slope over all N.\n")
    out.append("| scene | " + " | ".join(f"N = {n}" for n in lights) + " | slope |")
    out.append("|---" * (len(lights) + 2) + "|")
    slopes = {}
    for s in summaries:
        if s["probe"] != "default":
            continue
        for label in ("hybrid", "global", "exact"):
            if label == "exact":
                vals = [s["exact_visibility_lights"].get(n, {}).get("rel_rmse") for n in lights]
            else:
                vals = [(_find(rows, scene=s["scene"], probe="default", lights=n, shadow_res=base_res,
                               noise=NOISE_ON, variant=label) or {}).get("rel_rmse") for n in lights]
            slopes[(s["scene"], label)] = (_slope(lights, vals), vals)
            out.append(f"| {s['scene']} ({label}) | " + " | ".join(_fmt(v) for v in vals) +
                       f" | {_fmt(slopes[(s['scene'], label)][0], 2)} |")
    shadowed = [sc for sc in ("default", "sphere", "fins") if (sc, "hybrid") in slopes]
    if shadowed:
        hs = [slopes[(sc, "hybrid")][0] for sc in shadowed]
        es = [slopes[(sc, "exact")][0] for sc in shadowed]
        first = {sc: slopes[(sc, "hybrid")][1][1] / slopes[(sc, "hybrid")][1][0] for sc in shadowed}
        last = {sc: slopes[(sc, "hybrid")][1][-1] / slopes[(sc, "hybrid")][1][-2] for sc in shadowed}
        gap = {sc: slopes[(sc, "hybrid")][1][-1] / slopes[(sc, "exact")][1][-1] for sc in shadowed}
        out.append(f"\nIn the scenes with shadows the hybrid's error falls like N^{min(hs):.2f} to N^{max(hs):.2f} "
                   f"(with exact visibility: N^{min(es):.2f} to N^{max(es):.2f}), slower than N^-0.5: a light stands "
                   "for a whole Fibonacci cell of the probe, its visibility and cosine taken at the cell's centre, so "
                   "the error shrinks with the cell size only once the cells are smaller than the penumbrae (the "
                   f"sun's disc is 5 deg wide; {lights[-1]} cells are about {np.degrees(np.sqrt(4 * np.pi / lights[-1])):.0f} "
                   f"deg).  The first step, {lights[0]} -> {lights[1]}, cuts it most (x{min(first.values()):.2f}-"
                   f"{max(first.values()):.2f}); {lights[-2]} -> {lights[-1]} gives "
                   + ", ".join(f"x{last[sc]:.2f} ({sc})" for sc in shadowed)
                   + f", and at {lights[-1]} lights the hybrid's error is "
                   + ", ".join(f"{gap[sc]:.1f}x ({sc})" for sc in shadowed)
                   + f" that of exact visibility: where that ratio is large the {base_res}^2 shadow maps (and the "
                   "SSAO) set the floor, and more lights buy little -- the paper's 128 vs 512 trade (Fig. 12).  The "
                   "unoccluded plane is not monotone (N = 128 is worse than 32): how well the nearest light stands in "
                   "for the sun depends on where the Fibonacci points fall.")
    # noise ---------------------------------------------------------------------------------
    nz_rows = []
    for s in summaries:
        if s["probe"] != "default":
            continue
        for res in resolutions:
            on = _find(rows, scene=s["scene"], probe="default", lights=base_lights, shadow_res=res, noise=NOISE_ON,
                       variant="global")
            off = _find(rows, scene=s["scene"], probe="default", lights=base_lights, shadow_res=res, noise=NOISE_OFF,
                        variant="global")
            if on and off and s["scene"] != "plane":
                nz_rows.append((s["scene"], res, on["rel_rmse"], off["rel_rmse"]))
    if nz_rows:
        worse = [r for r in nz_rows if r[2] > r[3] * 1.005]
        out.append("\n### Noise on the shadow lookup (paper, Fig. 8)\n")
        out.append(f"Against the truth the lookup noise (radius 1.5 texels) raises the global part's rel. RMSE in "
                   f"{len(worse)} of {len(nz_rows)} (scene, resolution) cases with shadows, most at coarse maps "
                   f"(e.g. {', '.join(f'{sc} {r}^2: {a:.3f} vs {b:.3f}' for sc, r, a, b in nz_rows if r == min(resolutions))}"
                   "): the noise smooths shadow borders (the paper's goal is appearance) but its bias term "
                   "(sqrt(2)/2 + noise radius) x tan theta widens the bleeding.  It does not buy a lower resolution "
                   "in this metric.")
    return "\n".join(out)


def write_report(rows, summaries, meta, path_md, base_lights, base_res, lights, resolutions):
    lines = ["# Accuracy of hybrid self shadowing against the ray-cast ground truth", "",
             f"Command: `{meta['command']}`.  {meta['width']} x {meta['height']}, machine {meta['machine']}, "
             f"{meta.get('cluster') or str(meta.get('threads')) + ' Numba threads'}, Python {meta['python']}; "
             f"total {meta['total_s'] / 60:.1f} min.  "
             "Times are wall-clock on shared cores (other jobs ran beside this one), so treat them as rough.", "",
             "Truth = level 'probe' of `hybridocc.truth` (docs/truth.md): the probe's direct light with exact "
             "visibility (Embree), stratified importance sampling.  Errors are over covered pixels; SSIM over the "
             "image.  'hybrid' = global x ao, 'global' = local part off, 'AO alone' = ao x unshadowed light.", ""]
    lines.append("## Truth: sample counts and remaining Monte-Carlo error\n")
    lines.append("| scene | probe | M x repeats | rays | time s | rel. std. error (RMS) | worst pixel rel. std. error |")
    lines.append("|---|---|---|---|---|---|---|")
    for s in summaries:
        t = s["truth"]
        lines.append(f"| {s['scene']} | {s['probe']} | {t['samples']} x {t['repeats']} | {t['rays'] / 1e6:.1f} M | "
                     f"{s['truth_probe_s']:.1f} | {t['relative_stderr']:.2e} | {t['relative_stderr_max']:.2e} |")
    lines.append("")
    lines.append("## Headline: the baseline configuration (128 lights, 512^2, noise 1.5)\n")
    lines.append("| scene | probe | variant | rel. RMSE | MAE | SSIM | bias | s/frame |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for s in summaries:
        for variant in ("hybrid", "global", "ao_only"):
            kw = dict(shadow_res=base_res, noise=NOISE_ON) if variant != "ao_only" else {}
            r = _find(rows, scene=s["scene"], probe=s["probe"], lights=base_lights, variant=variant, **kw)
            if r:
                lines.append(f"| {s['scene']} | {s['probe']} | {variant} | {_fmt(r['rel_rmse'])} | {_fmt(r['mae'])} | "
                             f"{_fmt(r['ssim'])} | {_fmt(r['rel_bias'], 3)} | {_fmt(r['frame_s'], 2)} |")
    lines.append("")
    lines.append("## Findings\n")
    lines.append(findings(rows, summaries, base_lights, base_res, lights, resolutions))
    lines.append("")
    lines.append("## Noise on/off (128 lights)\n")
    lines.append("| scene | shadow res | hybrid noise 1.5 | hybrid noise 0 | global noise 1.5 | global noise 0 |")
    lines.append("|---|---|---|---|---|---|")
    for s in summaries:
        if s["probe"] != "default":
            continue
        for res in resolutions:
            vals = [_find(rows, scene=s["scene"], probe="default", lights=base_lights, shadow_res=res, noise=nz,
                          variant=v) for v in ("hybrid", "global") for nz in (NOISE_ON, NOISE_OFF)]
            if all(vals):
                lines.append(f"| {s['scene']} | {res} | " + " | ".join(_fmt(v["rel_rmse"]) for v in vals) + " |")
    lines.append("")
    lines.append("## Full grid (default probe)\n")
    lines.append("rel. RMSE / SSIM of the hybrid and of the global part alone; 'vs lights truth' = the global part "
                 "against the exact visibility of the same lights (the shadow-map error alone).\n")
    lines.append("| scene | lights | shadow res | noise | hybrid rel. RMSE | hybrid MAE | hybrid SSIM | global rel. RMSE | "
                 "global vs lights truth | s/frame |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["variant"] != "hybrid" or r["probe"] != "default":
            continue
        g = _find(rows, scene=r["scene"], probe="default", lights=r["lights"], shadow_res=r["shadow_res"],
                  noise=r["noise"], variant="global")
        lines.append(f"| {r['scene']} | {r['lights']} | {r['shadow_res']} | {r['noise']:.1f} | {_fmt(r['rel_rmse'])} | "
                     f"{_fmt(r['mae'])} | {_fmt(r['ssim'])} | {_fmt(g['rel_rmse'])} | "
                     f"{_fmt(g['rel_rmse_vs_lights_truth'])} | {_fmt(r['frame_s'], 2)} |")
    lines.append("")
    lines.append("Plots: [accuracy.png](accuracy.png) (error vs lights, vs shadow resolution, bleeding, error vs time), "
                 "[accuracy_fins.png](accuracy_fins.png) (the bleeding region).  All rows: accuracy.json.")
    path_md.write_text("\n".join(lines) + "\n")


def plot(rows, summaries, images, path_png, path_fins, lights, resolutions, base_lights, base_res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from hybridocc.io import auto_exposure, tonemap_srgb

    colours = {"default": "C0", "sphere": "C1", "plane": "C2", "fins": "C3"}
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    a = ax[0, 0]
    for s in summaries:
        if s["probe"] != "default":
            continue
        c = colours.get(s["scene"], "k")
        for variant, style in (("hybrid", "-o"), ("global", "--s")):
            v = [(_find(rows, scene=s["scene"], probe="default", lights=n, shadow_res=base_res, noise=NOISE_ON,
                        variant=variant) or {}).get("rel_rmse") for n in lights]
            a.plot(lights, v, style, color=c, label=f"{s['scene']} {variant}")
        exact = [s["exact_visibility_lights"][n]["rel_rmse"] for n in lights]
        a.plot(lights, exact, ":", color=c, label=f"{s['scene']} exact vis.")
        ao = [(_find(rows, scene=s["scene"], probe="default", lights=n, variant="ao_only") or {}).get("rel_rmse")
              for n in lights]
        a.plot(lights, ao, "-.", color=c, alpha=0.6, label=f"{s['scene']} AO alone")
    a.set(xscale="log", yscale="log", xlabel="lights N", ylabel="rel. RMSE vs probe truth",
          title=f"error vs lights ({base_res}^2 maps, noise 1.5)")
    a.set_xticks(lights, [str(n) for n in lights])
    a.xaxis.set_minor_formatter(NullFormatter())
    a.legend(fontsize=6, ncol=2)
    a = ax[0, 1]
    for s in summaries:
        if s["probe"] != "default":
            continue
        c = colours.get(s["scene"], "k")
        for variant, noise, style in (("hybrid", NOISE_ON, "-o"), ("global", NOISE_ON, "--s"),
                                      ("hybrid", NOISE_OFF, ":^")):
            v = [(_find(rows, scene=s["scene"], probe="default", lights=base_lights, shadow_res=r, noise=noise,
                        variant=variant) or {}).get("rel_rmse") for r in resolutions]
            a.plot(resolutions, v, style, color=c, label=f"{s['scene']} {variant} noise {noise:g}")
    a.set(xscale="log", yscale="log", xlabel="shadow-map resolution", ylabel="rel. RMSE vs probe truth",
          title=f"error vs shadow resolution ({base_lights} lights)")
    a.set_xticks(resolutions, [str(r) for r in resolutions])
    a.xaxis.set_minor_formatter(NullFormatter())
    a.legend(fontsize=6, ncol=2)
    a = ax[1, 0]
    for variant, noise, style in (("global", NOISE_ON, "--s"), ("hybrid", NOISE_ON, "-o"), ("global", NOISE_OFF, ":s"),
                                  ("hybrid", NOISE_OFF, ":o")):
        v = [(_find(rows, scene="fins", probe="default", lights=base_lights, shadow_res=r, noise=noise,
                    variant=variant) or {}).get("bleed_rel_bias") for r in resolutions]
        a.plot(resolutions, v, style, label=f"{variant} noise {noise:g}")
    a.axhline(0, color="k", lw=0.5)
    a.set(xscale="log", xlabel="shadow-map resolution", ylabel="relative bias in the bleeding region",
          title=f"fins: light bleeding with / without the local part ({base_lights} lights)")
    a.set_xticks(resolutions, [str(r) for r in resolutions])
    a.xaxis.set_minor_formatter(NullFormatter())
    a.legend(fontsize=7)
    a = ax[1, 1]
    for s in summaries:
        if s["probe"] != "default":
            continue
        pts = [r for r in rows if r["scene"] == s["scene"] and r["probe"] == "default" and r["variant"] == "hybrid"
               and r["noise"] == NOISE_ON]
        a.scatter([r["frame_s"] for r in pts], [r["rel_rmse"] for r in pts], color=colours.get(s["scene"], "k"),
                  s=12, label=f"{s['scene']} hybrid")
        ao = [r for r in rows if r["scene"] == s["scene"] and r["probe"] == "default" and r["variant"] == "ao_only"]
        a.scatter([r["frame_s"] for r in ao], [r["rel_rmse"] for r in ao], color=colours.get(s["scene"], "k"),
                  marker="x", s=20, label=f"{s['scene']} AO alone")
    a.set(xscale="log", yscale="log", xlabel="seconds per frame (one sweep worker)", ylabel="rel. RMSE",
          title="error vs time (all grid points, noise on)")
    a.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)
    if "global_128" in images:
        ref = images["truth"]
        exposure = auto_exposure(ref)
        fig, ax = plt.subplots(2, 3, figsize=(13, 6.5))
        panels = [("truth (probe, exact visibility)", ref), ("global part, 128^2 maps", images["global_128"]),
                  ("hybrid = global x AO, 128^2", images["hybrid_128"])]
        for a, (title, img) in zip(ax[0], panels):
            a.imshow(tonemap_srgb(img.astype(np.float32), exposure=exposure))
            a.set_title(title, fontsize=9)
        lum = lambda x: x @ np.array([0.2126, 0.7152, 0.0722])
        scale = float(np.percentile(lum(ref)[lum(ref) > 0], 99))
        for a, (title, img) in zip(ax[1, :2], (("global - truth", images["global_128"]),
                                               ("hybrid - truth", images["hybrid_128"]))):
            a.imshow((lum(img) - lum(ref)) / scale, cmap="RdBu_r", vmin=-0.3, vmax=0.3)
            a.set_title(title + " (luminance / p99 of truth)", fontsize=9)
        ax[1, 2].imshow(images["bleed_128"], cmap="gray")
        ax[1, 2].set_title("bleeding region (global vis. > exact + 0.05)", fontsize=9)
        for a in ax.ravel():
            a.set_axis_off()
        fig.tight_layout()
        fig.savefig(path_fins, dpi=110)
        plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small images and sweeps (a smoke run)")
    parser.add_argument("--width", type=int, default=None)
    parser.add_argument("--height", type=int, default=None)
    parser.add_argument("--samples", type=int, default=None, help="truth samples per pixel and repeat (default 4096)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    parser.add_argument("--out", default=str(RESULTS))
    parser.add_argument("--from-json", default=None, metavar="FILE",
                        help="only rewrite accuracy.md and accuracy.png from an earlier accuracy.json")
    parser.add_argument("--store", default=None, metavar="DIR",
                        help="the sweep's store of renders and truths; a rerun reuses what is there "
                             "(default: a temporary directory, removed afterwards)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local cluster size (default: hybridocc.sweep's, one worker per core)")
    parser.add_argument("--threads", action="store_true", help="local cluster of threads instead of processes")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler")
    args = parser.parse_args(argv)
    if args.from_json:
        data = json.loads(Path(args.from_json).read_text())
        meta, out = data["meta"], Path(args.out)
        rows = data["rows"]
        for s in data["truth"]:  # JSON object keys are strings
            s["exact_visibility_lights"] = {int(k): v for k, v in s["exact_visibility_lights"].items()}
        write_report(rows, data["truth"], meta, out / "accuracy.md", BASE_LIGHTS, BASE_RES, tuple(meta["lights"]),
                     tuple(meta["resolutions"]))
        plot(rows, data["truth"], {}, out / "accuracy.png", out / "accuracy_fins.png", tuple(meta["lights"]),
             tuple(meta["resolutions"]), BASE_LIGHTS, BASE_RES)
        return 0
    import hybridocc as ho

    quick = args.quick
    width = args.width or (128 if quick else 320)
    height = args.height or (96 if quick else 240)
    samples = args.samples or (256 if quick else 4096)
    lights = (32, 128) if quick else LIGHTS
    resolutions = (128, 512) if quick else RESOLUTIONS
    configs = configurations(lights, resolutions, BASE_LIGHTS, BASE_RES)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def log(message):
        print(f"[{time.perf_counter() - start:7.1f} s] {message}", file=sys.stderr, flush=True)

    from hybridocc import sweep
    from hybridocc.formats.store import Store

    spec = sweep_spec(args.scenes, width=width, height=height, samples=samples, repeats=args.repeats,
                      configs=configs)
    planned = sweep.plan(sweep.parse_spec(spec))
    scratch = None
    if args.store is None:
        import tempfile

        scratch = tempfile.mkdtemp(prefix="hybridocc-accuracy-")
    store = Store(args.store or Path(scratch) / "store", create=True)
    try:
        summary = sweep.run_sweep(spec, store, scheduler=args.scheduler, workers=args.workers,
                                  processes=None if args.scheduler else not args.threads, progress=True)
        log(summary.format())
        if not summary.ok:
            return 1
        entries = entry_lookup(spec, planned.keys, store)
        rows, summaries, fins_images = [], [], {}
        probes = [("default", sweep.resolve_probe_source("default")[0] or ho.default_probe())]
        uniform = sweep.resolve_probe_source("uniform")[0]
        controls = []
        for name in args.scenes:
            # control first: under a uniform probe the truth's visibility is the exact (ray-cast,
            # cosine-weighted, unbounded) ambient occlusion, used below as "ideal AO"
            r_u, s_u, images_u = study_scene(name, uniform, "uniform", width=width, height=height, samples=samples,
                                             repeats=args.repeats, configs=[(BASE_LIGHTS, BASE_RES, NOISE_ON)],
                                             log=log, entries=entries)
            controls.append((r_u, s_u))
            r, s, images = study_scene(name, probes[0][1], "default", width=width, height=height, samples=samples,
                                       repeats=args.repeats, configs=configs, log=log, entries=entries,
                                       exact_ao=images_u["visibility"])
            rows += r
            summaries.append(s)
            if name == "fins":
                fins_images = images
    finally:
        if scratch is not None:
            import shutil

            shutil.rmtree(scratch, ignore_errors=True)
    for r_u, s_u in controls:
        rows += r_u
        summaries.append(s_u)
    total = time.perf_counter() - start
    command = "python benchmarks/accuracy.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip()
    meta = {"command": command.strip(), "width": width, "height": height, "samples": samples, "repeats": args.repeats,
            "lights": list(lights), "resolutions": list(resolutions), "machine": platform.machine(),
            "cluster": summary.cluster, "sweep_s": summary.wall_s, "entries": summary.entries,
            "python": platform.python_version(), "total_s": total}
    (out / "accuracy.json").write_text(json.dumps({"meta": meta, "truth": summaries, "rows": rows}, indent=1,
                                                  default=float) + "\n")
    write_report(rows, summaries, meta, out / "accuracy.md", BASE_LIGHTS, BASE_RES, lights, resolutions)
    plot(rows, summaries, fins_images, out / "accuracy.png", out / "accuracy_fins.png", lights, resolutions,
         BASE_LIGHTS, BASE_RES)
    log(f"wrote {out}/accuracy.md, accuracy.json, accuracy.png, accuracy_fins.png ({total / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
