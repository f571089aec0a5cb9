"""1 vs 2 worker processes on one sweep grid, side by side (issue 28, item 3: "2 worker processes
at least 1.8x one on a grid of at least 32 entries").

The grid (``--entries N``, default 96): 320 x 240 renders of the scenes default (103,460
triangles), fins and sphere under the default probe and ``uniform``, with 32 / 128 / 256 lights
and 512^2 / 1024^2 shadow maps, a seed axis to make up N, and after every 12 renders a truth at
level "lights" (64 + 8 x seed lights).  Each run sweeps it into a fresh temporary store, as a fresh
process (``--child-sweep``: ``run_sweep`` on a local cluster of 1 or 2 worker processes with one
Numba thread each, as ``hybridocc sweep --workers N``; its phases timed by wrapping
``Cluster.__enter__`` / ``__exit__``, ``plan`` and ``produce_entries`` in that process only,
no library change).  Runs alternate 1, 2, 1, 2, ... (``--pairs``), so that a change in the
machine's load hits both layouts alike.

Per run: the wall time of the process (``os.wait4``), entries per second, the phases (start-up
and imports, planning, the cluster's start, the entries, the cluster's close), the CPU time of
the sweep's own process (client, scheduler and nannies live there) and of its workers, and from
the entries' ``timings`` (:func:`hybridocc.sweep.entry.execute_entry`): the sum of render seconds
beside the per-entry overhead -- loading (scene, probe, lights: the worker's cache), writing the
files, publishing into the store -- and each worker's start-up (process age at its first entry)
and kernel loading (Numba's compiler lock).

Controls: ``python -c "import numba, scipy.linalg"`` fastest of 3, before and after (the
machine's speed), and the machine's own ceiling for this work without Dask: the same render
produced repeatedly by one process alone, then by two processes at once (``--child-render``);
``2 x t(alone) / t(two at once)`` is the most two workers can gain here.

Why 96 entries by default: a run pays fixed seconds F besides its entries (start-up and imports,
the cluster's start and close, each worker's imports and first kernel loads: about 6 s on the
2-core VM of docs/sweep.md, reported in the last section), so 2 workers give at best
(F + W) / (F + W / 2) for W seconds of entries on one worker, and 1.8x needs W >= 8 F.  The
planner's estimate (:func:`hybridocc.sweep.planning.entry_cost`) of this grid on one worker:
32 entries 42 s, 64 entries 68 s, 96 entries 109 s.

Writes ``benchmarks/results/sweep_scaling.md`` and ``.json``; with fewer than 32 entries (a smoke
run) it prints the report and writes nothing.

    python benchmarks/bench_sweep_scaling.py [--entries 96] [--pairs 2]      # about 7 min on 2 cores
    python benchmarks/bench_sweep_scaling.py --entries 4 --pairs 1      # smoke test
"""
import argparse
import itertools
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
#: (lights, shadow resolution) of the renders, in the order the grid takes them
RENDER_MIX = [(128, 1024), (32, 512), (256, 512), (128, 512), (256, 1024), (32, 1024)]
SCENES = ["default", "fins", "sphere"]
PROBES = ["default", "uniform"]
#: the grid the issue asks for at the least
MIN_ENTRIES = 32


def grid(count, width, height):
    """The sweep spec of ``count`` entries (see the module docstring), as a dict."""
    points = []
    for seed in itertools.count():
        for i, (lights, res) in enumerate(RENDER_MIX):
            for scene in SCENES:
                for probe in PROBES:
                    points.append({"scene": scene, "probe": probe, "lights": lights, "shadow_res": res, "seed": seed})
                    if len(points) == count:
                        return {"sweep": {"name": "scaling"}, "fixed": {"width": width, "height": height},
                                "entries": points}
            if i % 2 == 1:  # a truth after every 12 renders; its lights tell the seeds apart (it ignores seed)
                points.append({"scene": SCENES[(i // 2) % len(SCENES)], "method": "truth", "level": "lights",
                               "lights": 64 + 8 * seed})
                if len(points) == count:
                    return {"sweep": {"name": "scaling"}, "fixed": {"width": width, "height": height},
                            "entries": points}


# ------------------------------------------------------------------------------------------ children

def child_sweep(job):
    """In a fresh process: the sweep, with its phases timed; prints one JSON line."""
    started = time.perf_counter()
    from hybridocc.sweep import cluster, run  # the imports of `hybridocc sweep` (dask comes with the cluster)

    phases, clock = {"import_s": time.perf_counter() - started}, {}
    enter, leave, plan, produce = cluster.Cluster.__enter__, cluster.Cluster.__exit__, run.plan, run.produce_entries

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                phases[name] = phases.get(name, 0.0) + time.perf_counter() - start
        return wrapper

    cluster.Cluster.__enter__ = timed("cluster_start_s", enter)
    cluster.Cluster.__exit__ = timed("cluster_close_s", leave)
    run.plan = timed("plan_s", plan)
    run.produce_entries = timed("entries_s", produce)
    clock["sweep"] = time.perf_counter()
    summary = run.run_sweep(job["spec"], job["store"], workers=job["workers"], processes=True)
    phases["run_sweep_s"] = time.perf_counter() - clock["sweep"]
    own, workers = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    print(json.dumps({"phases": phases, "ok": summary.ok, "rendered": len(summary.rendered),
                      "failures": [f[2] for f in summary.failures], "cluster": summary.cluster,
                      "cpu_self_s": own.ru_utime + own.ru_stime, "cpu_workers_s": workers.ru_utime + workers.ru_stime}))


def child_render(job):
    """In a fresh process: produce one entry ``count`` times after a first one (kernels, cache);
    prints the seconds of each."""
    import numba

    from hybridocc.sweep.entry import produce
    from hybridocc.sweep._worker_cache import WorkerCache

    numba.set_num_threads(1)
    cache, folder, seconds = WorkerCache(), Path(job["folder"]), []
    produce(job["entry"], folder / "warm", cache)
    for i in range(job["count"]):
        start = time.perf_counter()
        produce(job["entry"], folder / str(i), cache)
        seconds.append(time.perf_counter() - start)
    print(json.dumps(seconds))


# ------------------------------------------------------------------------------------------ parent

def uptime():
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def run_child(argv, env):
    """(wall s, stdout) of one process; wall through wait4."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=err, env=env)
        _, status, _ = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        out.seek(0), err.seek(0)
        if os.waitstatus_to_exitcode(status):
            raise RuntimeError(f"{argv[:4]} exited {os.waitstatus_to_exitcode(status)}:\n{err.read().decode()[-3000:]}")
        return wall, out.read().decode()


def child_argv(flag, job_path):
    return [sys.executable, "-P", __file__, flag, str(job_path)]


def control(env, repeats=3):
    """Seconds of the fastest ``python -c "import numba, scipy.linalg"``: the machine's speed."""
    return min(run_child([sys.executable, "-c", "import numba, scipy.linalg"], env)[0] for _ in range(repeats))


def ceiling(work, env, entry, count):
    """The machine's own 2-process gain on one render, without Dask: (t alone, t two at once, gain)."""
    jobs = []
    for name in ("alone", "a", "b"):
        path = work / f"render-{name}.json"
        path.write_text(json.dumps({"entry": entry, "count": count, "folder": str(work / f"render-{name}")}))
        jobs.append(path)
    alone = statistics.median(json.loads(run_child(child_argv("--child-render", jobs[0]), env)[1]))
    procs = [subprocess.Popen(child_argv("--child-render", path), stdout=subprocess.PIPE, env=env) for path in jobs[1:]]
    pair = [statistics.median(json.loads(p.communicate()[0])) for p in procs]
    if any(p.returncode for p in procs):
        raise RuntimeError("a render child failed")
    both = statistics.mean(pair)
    return {"alone_s": alone, "two_at_once_s": both, "gain": 2 * alone / both}


def entry_stats(store_root):
    """Per-entry timings of a store's index lines: sums, the first entries' start-up, per worker busy."""
    from hybridocc.formats.store import Store

    records = list(Store(store_root).records().values())
    timings = [r["timings"] for r in records]
    total = lambda name: sum(t.get(name, 0.0) for t in timings)  # noqa: E731
    busy = {}
    for r in records:
        busy[r["worker"]] = busy.get(r["worker"], 0.0) + r["timings"]["entry_s"]
    first = [t for t in timings if t.get("first")]
    hits = sum(v == "hit" for t in timings for v in t.get("cache", {}).values())
    lookups = sum(len(t.get("cache", {})) for t in timings)
    return {"entries": len(records), "entry_s": total("entry_s"), "render_s": total("render_s"),
            "load_s": total("load_s"), "write_s": total("write_s"), "publish_s": total("publish_s"),
            "jit_s": total("jit_s"), "busiest_worker_s": max(busy.values()), "workers_seen": len(busy),
            "startup_s": [t.get("startup_s") for t in first], "first_jit_s": [t["jit_s"] for t in first],
            "first_entry_s": [t["entry_s"] for t in first], "cache_hits": hits, "cache_lookups": lookups}


def sweep_run(work, spec, workers, env, label):
    store = work / f"store-{label}"
    job = work / f"sweep-{label}.json"
    job.write_text(json.dumps({"spec": spec, "store": str(store), "workers": workers}))
    before = uptime()
    wall, out = run_child(child_argv("--child-sweep", job), env)
    result = json.loads(out.strip().splitlines()[-1])
    if not result["ok"]:
        raise RuntimeError(f"sweep {label} failed: {result['failures'][:3]}")
    row = dict(result, workers=workers, label=label, wall_s=wall, load_before=before, load_after=uptime(),
               **entry_stats(store))
    shutil.rmtree(store, ignore_errors=True)
    return row


def load(text):
    """The three load averages of an ``uptime`` line."""
    return text.split("average:")[-1].strip()


def fmt(x, digits=1):
    return "" if x is None else f"{x:.{digits}f}"


def report(meta, rows, pairs, ceil):
    n = rows[0]["entries"]
    lines = ["# Sweep scaling: 1 vs 2 worker processes, side by side (issue 28, item 3)", "",
             f"`{meta['command']}`", "",
             f"{meta['cpus']} CPUs; started {meta['started']}; `uptime` before: {meta['uptime'][0]}; after: "
             f"{meta['uptime'][1]}; control, `python -c \"import numba, scipy.linalg\"` fastest of 3, before / after: "
             f"{meta['control_s'][0]:.2f} / {meta['control_s'][1]:.2f} s.  Grid: {n} entries at "
             f"{meta['width']} x {meta['height']} ({meta['renders']} renders of {', '.join(SCENES)} under "
             f"{' and '.join(PROBES)} probes, 32-256 lights, 512^2 / 1024^2 maps; {meta['truths']} truths at level "
             "lights), each run into a fresh store, as a fresh process (a local cluster of worker processes with "
             "one Numba thread each, as `hybridocc sweep --workers N`), the Numba cache warm (one small sweep "
             f"first).  Entries in the order `run_sweep` sends them ({meta['order']}).", "",
             f"Ceiling without Dask: one render (fins, 128 lights, 512^2 maps) produced {meta['ceiling_count']} "
             f"times by one process alone: {ceil['alone_s']:.3f} s each; by two processes at once: "
             f"{ceil['two_at_once_s']:.3f} s each: two processes do **{ceil['gain']:.2f}x** the work of one on this "
             "machine.", "",
             "## Runs", "",
             "| run | workers | wall s | entries / s | start-up + imports s | plan s | cluster start s | entries s "
             "| cluster close s | sum of entry times s | busiest worker s | sweep process CPU s | workers CPU s "
             "| load before | load after |", "|---" * 15 + "|"]
    for r in rows:
        p = r["phases"]
        outside = r["wall_s"] - p["run_sweep_s"]
        lines.append(f"| {r['label']} | {r['workers']} | **{r['wall_s']:.1f}** | {r['entries'] / r['wall_s']:.2f} | "
                     f"{outside:.1f} | {fmt(p.get('plan_s'), 2)} | {fmt(p.get('cluster_start_s'))} | "
                     f"{fmt(p.get('entries_s'))} | {fmt(p.get('cluster_close_s'))} | {r['entry_s']:.1f} | "
                     f"{r['busiest_worker_s']:.1f} | {r['cpu_self_s']:.1f} | {r['cpu_workers_s']:.1f} | "
                     f"{load(r['load_before'])} | {load(r['load_after'])} |")
    lines += ["", "`start-up + imports`: the process's wall outside `run_sweep` (interpreter, imports, exit).  "
              "`entries`: from the first entry sent to the last one back.  `sweep process CPU`: the client, the "
              "scheduler and the nannies (one process); `workers CPU`: the worker processes.", "",
              "## Pairs (1 worker, then 2)", "", "| pair | 1 worker wall s | 2 workers wall s | **2 vs 1** | "
              "entries phase 1 / 2 s | entries phase ratio |", "|---|---|---|---|---|---|"]
    for i, (one, two) in enumerate(pairs, 1):
        lines.append(f"| {i} | {one['wall_s']:.1f} | {two['wall_s']:.1f} | **{one['wall_s'] / two['wall_s']:.2f}x** | "
                     f"{one['phases']['entries_s']:.1f} / {two['phases']['entries_s']:.1f} | "
                     f"{one['phases']['entries_s'] / two['phases']['entries_s']:.2f}x |")
    lines += ["", "## Per entry: render time beside the overhead (sums over the run's entries, s)", "",
              "| run | workers | render | load (scene, probe, lights) | write files | publish (store) "
              "| of these, Numba kernel loads | cache hits / lookups | each worker's start-up at its first entry "
              "| its first entry's kernel loads |", "|---" * 10 + "|"]
    for r in rows:
        lines.append(f"| {r['label']} | {r['workers']} | {r['render_s']:.1f} | {r['load_s']:.2f} | {r['write_s']:.1f} "
                     f"| {r['publish_s']:.2f} | {r['jit_s']:.1f} | {r['cache_hits']} / {r['cache_lookups']} | "
                     + ", ".join(fmt(s) for s in r["startup_s"]) + " | "
                     + ", ".join(fmt(s, 2) for s in r["first_jit_s"]) + " |")
    fixed = {w: statistics.mean(r["wall_s"] - r["busiest_worker_s"] for r in rows if r["workers"] == w) for w in (1, 2)}
    lines += ["", "## Fixed costs", "",
              "Wall minus the busiest worker's entry time -- what a run pays besides the entries: start-up, imports, "
              "planning, the cluster's start and close, the workers' start before their first entry and the "
              f"scheduling gaps: {fixed[1]:.1f} s with 1 worker, {fixed[2]:.1f} s with 2 (means).  Each worker's "
              "first entry also loads Numba's kernels (the column above: a fresh process spent 0.85-0.97 s on "
              "whichever kernel it loaded first, Numba's own set-up, in a check on the 2-core VM) after importing "
              "hybridocc (in the start-up column).  With F fixed seconds and W seconds of entries on one worker, "
              "2 workers give (F + W) / (F + W / 2) at best: 1.8x needs W >= 8 F."]
    return "\n".join(lines) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--entries", type=int, default=96, help="grid size (>= 32 for a result; fewer: a smoke run)")
    parser.add_argument("--pairs", type=int, default=2, help="1-worker / 2-worker runs, alternated")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--ceiling-count", type=int, default=8, help="renders per process of the ceiling control")
    parser.add_argument("--child-sweep", help=argparse.SUPPRESS)
    parser.add_argument("--child-render", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_sweep:
        return child_sweep(json.loads(Path(args.child_sweep).read_text()))
    if args.child_render:
        return child_render(json.loads(Path(args.child_render).read_text()))
    if args.entries < 1 or args.pairs < 1:
        parser.error("--entries and --pairs must be at least 1")
    command = "python benchmarks/bench_sweep_scaling.py" + "".join(
        f" --{name.replace('_', '-')} {getattr(args, name)}" for name, default in
        (("entries", 96), ("pairs", 2), ("width", 320), ("height", 240), ("ceiling_count", 8))
        if getattr(args, name) != default)
    from hybridocc import sweep
    from hybridocc.sweep import run

    spec = grid(args.entries, args.width, args.height)
    meta = {"command": command, "started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "cpus": len(os.sched_getaffinity(0)), "width": args.width, "height": args.height,
            "renders": sum(p.get("method") != "truth" for p in spec["entries"]),
            "truths": sum(p.get("method") == "truth" for p in spec["entries"]), "ceiling_count": args.ceiling_count,
            "order": "largest first" if "order_largest_first" in open(run.__file__).read() else "spec order"}
    env = dict(os.environ)
    meta["uptime"] = [uptime()]
    meta["control_s"] = [control(env)]
    work = Path(tempfile.mkdtemp(prefix="hybridocc-bench-scaling-"))
    try:
        warm = {"fixed": {"width": 32, "height": 24, "shadow_res": 32, "lights": 2},
                "entries": [{"scene": "fins"}, {"scene": "sphere", "probe": "uniform"},
                            {"scene": "fins", "method": "truth", "level": "lights"}]}
        sweep_run(work, warm, 1, env, "warm-up")  # Numba's cache on disk for every kernel the grid uses
        (render_entry,) = sweep.plan(sweep.parse_spec({"fixed": {"width": args.width, "height": args.height},
                                                      "entries": [{"scene": "fins", "lights": 128,
                                                                   "shadow_res": 512}]})).tasks
        ceil = ceiling(work, env, render_entry, args.ceiling_count)
        print(f"ceiling without Dask: {ceil['gain']:.2f}x", file=sys.stderr, flush=True)
        rows, pairs = [], []
        for pair in range(1, args.pairs + 1):
            done = []
            for workers in (1, 2):
                row = sweep_run(work, spec, workers, env, f"{pair}{'ab'[workers - 1]}")
                print(f"pair {pair}, {workers} worker(s): {row['wall_s']:.1f} s wall, {row['entries']} entries "
                      f"(load {load(row['load_before'])} -> {load(row['load_after'])})", file=sys.stderr, flush=True)
                rows.append(row)
                done.append(row)
            pairs.append(done)
        meta["control_s"].append(control(env))
        meta["uptime"].append(uptime())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    text = report(meta, rows, pairs, ceil)
    if args.entries >= MIN_ENTRIES:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "sweep_scaling.md").write_text(text)
        (RESULTS / "sweep_scaling.json").write_text(json.dumps(
            {"meta": meta, "spec": spec, "ceiling": ceil, "runs": rows}, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
