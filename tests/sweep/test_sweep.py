"""Sweeps on Dask (hybridocc.sweep): specs, workers, resume, retries, verification.

The bits of a store must not depend on the number of workers, their kind, their order or on a
worker dying: every test compares digests with those of a plain in-process render or of
another sweep."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

import hybridocc as ho
from hybridocc import sweep
from hybridocc.cli import main
from hybridocc.errors import HybridoccError
from hybridocc.io import buffer_digest, file_digest
from hybridocc.formats.store import ENTRY_NAME, Store

pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")

TINY = {"width": 64, "height": 48, "lights": 3, "shadow_res": 64, "ssao_samples": 4, "samples": 16}
#: 6 entries: 2 scenes x render / export / truth (level probe, 16 samples)
SIX = {"fixed": TINY, "axes": {"scene": ["sphere", "fins"], "method": ["render", "export", "truth"]}}


def digests(store):
    store = store if isinstance(store, Store) else Store(store)
    return {key: store.entry(key).digests for key in store.keys()}


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    """The 6-entry sweep on one worker process: (summary, {key: digests})."""
    root = tmp_path_factory.mktemp("one") / "store"
    summary = sweep.run_sweep(SIX, root, workers=1, processes=True)
    return summary, digests(root)


def test_a_sweep_renders_what_the_api_renders(one_worker):
    summary, found = one_worker
    assert summary.ok and len(summary.rendered) == 6 and len(found) == 6
    plan = sweep.plan(sweep.parse_spec(SIX))
    by_point = dict(zip([(p["scene"], p["method"]) for p in sweep.parse_spec(SIX).points], plan.keys))
    result = ho.render("fins", width=64, height=48, lights=3, shadow_resolution=64, ssao_samples=4)
    assert found[by_point[("fins", "render")]] == {n: buffer_digest(a) for n, a in result.buffers.items()}
    truth = ho.render_truth("sphere", width=64, height=48, samples=16)
    assert found[by_point[("sphere", "truth")]]["final"] == buffer_digest(truth["final"])


@pytest.mark.slow
@pytest.mark.parametrize("workers, processes", [(2, True), (2, False)])
def test_the_bits_do_not_depend_on_the_workers(one_worker, tmp_path, workers, processes):
    summary = sweep.run_sweep(SIX, tmp_path / "store", workers=workers, processes=processes)
    assert summary.ok and len(summary.rendered) == 6
    assert digests(tmp_path / "store") == one_worker[1]
    report = sweep.verify_store(tmp_path / "store", workers=workers, processes=processes)  # truths, exports too
    assert report.ok and sorted(row[1] for row in report.rows) == ["export"] * 2 + ["render"] * 2 + ["truth"] * 2


def test_an_existing_scheduler_is_used_by_its_address(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0",
                      silence_logs=50) as cluster:
        summary = sweep.run_sweep({"fixed": TINY, "axes": {"scene": ["plane", "sphere"]}}, tmp_path / "store",
                                  scheduler=cluster.scheduler_address)
    assert summary.ok and len(summary.rendered) == 2 and cluster.scheduler_address in summary.cluster


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_then_a_rerun_completes_the_store(tmp_path):
    """One worker is killed while it renders (Dask gives its entry to another), then the whole
    cluster goes away mid-sweep; the rerun completes the store with the bits of a 1-worker run."""
    from distributed import Client, LocalCluster

    root = tmp_path / "store"
    heavier = {"fixed": dict(TINY, width=160, height=120, shadow_res=256, lights=8),
               "axes": {"scene": ["sphere", "fins", "plane"], "seed": [0, 1, 2, 3]}}
    reference = sweep.run_sweep(heavier, tmp_path / "reference", workers=1)
    killed, outcome = [], {}
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=50)
    client = Client(cluster)

    def run():
        try:
            outcome["summary"] = sweep.run_sweep(heavier, root, client=client)
        except Exception as exc:  # noqa: BLE001 - whatever the lost cluster caused, the rerun must repair
            outcome["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120
    marker = root / "store.json"  # the store is one once its marker is written (the folders come first)
    while time.monotonic() < deadline and thread.is_alive() and len(Store(root).keys() if marker.is_file() else []) < 4:
        busy = [w for w, tasks in client.processing().items() if tasks]
        if not killed and busy and marker.is_file() and Store(root).keys():
            os.kill(client.run(os.getpid)[busy[0]], signal.SIGKILL)
            killed.append(busy[0])
        time.sleep(0.02)
    client.close()
    cluster.close()
    thread.join(120)
    present = len(Store(root).keys())
    assert killed and not thread.is_alive() and present < 12, (killed, present, outcome)
    rerun = sweep.run_sweep(heavier, root, workers=2)
    assert rerun.ok and len(rerun.skipped) == present and len(rerun.rendered) == 12 - present
    assert digests(root) == digests(tmp_path / "reference") and len(digests(root)) == 12
    assert reference.ok and not os.listdir(root / "staging")


def test_damaged_entries_are_rendered_again_with_the_same_bits(one_worker, tmp_path):
    root = tmp_path / "store"
    first = sweep.run_sweep(SIX, root, workers=2, processes=False)
    store = Store(root)
    methods = {key: record["method"] for key, record in store.records().items()}
    exr = [k for k in store.keys() if methods[k] != "truth"][:2]
    truth = next(k for k in store.keys() if methods[k] == "truth")
    (store.path(exr[0]) / "buffers.exr").write_bytes(b"truncated")
    (store.path(exr[1]) / "manifest.json").unlink()
    (store.path(truth) / "truth_extra.exr").write_bytes(b"\0" * 10)
    again = sweep.run_sweep(SIX, root, workers=2, processes=False)
    assert sorted(again.redone) == sorted(exr + [truth]) == sorted(again.rendered)
    assert len(again.skipped) == 3 and again.ok and first.ok
    assert digests(root) == one_worker[1]
    third = sweep.run_sweep(SIX, root, workers=1, processes=False)
    assert len(third.skipped) == 6 and not third.rendered


def test_a_failing_entry_is_retried_once_and_reported_without_stopping_the_others(tmp_path, monkeypatch):
    spec = {"fixed": TINY, "entries": [{"scene": "plane"}, {"scene": "sphere", "width": 16384, "height": 16384},
                                       {"scene": "sphere"}]}
    calls = {}
    original = sweep.produce

    def counting(entry, directory):  # the threads of an in-process cluster see this patch
        calls[entry["key"]] = calls.get(entry["key"], 0) + 1
        if entry["task"]["scene"] == "plane" and calls[entry["key"]] == 1:
            raise OSError("a transient failure")
        return original(entry, directory)

    monkeypatch.setattr(sweep.entry, "produce", counting)  # execute_entry calls it
    monkeypatch.setattr(sweep.cluster, "available_memory", lambda: 8 * 2**30)  # the workers' memory, on any machine
    summary = sweep.run_sweep(spec, tmp_path / "store", workers=2, processes=False)
    plan = sweep.plan(sweep.parse_spec(spec))
    plane, huge, sphere = plan.keys
    assert calls == {plane: 2, sphere: 1}  # the entry that cannot fit is not sent to a worker
    assert summary.retried == [plane] and sorted(summary.rendered) == sorted([plane, sphere])
    ((key, parameters, error, attempts),) = summary.failures
    assert (key, attempts, parameters["width"]) == (huge, 0, 16384)
    assert error.startswith("ResourceError: this render needs about") and "\n" not in error
    assert f"FAILED {huge[:16]}" in summary.format() and not summary.ok
    assert sorted(Store(tmp_path / "store").keys()) == sorted([plane, sphere])


def test_verify_renders_again_and_compares_the_bits(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('[fixed]\nwidth = 32\nheight = 24\nshadow_res = 32\nssao_samples = 4\n'
                    '[axes]\nscene = ["sphere", "plane"]\nlights = [2, 3]\n')
    root = tmp_path / "store"
    assert main(["sweep", str(spec), "--out", str(root), "--threads", "--workers", "2", "--quiet"]) == 0
    assert main(["sweep", "--verify", str(root), "--threads", "--quiet"]) == 0
    assert "4 of 4 entries match bit for bit" in capsys.readouterr().out
    store = Store(root)
    tampered, damaged = store.keys()[:2]
    old = store.entry(tampered).digests["triangle_id"]
    # the recorded bits, not the files (in entry.json and manifest.json, as an older build would
    # have recorded them; the files' SHA-256s recorded again, so the entry stays valid)
    for name in ("manifest.json", ENTRY_NAME):
        path = store.path(tampered) / name
        path.write_text(path.read_text().replace(old, "0" * 64))
    meta = json.loads((store.path(tampered) / ENTRY_NAME).read_text())
    meta["files"]["manifest.json"] = file_digest(store.path(tampered) / "manifest.json")
    (store.path(tampered) / ENTRY_NAME).write_text(json.dumps(meta))
    (store.path(damaged) / "final.png").unlink()
    assert main(["sweep", "--verify", str(root), "--sample", "4", "--threads", "--quiet"]) == 1
    out = capsys.readouterr().out
    assert f"{tampered[:16]} render  MISMATCH" in out and "1 of 10 buffers differ (triangle_id: stored file and fresh render)" in out
    assert f"{damaged[:16]} ?       damaged" in out and "final.png is missing" in out
    assert "2 of 4 entries match bit for bit" in out
    assert sweep.sample_keys(store.keys(), 2) == [store.keys()[0], store.keys()[2]]


def test_an_animation_frame_is_the_frame_hybridocc_animate_renders(tmp_path):
    spec = {"fixed": dict(TINY, scene="tube"), "axes": {"frame": [0, 5]}}
    summary = sweep.run_sweep(spec, tmp_path / "store", workers=1, processes=False)
    assert summary.ok
    frames = ho.render_animation("tube", frames=None, width=64, height=48, lights=3, shadow_resolution=64,
                                 ssao_samples=4)
    store = Store(tmp_path / "store")
    for key, k in zip(summary.keys, (0, 5)):
        assert store.entry(key).digests["final"] == buffer_digest(frames[k]["final"])


BAD_SPECS = [
    ("[fixed]\nwidth = 64\n[axes]\nsize = [[32, 24]]\n", "give size or width/height, not both"),
    ("[axes]\nscene = ['sphere']\n[extra]\nx = 1\n", "unknown table 'extra'"),
    ("[axes]\nscenes = ['sphere']\n", "unknown name 'scenes'"),
    ("[axes]\nlights = 4\n", "[axes] lights must be a non-empty list"),
    ("[axes]\nlights = []\n", "[axes] lights must be a non-empty list"),
    ("[fixed]\nlights = [4]\n", "lights must be one value, got a list"),
    ("[axes]\nlights = [4, 8]\n[[entries]]\nlights = 5\n", "entry 1: lights = 5 is not one of the [axes] values"),
    ("[axes]\nlights = [4, 8]\n[[entries]]\nseed = 1\n", "entry 1 does not give 'lights'"),
    ("[axes]\nmethod = ['paint']\n", "method must be one of render, truth, export"),
    ("[axes]\nlights = [0]\n", "entry 1 (lights=0): lights must be an integer in [1, 4096]"),
    ("[axes]\nscene = ['nowhere.obj']\n", "scene 'nowhere.obj' is neither a built-in scene"),
    ("[axes]\nframe = [2]\n", "scene 'default' is not an animation"),
    ("[axes]\nscene = ['flag']\n", "scene 'flag' is an animation: give the frame"),
    ("[axes]\nscene = ['flag']\nframe = [-1]\n", "frame index"),
    ("[axes]\nlights = [4,\n", "invalid TOML"),
    ("[axes]\nprobe = ['uniform:bright']\n", "the radiance after 'uniform:' must be a number"),
    ("[fixed]\nshadow_maps = 'all'\n[axes]\nlights = [2]\n", "shadow_maps applies to method export only"),
]


@pytest.mark.parametrize("text, message", BAD_SPECS)
def test_bad_specs_give_one_line_exit_2_and_write_nothing(tmp_path, capsys, text, message):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    with pytest.raises(HybridoccError) as info:
        sweep.run_sweep(spec, tmp_path / "store")
    assert message in str(info.value) and "\n" not in str(info.value)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "store")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and str(spec) in err
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize("args, message", [
    (["sweep", "--out", "x"], "needs SPEC and --out STORE"),
    (["sweep", "--verify", "nowhere"], "not a hybridocc store"),
    (["sweep", "s.toml", "--out", "x", "--sample", "2"], "--sample applies to --verify only"),
    (["sweep", "s.yaml", "--out", "x"], "sweep specs are TOML"),
    (["sweep", "s.toml", "--out", "x", "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"], "workers sizes the local"),
])
def test_bad_command_lines(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text("[axes]\nlights = [2]\n")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "x").exists()


def test_without_dask_a_sweep_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed now fails
    with pytest.raises(sweep.DistDependencyError, match=r"pip install 'hybridocc\[dist\]'"):
        sweep.run_sweep({"axes": {"lights": [2]}}, tmp_path / "store")
    assert not (tmp_path / "store").exists()


def test_the_core_does_not_import_dask():
    code = ("import sys, hybridocc, hybridocc.cli, hybridocc.sweep, hybridocc.formats.store, hybridocc.testing; "
            "hybridocc.cli.build_parser(); print(sorted(m for m in ('dask', 'distributed') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_store_the_workers_cannot_see_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep.cluster, "store_visible", lambda root, store_id: False)  # seen by in-process workers
    with pytest.raises(HybridoccError, match="cannot see the store .* every worker shares, under the same path"):
        sweep.run_sweep({"fixed": TINY, "axes": {"scene": ["plane"]}}, tmp_path / "store", processes=False)
    assert not (tmp_path / "store").exists()  # the store this run created is removed again
