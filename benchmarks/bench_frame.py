"""Per-stage frame times of the default scene, shadow-map throughput and peak memory.

Each configuration runs in its own process (so its peak RSS is its own), renders once to warm
the JIT (cache on disk after the first process) and then times ``repeats`` frames, keeping the
fastest.  With ``--baseline REV`` the package as it was at git revision REV (``git archive``
into a temporary folder) runs too, in processes alternating with the working tree's, each
keeping its fastest of ``--rounds`` processes: a before/after table measured under the same
load.  Writes ``benchmarks/results/frame.md`` and ``frame.json``, overwriting the last run: earlier
runs are in git history (``git log -p -- benchmarks/results/frame.md``), so a new round commits
``frame.md`` regenerated, not a file of its own (``--name`` is for scratch runs).

    python benchmarks/bench_frame.py                       # 128 and 512 lights at 512^2, 512 at 1024^2
    python benchmarks/bench_frame.py --baseline 1f02ffb    # and the same rows for that revision
    python benchmarks/bench_frame.py --quick               # a smaller smoke run
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
CONFIGS = [
    dict(lights=128, shadow_resolution=512),
    dict(lights=512, shadow_resolution=512),
    dict(lights=512, shadow_resolution=1024),
]
TARGETS_S = {(128, 512): 0.25, (512, 512): 0.67}  # issue 12
TARGET_RSS_MIB = {(512, 1024): 600}
STAGES = ("lights", "gbuffer", "global.shadow_maps", "global.shadow_lookup", "local", "combine")
COLUMNS = STAGES + ("other",)  # other: scene resolution, the global pass's set-up and sums, result assembly


def run_one(config, repeats):
    """Render ``config`` in this process; print one JSON line with timings and peak memory."""
    import numba

    import hybridocc as ho

    settings = ho.RenderSettings(width=640, height=480, ssao_samples=16, **config)
    scene = ho.default_scene()
    ho.render(scene, settings=settings.__class__(**{**settings.__dict__, "lights": 4, "shadow_resolution": 64}))
    best = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = ho.render(scene, settings=settings)
        frame = time.perf_counter() - start  # the whole call: the stages and what lies between them
        if best is None or frame < best[0]:
            best = (frame, dict(result.timings, other=frame - sum(result.timings[k] for k in STAGES)))
    frame, timings = best
    tris_per_s = scene.triangle_count * config["lights"] / timings["global.shadow_maps"]
    print(json.dumps({
        "config": config, "triangles": scene.triangle_count, "frame_s": frame, "timings": timings,
        "shadow_triangles_per_s": tris_per_s, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "threads": numba.get_num_threads(), "package": str(Path(ho.__file__).resolve().parent),
    }))


def extract(revision, into):
    """The hybridocc package at ``revision`` under ``into`` (a folder to put on PYTHONPATH)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "hybridocc"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def measure(config, repeats, pythonpath):
    """One configuration in a child process (``-P``: nothing beside the script or in the working
    folder shadows a module)."""
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-P", __file__, "--one", json.dumps(config), "--repeats", str(repeats)],
                         check=True, capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(rows, title):
    lines = [f"### {title}", "",
             "| lights | shadow res | " + " | ".join(COLUMNS) + " | frame | target | shadow tris/s | peak RSS MiB |",
             "|---" * (len(COLUMNS) + 6) + "|"]
    for row in rows:
        key = (row["config"]["lights"], row["config"]["shadow_resolution"])
        target = TARGETS_S.get(key)
        rss_target = TARGET_RSS_MIB.get(key)
        lines.append(f"| {key[0]} | {key[1]} | " + " | ".join(f"{row['timings'].get(s, float('nan')):.3f}" for s in COLUMNS)
                     + f" | **{row['frame_s']:.3f}** | {f'<= {target} s' if target else (f'<= {rss_target} MiB' if rss_target else '-')} | "
                     f"{row['shadow_triangles_per_s'] / 1e6:.0f} M | {row['peak_rss_mib']:.0f} |")
    return lines


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="frames per process (the fastest counts)")
    parser.add_argument("--rounds", type=int, default=2, help="processes per configuration and package")
    parser.add_argument("--baseline", help="also measure the package at this git revision, alternating")
    parser.add_argument("--quick", action="store_true", help="only 128 lights, one repeat, one round")
    parser.add_argument("--first", type=int, help="only the first N configurations")
    parser.add_argument("--name", default="frame",
                        help="results file stem, for a scratch run (default: frame; a round commits frame.md "
                             "regenerated, earlier rounds are in its git history)")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        run_one(json.loads(args.one), args.repeats)
        return 0
    configs = CONFIGS[:1] if args.quick else CONFIGS[:args.first]
    repeats, rounds = (1, 1) if args.quick else (args.repeats, args.rounds)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        packages = {"after": ROOT}
        if args.baseline:
            packages = {"before": extract(args.baseline, Path(tmp)), **packages}
        best = {}
        for config in configs:
            for _ in range(rounds):
                for name, path in packages.items():
                    row = measure(config, repeats, path)
                    key = (name, json.dumps(config))
                    if key not in best or row["frame_s"] < best[key]["frame_s"]:
                        best[key] = row  # its peak RSS too (a process that compiled peaks higher)
                    print(f"{name} {config}: {row['frame_s']:.3f} s", file=sys.stderr)
    load_after = os.getloadavg()[0]
    rows = {name: [best[(name, json.dumps(c))] for c in configs] for name in packages}
    first = rows["after"][0]
    lines = [
        f"# Frame benchmark: default scene ({first['triangles']} triangles), 640x480, 16 SSAO samples",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, {first['threads']} Numba threads, Python "
        f"{platform.python_version()}; load average {load_before:.2f} before, {load_after:.2f} after.  Times in "
        f"seconds, fastest of {repeats} frames x {rounds} processes per row, after JIT warm-up; 'frame' is the "
        "wall time of the whole `render` call, 'other' what it spends outside the listed stages; 'lights' is the "
        "probe sampling (once per probe in an animation).  "
        f"`python {' '.join(['benchmarks/bench_frame.py'] + sys.argv[1:])}`",
        "",
    ]
    lines += table(rows["after"], "This tree")
    if args.baseline:
        lines += [""] + table(rows["before"], f"Before: revision {args.baseline} (run alternately with the rows above)")
        lines += ["", "| lights | shadow res | shadow maps before / after | lookups before / after | frame before / after |",
                  "|---|---|---|---|---|"]
        for b, a in zip(rows["before"], rows["after"]):
            ratio = lambda s: b["timings"][s] / a["timings"][s]  # noqa: E731
            lines.append(f"| {a['config']['lights']} | {a['config']['shadow_resolution']} | "
                         f"{ratio('global.shadow_maps'):.2f}x | {ratio('global.shadow_lookup'):.2f}x | "
                         f"**{b['frame_s'] / a['frame_s']:.2f}x** |")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.name}.md").write_text("\n".join(lines) + "\n")
    (RESULTS / f"{args.name}.json").write_text(json.dumps(dict(rows=rows, load=[load_before, load_after],
                                                        baseline=args.baseline), indent=2, sort_keys=True) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
