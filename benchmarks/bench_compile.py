"""Cold JIT compile and a warm second process: wall time of a fresh interpreter rendering the
default frame (128 lights, 512^2 maps, 640 x 480) with an empty Numba cache, then again with
the cache the first one wrote.

``NUMBA_CACHE_DIR`` points both processes at a temporary folder, so the working tree's own
cache is neither used nor disturbed.  Each process reports its import time and its render
time; the wall time is measured around the whole process.  Writes
``benchmarks/results/compile.md`` and ``compile.json``.

    python benchmarks/bench_compile.py [--warm-runs 3]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
TARGET_COLD_S = 30.0
CHILD = """
import json, time
start = time.perf_counter()
import hybridocc as ho
imported = time.perf_counter()
ho.render("default", lights=128, shadow_resolution=512)
print(json.dumps(dict(import_s=imported - start, render_s=time.perf_counter() - imported)))
"""


def run(cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD], check=True, capture_output=True, text=True, env=env,
                         cwd=tempfile.gettempdir())
    return dict(json.loads(out.stdout.strip().splitlines()[-1]), wall_s=time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warm-runs", type=int, default=3)
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as cache:
        cold = run(cache)
        warm = min((run(cache) for _ in range(args.warm_runs)), key=lambda r: r["wall_s"])
    load_after = os.getloadavg()[0]
    lines = [
        "# Cold compile and warm second process (default scene, 128 lights, 512^2, 640 x 480)",
        "",
        f"`python benchmarks/bench_compile.py --warm-runs {args.warm_runs}`; {os.cpu_count()} CPUs; load average "
        f"{load_before:.2f} before, {load_after:.2f} after.  Library render in a fresh interpreter (no files "
        "written; the CLI's own start-up is measured elsewhere).",
        "",
        "| process | wall s | import s | render s (incl. JIT compile or cache load) | target |",
        "|---|---|---|---|---|",
        f"| cold (empty Numba cache) | **{cold['wall_s']:.1f}** | {cold['import_s']:.2f} | {cold['render_s']:.1f} | "
        f"< {TARGET_COLD_S:.0f} s |",
        f"| warm (second process, fastest of {args.warm_runs}) | **{warm['wall_s']:.2f}** | {warm['import_s']:.2f} | "
        f"{warm['render_s']:.2f} | - |",
    ]
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "compile.md").write_text(text)
    (RESULTS / "compile.json").write_text(json.dumps(dict(cold=cold, warm=warm, load=[load_before, load_after]),
                                                     indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
