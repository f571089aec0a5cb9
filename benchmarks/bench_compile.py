"""Cold JIT compile and a warm second process: wall time of a fresh interpreter rendering the
default frame (128 lights, 512^2 maps, 640 x 480) with an empty Numba cache, then again with
the cache the first one wrote; then, with that cache, the command line as a user runs it:
``hybridocc render --out DIR`` (the default scene rendered to disk: EXR, PNG, manifest) and
``hybridocc --help``, each the fastest of ``--warm-runs`` processes after one that fills the
cache for the CLI's own writers.  With a baseline, the warm processes of the two packages
alternate.

``NUMBA_CACHE_DIR`` points both processes at a temporary folder, so the working tree's own
cache is neither used nor disturbed.  Each process reports its import time and its render
time; the wall time is measured around the whole process, and its CPU time (user + system,
all threads) from the operating system: on a shared machine the CPU time is the steadier
figure.  With ``--baseline REV`` the package at git revision REV runs the same two steps
first, for comparison.  Writes
``benchmarks/results/compile.md`` and ``compile.json``.

    python benchmarks/bench_compile.py [--warm-runs 3] [--cold-runs 1] [--baseline 1f02ffb]
"""
import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
TARGET_COLD_S = 30.0
TARGET_CLI_RENDER_S = 1.5  # issue 12: a second process renders the default scene to disk
TARGET_HELP_S = 0.5
#: the ``hybridocc`` script's entry: ``console`` where the tree has it, else (older revisions) ``main``
CLI = ("import sys; from hybridocc import cli; "
       "sys.exit(getattr(cli, 'console', cli.main)(sys.argv[1:]))")
#: ``python -P``: the child's cwd (the shared temporary folder) is not put on sys.path, so a
#: stray ``glob.py`` or ``json.py`` lying there cannot shadow a standard module and run instead
SAFE_PATH = "-P"
CHILD = """
import json, time
start = time.perf_counter()
import hybridocc as ho
imported = time.perf_counter()
ho.render("default", lights=128, shadow_resolution=512)
print(json.dumps(dict(import_s=imported - start, render_s=time.perf_counter() - imported)))
"""


def run(cache, pythonpath=None):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath) + os.pathsep + env.get("PYTHONPATH", "")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run([sys.executable, SAFE_PATH, "-c", CHILD], check=True, capture_output=True, text=True, env=env,
                         cwd=tempfile.gettempdir())
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]), wall_s=wall, cpu_s=cpu)


def run_cli(cache, argv, pythonpath=None):
    """Wall seconds of one ``hybridocc ARGV`` process."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath) + os.pathsep + env.get("PYTHONPATH", "")
    start = time.perf_counter()
    subprocess.run([sys.executable, SAFE_PATH, "-c", CLI, *argv], check=True, capture_output=True, env=env,
                   cwd=tempfile.gettempdir())
    return time.perf_counter() - start


def run_cold(cache, pythonpath=None, cold_runs=1):
    """The fastest of ``cold_runs`` cold processes, each with an empty cache ('cold_walls' keeps
    them all: on a shared machine compile times vary by a fifth); the last one fills ``cache``."""
    colds = []
    for _ in range(cold_runs - 1):
        with tempfile.TemporaryDirectory() as empty:
            colds.append(run(empty, pythonpath))
    colds.append(run(cache, pythonpath))
    return dict(min(colds, key=lambda r: r["wall_s"]), cold_walls=[r["wall_s"] for r in colds])


def warm_sample(cache, out, pythonpath=None):
    """One round of the warm processes on a filled ``cache``: a library render, the command
    line's render to disk (into a new folder under ``out``), ``--help``."""
    sample = run(cache, pythonpath)
    sample["cli_render_s"] = run_cli(cache, ["render", "--out", tempfile.mkdtemp(dir=out)], pythonpath)
    sample["cli_help_s"] = run_cli(cache, ["--help"], pythonpath)
    return sample


def fastest(samples):
    """Per figure, the fastest sample (the library render's row from its fastest process)."""
    best = dict(min(samples, key=lambda r: r["wall_s"]))
    best["cli_render_s"] = min(r["cli_render_s"] for r in samples)
    best["cli_help_s"] = min(r["cli_help_s"] for r in samples)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warm-runs", type=int, default=3)
    parser.add_argument("--cold-runs", type=int, default=1, help="cold processes per package (the fastest counts)")
    parser.add_argument("--baseline", help="also measure the package at this git revision (first)")
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    with contextlib.ExitStack() as stack:
        folder = lambda: stack.enter_context(tempfile.TemporaryDirectory())  # noqa: E731
        packages = []  # (name, PYTHONPATH or None, its cache)
        if args.baseline:
            from bench_frame import extract

            packages.append((f"revision {args.baseline}", extract(args.baseline, Path(folder())), folder()))
        packages.append(("this tree", None, folder()))
        colds = [run_cold(cache, path, args.cold_runs) for _, path, cache in packages]
        out = folder()
        for _, path, cache in packages:  # the first CLI render also compiles the writers' kernels
            run_cli(cache, ["render", "--out", tempfile.mkdtemp(dir=out)], path)
        samples = [[] for _ in packages]
        for _ in range(args.warm_runs):  # the packages alternate, so that a busy minute hits both
            for (_, path, cache), taken in zip(packages, samples):
                taken.append(warm_sample(cache, out, path))
        rows = [(name, c, fastest(taken)) for (name, _, _), c, taken in zip(packages, colds, samples)]
    load_after = os.getloadavg()[0]
    lines = [
        "# Cold compile and warm second process (default scene, 128 lights, 512^2, 640 x 480)",
        "",
        f"`python benchmarks/bench_compile.py --warm-runs {args.warm_runs} --cold-runs {args.cold_runs}"
        f"{' --baseline ' + args.baseline if args.baseline else ''}`; {os.cpu_count()} CPUs; load average "
        f"{load_before:.2f} before, {load_after:.2f} after.  Library render in a fresh interpreter (no files "
        "written), then the command line.",
        "",
        "| package | process | wall s | CPU s | import s | render s (incl. JIT compile or cache load) | target | all cold runs, wall s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    cli = ["", f"Command line, warm cache (fastest of {args.warm_runs} processes, wall s):", "",
           "| package | `hybridocc render --out DIR` (to disk) | target | `hybridocc --help` | target |",
           "|---|---|---|---|---|"]
    for name, cold, warm in rows:
        lines += [
            f"| {name} | cold (empty Numba cache) | **{cold['wall_s']:.1f}** | {cold['cpu_s']:.1f} | "
            f"{cold['import_s']:.2f} | {cold['render_s']:.1f} | < {TARGET_COLD_S:.0f} s | "
            f"{', '.join(f'{w:.1f}' for w in cold['cold_walls'])} |",
            f"| {name} | warm (second process, fastest of {args.warm_runs}) | **{warm['wall_s']:.2f}** | "
            f"{warm['cpu_s']:.2f} | {warm['import_s']:.2f} | {warm['render_s']:.2f} | - | |",
        ]
        cli.append(f"| {name} | **{warm['cli_render_s']:.2f}** | <= {TARGET_CLI_RENDER_S} s | "
                   f"**{warm['cli_help_s']:.2f}** | <= {TARGET_HELP_S} s |")
    text = "\n".join(lines + cli) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "compile.md").write_text(text)
    (RESULTS / "compile.json").write_text(json.dumps(dict(rows=[dict(package=n, cold=c, warm=w) for n, c, w in rows],
                                                          load=[load_before, load_after]), indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
