"""How a sweep should use the cores: worker processes vs worker threads, and 1 vs 2 processes.

The same 8-entry sweep (default and fins scenes x 128 / 512 lights x 512^2 / 1024^2 shadow
maps, 320 x 240) is run into a fresh store under each local-cluster layout:

* ``processes``: one worker process per core, one Numba thread each (entries in parallel);
* ``threads``: one worker process with one thread per core, one Numba thread per entry;
* ``1 process, N Numba threads``: entries one after another, each parallel inside (the old loop);
* ``1 process, 1 Numba thread``: the base of the 1 vs 2 process scaling.

Each layout runs as a fresh ``hybridocc sweep`` process; wall time includes its start-up and the
local cluster's.  Writes ``benchmarks/results/sweep.md`` and
``sweep.json``.

    python benchmarks/bench_sweep.py [--repeats 1]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
SPEC = {"fixed": {"width": 320, "height": 240, "ssao_samples": 16},
        "axes": {"scene": ["default", "fins"], "lights": [128, 512], "shadow_res": [512, 1024]}}


def loadavg():
    with open("/proc/loadavg") as handle:
        return " ".join(handle.read().split()[:3])


def run_cli(spec_path, store, options):
    """One fresh ``hybridocc sweep`` process (it pays its own start-up, like a user's run):
    (wall s, sum of the entries' own times s)."""
    from hybridocc.formats.store import Store

    command = [sys.executable, "-m", "hybridocc.cli", "sweep", str(spec_path), "--out", str(store), "--quiet"]
    command += [str(a) for a in options]
    clock = time.perf_counter()
    subprocess.run(command, check=True)
    wall = time.perf_counter() - clock
    records = Store(store).records().values()
    assert len(records) == 8, len(records)
    return wall, sum(r["time_s"] for r in records)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS))
    args = parser.parse_args(argv)
    from hybridocc import sweep

    cores = len(os.sched_getaffinity(0))
    layouts = [
        (f"processes: {cores} workers x 1 thread, 1 Numba thread", ["--workers", cores]),
        (f"threads: 1 worker x {cores} threads, 1 Numba thread", ["--workers", cores, "--threads"]),
        (f"1 process, {cores} Numba threads", ["--workers", 1, "--numba-threads", cores]),
        ("1 process, 1 Numba thread", ["--workers", 1]),
    ]
    scratch = Path(tempfile.mkdtemp(prefix="hybridocc-bench-sweep-"))
    spec_path = scratch / "spec.toml"
    spec_path.write_text('[fixed]\nwidth = 320\nheight = 240\nssao_samples = 16\n[axes]\n'
                         'scene = ["default", "fins"]\nlights = [128, 512]\nshadow_res = [512, 1024]\n')
    rows = []
    try:
        sweep.run_sweep(dict(SPEC, axes=dict(SPEC["axes"], scene=["sphere"], lights=[8], shadow_res=[256])),
                        scratch / "warm-up", workers=1)  # JIT caches on disk
        for repeat in range(args.repeats):
            for name, options in layouts:
                store = scratch / f"{repeat}-{len(rows)}"
                before = loadavg()
                wall, entries_s = run_cli(spec_path, store, options)
                rows.append({"layout": name, "options": options, "wall_s": wall, "entries_s": entries_s,
                             "load_before": before, "load_after": loadavg()})
                print(f"{name:<48} {wall:6.1f} s wall, {entries_s:6.1f} s in entries (load {before} -> "
                      f"{rows[-1]['load_after']})", file=sys.stderr, flush=True)
                shutil.rmtree(store)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps({"cores": cores, "spec": SPEC, "rows": rows}, indent=1) + "\n")
    lines = ["# Sweep layouts on this machine", "",
             f"`python benchmarks/bench_sweep.py --repeats {args.repeats}`; {cores} cores; 8 entries (default and "
             "fins x 128 / 512 lights x 512^2 / 1024^2 maps, 320 x 240, 16 SSAO samples); wall time of a fresh "
             "`hybridocc sweep` process (start-up, planning, the local cluster's start and the entries), and the "
             "sum of the entries' own times (render + write, as each worker measured it).  Shared machine: load "
             "average (1, 5, 15 min) before and after each run beside it.", "",
             "| layout | wall s | sum of entry times s | load before | load after |", "|---|---|---|---|---|"]
    lines += [f"| {r['layout']} | {r['wall_s']:.1f} | {r['entries_s']:.1f} | {r['load_before']} | {r['load_after']} |"
              for r in rows]
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
