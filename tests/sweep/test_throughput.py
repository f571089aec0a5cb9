"""Throughput of sweeps (issue 28, item 3): the worker's cache of scenes, probes and light lists,
largest entries first, and the timings an entry records.

The cache must change no bit and no manifest: every entry is compared with what the plain API
(``hybridocc.render``, ``render_truth``, ``render_animation``, ``export``) writes for its
settings, camera and inputs; a changed file must be loaded again; the cache must stay within its
budget of bytes.
"""
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import hybridocc as ho
from hybridocc import pipeline, sweep
from hybridocc.errors import InputFileError
from hybridocc.formats.export import export
from hybridocc.formats.store import ENTRY_NAME, Store
from hybridocc.model.probe import save_probe
from hybridocc.sweep import entry as sweep_entry
from hybridocc.sweep._worker_cache import WorkerCache
from hybridocc.sweep.cluster import Cluster
from hybridocc.sweep.planning import entry_cost, order_largest_first

TINY = {"width": 64, "height": 48, "shadow_res": 64, "ssao_samples": 4, "samples": 16, "lights": 3}


def planned(entries, fixed=TINY, base_dir=None):
    spec = {"fixed": fixed, "entries": entries}
    return sweep.plan(sweep.parse_spec(spec) if base_dir is None else sweep.parse_spec(spec, base_dir=base_dir))


def without_timings(record):
    """A manifest or oracle.json without what measures time (``timings_s``, a truth's ``rays_per_second``)."""
    record = json.loads(json.dumps(record))
    record.pop("timings_s", None)
    if isinstance(record.get("truth"), dict):
        record["truth"].pop("rays_per_second", None)
    return record


def written(directory):
    """(digests of the manifest's buffers and an oracle's arrays, manifest, oracle.json or None)."""
    manifest = json.loads((Path(directory) / "manifest.json").read_text())
    digests = {name: e["sha256"] for name, e in manifest["buffers"].items()}
    oracle = None
    if (Path(directory) / "oracle.json").is_file():
        oracle = json.loads((Path(directory) / "oracle.json").read_text())
        digests.update({f"array:{name}": e["sha256"] for name, e in oracle["arrays"].items()})
    return digests, without_timings(manifest), None if oracle is None else without_timings(oracle)


def plain_api(task, inputs, directory):
    """What the public API writes for a planned entry: its settings, camera and inputs, the probe
    handed over as a Probe (as a sweep always has), the scene by its name or path."""
    camera = ho.Camera.from_dict(inputs["camera"])
    source = task["probe"]
    probe = ho.default_probe() if source == "default" else ho.load_probe(source, layout=task["probe_layout"])
    scene = task["scene"]
    if task["frame"] is not None and task["method"] != "render":  # a frame as the animation poses it
        scene = ho.get_animation(task["scene"]).frame(task["frame"])
    if task["method"] == "truth":
        ho.write_truth(ho.render_truth(scene, probe, settings=ho.TruthSettings(**task["settings"]),
                                       camera=camera), directory)
    elif task["method"] == "export":
        export(directory, scene, probe, settings=ho.RenderSettings(**task["settings"]), camera=camera,
               shadow_maps=task["shadow_maps"])
    elif task["frame"] is not None:
        (frame,) = ho.render_animation(task["scene"], probe, frames=[task["frame"]],
                                       settings=ho.RenderSettings(**task["settings"]), camera=camera)
        ho.write_render(frame, directory)
    else:
        ho.write_render(ho.render(task["scene"], probe, settings=ho.RenderSettings(**task["settings"]),
                                  camera=camera), directory)
    return written(directory)


def produced(entry, directory, cache):
    digests = sweep.produce(entry, directory, cache)
    found = written(directory)
    assert digests == found[0]  # what produce returns is what it wrote
    return found


def test_a_warm_cache_gives_the_bits_and_manifests_of_the_plain_api(tmp_path, repo_root):
    """Every method and input kind, cold (a cache that keeps nothing), then twice through one
    cache (the second time from it alone): the files say what the plain API's say."""
    plan = planned([
        {"scene": "sphere"},
        {"scene": "sphere", "background": True, "probe_rotation": 30.0},
        {"scene": "sphere", "lights": 5, "probe_rotation": 30.0},
        {"scene": "fins", "method": "truth", "level": "lights"},
        {"scene": "fins", "method": "truth", "level": "probe"},
        {"scene": "sphere", "method": "export"},
        {"scene": "tube", "frame": 2},
        {"scene": "tube", "frame": 2, "background": True},
        {"scene": "tube", "frame": 2, "method": "export"},
        {"scene": "tube", "frame": 2, "method": "truth", "level": "lights"},
        {"scene": str(repo_root / "data" / "tiles.glb"), "probe": str(repo_root / "data" / "sky.hdr")},
        {"scene": str(repo_root / "data" / "tiles.glb"), "probe": str(repo_root / "data" / "sky.hdr"),
         "method": "truth", "level": "lights"},
    ])
    cache = WorkerCache()
    references = [plain_api(e["task"], e["inputs"], tmp_path / f"api{i}") for i, e in enumerate(plan.tasks)]
    for i, (entry, reference) in enumerate(zip(plan.tasks, references)):
        assert produced(entry, tmp_path / f"cold{i}", WorkerCache(0)) == reference, entry["parameters"]
        assert produced(entry, tmp_path / f"first{i}", cache) == reference, entry["parameters"]
    misses = cache.misses
    for i, (entry, reference) in enumerate(zip(plan.tasks, references)):
        assert produced(entry, tmp_path / f"again{i}", cache) == reference, entry["parameters"]
    assert cache.misses == misses and cache.hits > 0  # the second round came from the cache alone


def test_a_fresh_worker_keeps_its_inputs_and_records_where_the_seconds_went(tmp_path):
    """One worker process renders 4 entries of one scene and probe: the bits of the plain API;
    the first entry records the process's start-up and its kernel loads, the others find the
    scene, the probe and (with the same light count) the lights in the worker's cache."""
    fixed = {k: v for k, v in TINY.items() if k != "shadow_res"}
    spec = {"fixed": dict(fixed, scene="fins"), "axes": {"seed": [0, 1], "shadow_res": [32, 64]}}
    summary = sweep.run_sweep(spec, tmp_path / "store", workers=1, processes=True)
    assert summary.ok and len(summary.rendered) == 4
    store = Store(tmp_path / "store")
    records = store.records()
    timings = []
    for key in summary.keys:
        meta = json.loads((store.path(key) / ENTRY_NAME).read_text())
        assert store.check(key) == ("valid", "")  # the extra field leaves the entry valid
        reference = plain_api(meta["task"], meta["inputs"], tmp_path / key[:8])[0]
        assert store.entry(key).digests == reference
        recorded = records[key]["timings"]
        assert {k: v for k, v in recorded.items() if k not in ("publish_s", "entry_s")} == meta["timings"]
        parts = recorded["load_s"] + recorded["render_s"] + recorded["write_s"]
        assert 0 < parts <= meta["time_s"] + 1e-5 and meta["time_s"] <= recorded["entry_s"]
        assert recorded["publish_s"] > 0
        timings.append(recorded)
    first = [t for t in timings if t["first"]]
    assert len(first) == 1 and first[0]["startup_s"] > 0.5  # an interpreter that imported hybridocc and Dask
    assert first[0]["jit_s"] > 0 and first[0]["cache"] == {"probe": "miss", "scene": "miss", "lights": "miss"}
    later = [t for t in timings if not t["first"]]
    assert all("startup_s" not in t for t in later)
    assert all(t["cache"] == {"probe": "hit", "scene": "hit", "lights": "hit"} for t in later)
    assert max(t["jit_s"] for t in later) < first[0]["jit_s"]


def cube_obj(path, size=1.0):
    """A cube of side ``size`` (a 3-character number: every variant has the same bytes' length)."""
    s = f"{size:.1f}"
    assert len(s) == 3
    corners = [(x, y, z) for x in ("0.0", s) for y in ("0.0", s) for z in ("0.0", s)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
    text += "".join(f"f {a} {b} {c}\nf {a} {c} {d}\n" for a, b, c, d in faces)
    path.write_text(text)
    return path


def rewrite_keeping_size_and_mtime(path, write):
    """``write(path)`` a new content of the same length, and set the old modification time back:
    only the bytes tell the files apart."""
    before = os.stat(path)
    write(path)
    after = os.stat(path)
    assert after.st_size == before.st_size
    os.utime(path, ns=(before.st_atime_ns, before.st_mtime_ns))


def test_a_changed_scene_file_is_loaded_again(tmp_path):
    mesh = cube_obj(tmp_path / "cube.obj", 1.0)
    (old,) = planned([{"scene": "cube.obj"}], base_dir=tmp_path).tasks
    cache = WorkerCache()
    old_digests = produced(old, tmp_path / "old", cache)[0]
    rewrite_keeping_size_and_mtime(mesh, lambda p: cube_obj(p, 2.0))
    # the plan's geometry is not the file's any more: refused, as without the cache
    with pytest.raises(InputFileError, match="the scene changed since the sweep was planned"):
        sweep.produce(old, tmp_path / "stale", cache)
    (new,) = planned([{"scene": "cube.obj"}], base_dir=tmp_path).tasks
    assert new["key"] != old["key"]
    found = produced(new, tmp_path / "new", cache)
    assert found == produced(new, tmp_path / "cold", WorkerCache(0)) and found[0] != old_digests


def test_a_changed_texture_is_loaded_again(tmp_path):
    """A texture the mesh names changes, the mesh file does not: the kept scene's digest is not
    the plan's, so it is loaded again."""
    from PIL import Image

    pixels = np.full((4, 4, 3), 200, np.uint8)
    Image.fromarray(pixels).save(tmp_path / "tex.png")
    (tmp_path / "m.mtl").write_text("newmtl mat\nKd 1 1 1\nmap_Kd tex.png\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 0.5\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\nusemtl mat\n"
                                    "f 1/1 2/2 5/5\nf 2/2 3/3 5/5\nf 3/3 4/4 5/5\nf 4/4 1/1 5/5\nf 1/1 3/3 2/2\n")
    (old,) = planned([{"scene": "m.obj"}], base_dir=tmp_path).tasks
    cache = WorkerCache()
    old_found = produced(old, tmp_path / "old", cache)
    Image.fromarray(pixels // 2).save(tmp_path / "tex.png")
    (new,) = planned([{"scene": "m.obj"}], base_dir=tmp_path).tasks
    assert new["key"] != old["key"]
    found = produced(new, tmp_path / "new", cache)
    assert found == produced(new, tmp_path / "cold", WorkerCache(0)) and found[0] != old_found[0]


def test_a_changed_probe_file_is_loaded_again(tmp_path):
    radiance = np.ones((16, 32, 3), np.float32)
    radiance[:8] = 4.0  # a bright upper half
    save_probe(tmp_path / "sky.pfm", ho.Probe(radiance))
    (old,) = planned([{"scene": "sphere", "probe": "sky.pfm"}], base_dir=tmp_path).tasks
    cache = WorkerCache()
    old_digests = produced(old, tmp_path / "old", cache)[0]
    rewrite_keeping_size_and_mtime(tmp_path / "sky.pfm", lambda p: save_probe(p, ho.Probe(radiance[::-1].copy())))
    with pytest.raises(InputFileError, match="the probe changed since the sweep was planned"):
        sweep.produce(old, tmp_path / "stale", cache)
    (new,) = planned([{"scene": "sphere", "probe": "sky.pfm"}], base_dir=tmp_path).tasks
    found = produced(new, tmp_path / "new", cache)
    assert found == produced(new, tmp_path / "cold", WorkerCache(0)) and found[0] != old_digests


def scene_bytes(name):
    """Bytes of a built-in scene's arrays, counted here: vertices, faces, normals, albedo."""
    scene = ho.get_scene(name)
    return sum(a.nbytes for a in (scene.vertices, scene.faces, scene.normals, scene.albedo))


def test_the_cache_holds_at_most_its_budget_least_recently_used_out():
    sphere, plane, fins, default = (scene_bytes(n) for n in ("sphere", "plane", "fins", "default"))
    assert plane + fins < sphere < default
    budget = sphere + fins + 1024  # the two fit, with room for small arrays (bounds); a third does not
    cache = WorkerCache(budget)
    held = []
    for name in ("sphere", "fins", "sphere", "plane", "fins", "default", "sphere"):
        (scene, info), hit = cache.scene(name, 0.0)
        assert scene.digest() == ho.get_scene(name).digest() and info["source"] == f"builtin:{name}"
        held.append((name, hit, [key[1] for key in cache.keys()], cache.bytes))
        assert cache.bytes <= budget
    assert [(name, hit, keys) for name, hit, keys, _ in held] == [
        ("sphere", False, ["sphere"]),
        ("fins", False, ["sphere", "fins"]),
        ("sphere", True, ["fins", "sphere"]),
        ("plane", False, ["sphere", "plane"]),  # fins, the least recently used, made room
        ("fins", False, ["plane", "fins"]),  # then sphere: plane + fins + sphere > budget
        ("default", False, ["plane", "fins"]),  # larger than the whole budget: used, not kept
        ("sphere", False, ["fins", "sphere"]),
    ]
    assert held[1][3] >= sphere + fins and held[4][3] >= plane + fins
    assert cache.evictions == 3


def test_entries_through_a_tiny_cache_keep_their_bits_and_its_bound(tmp_path):
    plan = planned([{"scene": s, "seed": k} for s in ("sphere", "fins", "plane") for k in (0, 1)]
                   + [{"scene": "sphere", "seed": 2}])
    # the probe and the small scenes (fins, plane) fit together; the sphere only evicting them
    budget = ho.default_probe().radiance.nbytes + scene_bytes("fins") + scene_bytes("plane") + 4096
    assert scene_bytes("sphere") + ho.default_probe().radiance.nbytes > budget
    cache = WorkerCache(budget)
    for i, entry in enumerate(plan.tasks):
        assert produced(entry, tmp_path / f"tiny{i}", cache) == produced(entry, tmp_path / f"cold{i}", WorkerCache(0))
        assert cache.bytes <= budget
    assert cache.evictions > 0 and cache.hits > 0


def test_a_render_refused_for_memory_while_the_cache_holds_some_runs_with_it_empty(tmp_path, monkeypatch):
    """The render's own memory check (80 % of what is available) must not fail an entry because
    the cache holds memory: the entry is tried again with the cache emptied."""
    (entry,) = planned([{"scene": "sphere"}]).tasks
    reference = produced(entry, tmp_path / "cold", WorkerCache(0))
    need = pipeline.estimate_memory(ho.RenderSettings(**entry["task"]["settings"]), ho.get_scene("sphere"))
    cache = WorkerCache()
    cache.scene("fins", 0.0)  # held for an earlier entry: the memory the render finds missing
    monkeypatch.setattr(pipeline, "available_memory",
                        lambda: need if any(key[1] == "fins" for key in cache.keys()) else 10 * need)
    assert produced(entry, tmp_path / "warm", cache) == reference
    assert [key[1] for key in cache.keys() if key[0] == "scene"] == ["sphere"]  # emptied, then filled again
    monkeypatch.setattr(pipeline, "available_memory", lambda: need)  # refused without a cache too
    with pytest.raises(ho.ResourceError, match="this render needs about"):
        sweep.produce(entry, tmp_path / "refused", cache)


def task(key, method="render", width=320, height=240, **settings):
    """A hand-made planned entry: what entry_cost reads."""
    defaults = {"render": {"lights": 128, "shadow_resolution": 512, "ssao_samples": 16, "supersample": 1},
                "truth": {"level": "probe", "lights": 128, "samples": 64, "repeats": 2}}[method]
    return {"key": key, "inputs": {"camera": {"width": width, "height": height}},
            "task": {"method": method, "settings": dict(defaults, **settings)}}


def test_entries_are_ordered_largest_first():
    tasks = [task("small", lights=8, shadow_resolution=256), task("maps", lights=512, shadow_resolution=1024),
             task("truth", "truth", samples=1024), task("big", width=1280, height=960, lights=64),
             task("lights", "truth", level="lights", lights=8)]
    pixels = 320 * 240
    # the documented estimate, by hand: maps 512 x 1024^2 texels; the probe truth P x 1024 x 2 rays
    assert entry_cost(tasks[1]) == pytest.approx(pixels * (1e-6 + 512 * 0.8e-8 + 16 * 7e-9) + 512 * 1024**2 * 9e-9)
    assert entry_cost(tasks[2]) == pytest.approx(pixels * 1e-6 + pixels * 2048 * 1.4e-7)
    assert [t["key"] for t in order_largest_first(tasks)] == ["truth", "maps", "big", "lights", "small"]
    costs = {"small": 3.0, "maps": 1.0, "truth": 2.0, "big": 3.0, "lights": 0.5}  # ties keep the given order
    assert [t["key"] for t in order_largest_first(tasks, costs)] == ["small", "big", "truth", "maps", "lights"]
    assert [t["key"] for t in order_largest_first(tasks, {"maps": 1e9})][0] == "maps"  # the others estimated


def test_the_plan_estimates_cost_with_its_scenes_triangles():
    plan = planned([{"scene": "fins"}, {"scene": "default"}, {"scene": "fins", "lights": 30}])
    fins, default, more = plan.costs
    assert default > fins and more > fins  # 103,460 triangles against 1,284; 30 lights against 3
    triangles = ho.get_scene("default").triangle_count - ho.get_scene("fins").triangle_count
    assert default - fins == pytest.approx(3 * triangles * 3.6e-8)  # 3 lights; the same 64 x 48 pixels
    keys = [e["key"] for e in plan.tasks]
    ordered = order_largest_first(plan.tasks, dict(zip(keys, plan.costs)))
    assert [e["key"] for e in ordered] == [keys[1], keys[2], keys[0]]


#: keys in the order note_start saw them (a module-level function: Dask pickles it by reference)
STARTED = []


def note_start(entry, store_root, numba_threads=None):
    STARTED.append(entry["key"])
    return {"key": entry["key"]}


def test_entries_start_in_the_order_given(tmp_path):
    """One worker thread runs the entries one by one in the order map_entries got them."""
    plan = planned([{"scene": "plane", "seed": k} for k in range(6)])
    order = [plan.tasks[i] for i in (3, 0, 5, 1, 4, 2)]
    STARTED.clear()
    with Cluster(workers=1, processes=False) as cluster:
        failures = cluster.map_entries(note_start, order, (str(tmp_path), 1), retries=0, on_done=lambda *a: None)
    assert not failures and STARTED == [e["key"] for e in order]


def test_execute_entry_records_timings_the_store_accepts(tmp_path):
    store = Store(tmp_path / "store", create=True)
    first, second = planned([{"scene": "plane", "seed": 0}, {"scene": "plane", "seed": 1}]).tasks
    records = [sweep_entry.execute_entry(e, os.fspath(store.root)) for e in (first, second)]
    for entry, record in zip((first, second), records):
        assert store.check(entry["key"]) == ("valid", "")
        meta = store.read_meta(entry["key"])
        assert set(meta["timings"]) >= {"load_s", "render_s", "write_s", "jit_s", "cache", "first"}
        assert set(record["timings"]) == set(meta["timings"]) | {"publish_s", "entry_s"}
    assert records[1]["timings"]["cache"]["scene"] == "hit" and not records[1]["timings"]["first"]


def test_verify_loads_its_inputs_afresh(monkeypatch, tmp_path):
    """recompute_digests does not take the scene from the worker's cache (a verification must not
    lean on what it verifies): a kept scene whose arrays were swapped would go unnoticed."""
    (entry,) = planned([{"scene": "sphere"}]).tasks
    fresh = sweep.recompute_digests(entry)
    cache = sweep_entry.worker_cache()
    (scene, info), _ = cache.scene("sphere", 0.0)
    wrong = replace(scene, albedo=scene.albedo * np.float32(0.5))
    monkeypatch.setattr(cache, "scene", lambda *a, **k: ((wrong, info), True))
    assert sweep.recompute_digests(entry) == fresh


def test_the_sweep_sends_its_entries_largest_first(tmp_path, monkeypatch):
    # the sweep itself, not just the helper: the list handed to the cluster is in falling cost
    from hybridocc.sweep import run as sweep_run

    sent = []
    monkeypatch.setattr(sweep_run, "produce_entries",
                        lambda cluster, store, todo, summary, retries, progress: sent.extend(todo))
    entries = [{"scene": "plane", "lights": 1}, {"scene": "sphere", "lights": 8, "width": 128, "height": 96},
               {"scene": "plane", "lights": 4}]
    sweep.run_sweep({"fixed": TINY, "entries": entries}, tmp_path / "store", workers=1, processes=False)
    lights = [e["parameters"]["lights"] for e in sent]
    assert lights == [8, 4, 1]  # the spec's order is 1, 8, 4
    assert [entry_cost(e) for e in sent] == sorted((entry_cost(e) for e in sent), reverse=True)


def test_an_object_store_that_did_not_answer_is_tried_again_a_refusal_is_not():
    from hybridocc.errors import ParameterError, StoreAccessError
    from hybridocc.sweep.cluster import run_reporting

    def fails(error):
        raise error

    assert run_reporting(fails, StoreAccessError("s3://b/x: cannot read (SlowDown)"))[2] is True
    assert run_reporting(fails, OSError("disk full"))[2] is True
    assert run_reporting(fails, ParameterError("lights must be >= 1"))[2] is False
    assert run_reporting(fails, InputFileError("missing"))[2] is False


def test_a_float_setting_written_as_an_int_is_the_same_entry():
    # canonical JSON tells 1 from 1.0; the same render must have one key, or a consumer asking for
    # ssao_radius=1.0 misses the entry a spec wrote as 1 (and a second sweep renders it again)
    as_int = planned([{"scene": "sphere", "ssao_radius": 1, "probe_rotation": 90}])
    as_float = planned([{"scene": "sphere", "ssao_radius": 1.0, "probe_rotation": 90.0}])
    assert as_int.keys == as_float.keys
    assert as_int.tasks[0]["inputs"]["settings"]["ssao_radius"] == 1.0
    assert isinstance(as_int.tasks[0]["inputs"]["settings"]["probe_rotation"], float)
    truth_int = planned([{"scene": "sphere", "method": "truth", "level": "probe", "tolerance": 1}])
    truth_float = planned([{"scene": "sphere", "method": "truth", "level": "probe", "tolerance": 1.0}])
    assert truth_int.keys == truth_float.keys


def test_local_workers_run_without_the_statistical_profiler():
    # Dask's profiler samples every worker thread each 10 ms on the cores the entries use: off
    import dask

    with Cluster(workers=1, processes=True) as cluster:  # the default layout: the worker's own process
        seen = cluster.client.run(lambda: (dask.config.get("distributed.worker.profile.enabled"),
                                           dask.config.get("distributed.admin.tick.interval")))
    assert set(seen.values()) == {(False, "500ms")}
