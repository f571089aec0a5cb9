"""Verification that verifies (issue 29, "Verification that does not verify"): every check reads
what it vouches for.

* ``hybridocc render --verify`` reads and hashes the stored ``buffers.exr`` and ``final.png``
  and compares them with the manifest and with a fresh render: a garbage, zeroed, truncated or
  missing layer, a layer left out of the file, a preview that is not the render's, and a folder
  mixing two runs fail (exit 1, the file named), never "10 of 10 buffers match".
* ``hybridocc sweep --verify`` hashes the stored files of each entry too: a pixel changed
  together with its SHA-256 in entry.json fails, and so does an unreadable layer.
* Store lookups check the entry's own entry.json: an edited index line does not select the
  wrong entry, an edited digest is noticed, one sweep run repairs the index (a line cut short
  included), and an index that is a directory is one line, exit 2.
* The reference cache of the pytest plugin checks the request against what is cached: an edited
  oracle.json and a consistently poisoned reference are rendered again; ``verify=True`` catches
  a cache rewritten whole.
"""
import json
import shutil

import numpy as np
import pytest

from hybridocc.cli import main
from hybridocc.errors import HybridoccWarning
from hybridocc.formats.export import load_export
from hybridocc.formats.store import ENTRY_NAME, INDEX_NAME, Store
from hybridocc.io import buffer_digest, file_digest, read_exr, read_exr_metadata, write_exr

TINY = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]
#: settings of the store entries (a sphere at 4 lights, as in the issue, and a plane)
STORE_TINY = {"width": 24, "height": 18, "lights": 4, "shadow_res": 32, "ssao_samples": 4}


def rewrite_layer(exr, layer, change):
    """Rewrite ``exr`` with ``change(array)`` as its ``layer`` (the other layers and metadata kept);
    returns the new layer's digest."""
    layers = read_exr(exr)
    layers[layer] = change(layers[layer].copy())
    write_exr(exr, layers, metadata=read_exr_metadata(exr))
    return buffer_digest(layers[layer])


def bump_pixel(array):
    array.reshape(-1)[5] += 1
    return array


# --------------------------------------------------------------------------- render --verify


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    """A render folder (the built-in sphere) and, beside it, a render of other settings."""
    root = tmp_path_factory.mktemp("runs")
    assert main(["render", "sphere", *TINY, "--out", str(root / "run")]) == 0
    assert main(["render", "sphere", *TINY[:5], "3", *TINY[6:], "--out", str(root / "other")]) == 0
    return root


def run_copy(good_run, tmp_path):
    shutil.copytree(good_run / "run", tmp_path / "run")
    return tmp_path / "run"


def verify_out(run, capsys):
    capsys.readouterr()
    code = main(["render", "--verify", str(run / "manifest.json"), "--quiet"])
    return code, capsys.readouterr().out


def test_a_good_folder_verifies_and_says_what_was_compared(good_run, tmp_path, capsys):
    code, out = verify_out(run_copy(good_run, tmp_path), capsys)
    assert code == 0, out
    assert "10 of 10 buffers match bit for bit (manifest.json, the stored buffers.exr and a fresh render)" in out
    assert "final.png: holds the fresh render's preview" in out


@pytest.mark.parametrize("damage", ["garbage", "zeroed", "deleted", "truncated", "a directory"])
def test_render_verify_fails_on_a_damaged_buffers_exr(good_run, tmp_path, capsys, damage):
    run = run_copy(good_run, tmp_path)
    exr = run / "buffers.exr"
    data = exr.read_bytes()
    exr.unlink()
    if damage == "garbage":
        exr.write_bytes(np.random.default_rng(1).bytes(len(data)))
    elif damage == "zeroed":
        exr.write_bytes(bytes(len(data)))
    elif damage == "truncated":
        exr.write_bytes(data[: len(data) // 2])
    elif damage == "a directory":
        exr.mkdir()
    code, out = verify_out(run, capsys)
    assert code == 1, out
    assert "0 of 10 buffers match" in out and "10 of 10" not in out
    assert f"UNREAD final, global, visibility, ao, ao_raw, depth, normal, albedo, position, triangle_id: {exr}" in out


def test_render_verify_fails_on_a_layer_left_out_of_buffers_exr(good_run, tmp_path, capsys):
    run = run_copy(good_run, tmp_path)
    layers = read_exr(run / "buffers.exr")
    del layers["ao"]
    write_exr(run / "buffers.exr", layers)
    code, out = verify_out(run, capsys)
    assert code == 1 and "9 of 10 buffers match" in out
    assert "ao           UNREAD" in out and "holds no layer 'ao'" in out


def test_render_verify_fails_on_a_changed_pixel_even_with_its_digest_in_the_manifest(good_run, tmp_path, capsys):
    run = run_copy(good_run, tmp_path)
    manifest = json.loads((run / "manifest.json").read_text())
    changed = rewrite_layer(run / "buffers.exr", "depth", bump_pixel)
    manifest["buffers"]["depth"]["sha256"] = changed  # file and manifest agree; the render does not
    (run / "manifest.json").write_text(json.dumps(manifest))
    code, out = verify_out(run, capsys)
    assert code == 1 and "9 of 10 buffers match" in out
    assert f"depth        match     MISMATCH  {changed[:16]} render gives" in out


def test_render_verify_fails_on_a_folder_mixing_two_runs(good_run, tmp_path, capsys):
    """What a kill between an unatomic folder's renames leaves: a new buffers.exr beside the old
    manifest.json and final.png."""
    run = run_copy(good_run, tmp_path)
    shutil.copy(good_run / "other" / "buffers.exr", run / "buffers.exr")
    code, out = verify_out(run, capsys)
    assert code == 1 and "MISMATCH" in out and "10 of 10" not in out


@pytest.mark.parametrize("damage", ["deleted", "garbage", "another render's"])
def test_render_verify_fails_on_a_final_png_that_is_not_the_renders(good_run, tmp_path, capsys, damage):
    run = run_copy(good_run, tmp_path)
    png = run / "final.png"
    if damage == "deleted":
        png.unlink()
    elif damage == "garbage":
        png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    else:
        shutil.copy(good_run / "other" / "final.png", png)
    code, out = verify_out(run, capsys)
    assert code == 1, out
    assert "10 of 10 buffers match" in out  # the layers are fine: the report says which file is not
    assert "final.png: does NOT hold the fresh render's preview" in out
    assert (str(png) in out) == (damage != "another render's")


# --------------------------------------------------------------------------- a store


def store_entries(root, **axes):
    """A store at ``root`` holding the entries of a product spec over ``axes``, written in this
    process by the function sweep workers run, with its index."""
    from hybridocc.sweep import execute_entry, parse_spec, plan

    store = Store(root, create=True)
    tasks = plan(parse_spec({"fixed": {k: v for k, v in STORE_TINY.items() if k not in axes}, "axes": axes})).tasks
    store.append_index([execute_entry(entry, store.root) for entry in tasks])
    return store


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    return store_entries(tmp_path_factory.mktemp("store") / "refs", scene=["sphere", "plane"]).root


def store_copy(good_store, tmp_path):
    shutil.copytree(good_store, tmp_path / "refs")
    return Store(tmp_path / "refs")


def sphere_key(store):
    return next(k for k in store.keys()
                if json.loads((store.path(k) / ENTRY_NAME).read_text())["parameters"]["scene"] == "sphere")


def entry_digests(store, key):
    return json.loads((store.path(key) / ENTRY_NAME).read_text())["digests"]


def edit_entry(store, key, edit):
    """``edit(meta)`` on entry.json, then every file's SHA-256 in it recorded again: the entry
    stays *valid*, as a careful tamperer would leave it."""
    path = store.path(key) / ENTRY_NAME
    meta = json.loads(path.read_text())
    edit(meta)
    meta["files"] = {name: file_digest(store.path(key) / name) for name in meta["files"]}
    path.write_text(json.dumps(meta))
    assert store.check(key) == ("valid", "")


def sweep_verify(store, capsys):
    pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")
    capsys.readouterr()
    code = main(["sweep", "--verify", str(store.root), "--threads", "--workers", "1", "--quiet"])
    return code, capsys.readouterr().out


def test_sweep_verify_fails_on_a_pixel_changed_with_its_sha_in_entry_json(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    rewrite_layer(store.path(key) / "buffers.exr", "final", bump_pixel)
    edit_entry(store, key, lambda meta: None)  # the file's SHA-256 in entry.json follows the file
    code, out = sweep_verify(store, capsys)
    assert code == 1, out
    assert f"{key[:16]} render  MISMATCH" in out and "1 of 10 buffers differ (final: stored file)" in out
    assert "1 of 2 entries match bit for bit" in out


def test_sweep_verify_fails_on_a_pixel_changed_with_every_digest_that_names_it(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    changed = rewrite_layer(store.path(key) / "buffers.exr", "final", bump_pixel)
    manifest_path = store.path(key) / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["buffers"]["final"]["sha256"] = changed
    manifest_path.write_text(json.dumps(manifest))
    edit_entry(store, key, lambda meta: meta["digests"].update(final=changed))
    code, out = sweep_verify(store, capsys)
    assert code == 1 and "1 of 10 buffers differ (final: fresh render)" in out  # only the fresh render disagrees


@pytest.mark.parametrize("damage", ["garbage", "zeroed"])
def test_sweep_verify_fails_on_an_unreadable_layer(good_store, tmp_path, capsys, damage):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    exr = store.path(key) / "buffers.exr"
    size = exr.stat().st_size
    exr.write_bytes(np.random.default_rng(2).bytes(size) if damage == "garbage" else bytes(size))
    edit_entry(store, key, lambda meta: None)
    code, out = sweep_verify(store, capsys)
    assert code == 1 and f"{key[:16]} render  MISMATCH" in out
    assert "10 of 10 buffers differ (albedo: unreadable, ao: unreadable" in out
    assert f"{exr}: not an OpenEXR file" in out


def test_sweep_verify_fails_on_a_final_png_that_is_not_the_renders(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    other = next(k for k in store.keys() if k != key)
    shutil.copy(store.path(other) / "final.png", store.path(key) / "final.png")
    edit_entry(store, key, lambda meta: None)
    code, out = sweep_verify(store, capsys)
    assert code == 1 and "final.png does not hold the fresh render's preview" in out


def test_sweep_verify_reports_an_index_that_disagrees_with_the_entries(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    index = store.root / INDEX_NAME
    index.write_text(index.read_text().replace('"lights":4', '"lights":999', 1))
    code, out = sweep_verify(store, capsys)
    assert code == 1 and "2 of 2 entries match bit for bit" in out
    assert "disagrees with its entry.json" in out and "Store.rebuild_index()" in out


def test_an_edited_index_line_does_not_select_the_wrong_entry(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    index = store.root / INDEX_NAME
    index.write_text(index.read_text().replace('"lights":4', '"lights":999', 1))  # the sphere's line
    capsys.readouterr()
    assert main(["compare", f"{store.root}#scene=sphere,lights=999", f"{store.root}#scene=sphere,lights=4"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hybridocc: error: ") and "Traceback" not in err
    assert "no store entry matches scene='sphere', lights=999" in err
    assert f"index.jsonl disagrees with entry.json of 1 entry, {key[:16]}" in err
    assert store.lookup(scene="sphere", lights=4).key == key  # the entry's own parameters are used


def test_an_entry_whose_entry_json_parameters_were_edited_is_damaged(good_store, tmp_path):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    meta_path = store.path(key) / ENTRY_NAME
    meta = json.loads(meta_path.read_text())
    meta["parameters"]["lights"] = 999  # the inputs (which hash to the key) still say 4
    meta_path.write_text(json.dumps(meta))
    assert store.check(key) == ("damaged", "its parameters disagree with its inputs in lights")
    with pytest.raises(Exception, match="damaged"):
        store.lookup(scene="sphere", lights=999)


def rerun_sweep(store):
    """The sweep of the store's spec, run again (every entry is there: nothing is rendered)."""
    pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")
    from hybridocc import sweep

    summary = sweep.run_sweep({"fixed": {k: v for k, v in STORE_TINY.items()}, "axes": {"scene": ["sphere", "plane"]}},
                              store.root, workers=1, processes=False)
    assert summary.ok and len(summary.skipped) == 2 and not summary.rendered


def test_an_edited_digest_in_the_index_is_noticed_and_one_rerun_repairs_it(good_store, tmp_path):
    store = store_copy(good_store, tmp_path)
    key = sphere_key(store)
    final = entry_digests(store, key)["final"]
    index = store.root / INDEX_NAME
    index.write_text(index.read_text().replace(final, "0" * 64))
    assert key not in store.records()  # the edited line is not used
    assert store.find(scene="sphere")[0]["digests"]["final"] == final  # the entry's own record is
    records, stale, unparsed = store.index_state()
    assert key in stale and key not in records and unparsed == 0
    rerun_sweep(store)
    assert store.records()[key]["digests"]["final"] == final
    records, stale, unparsed = store.index_state()
    assert not stale and not unparsed


def test_an_index_whose_last_line_was_cut_short_is_repaired_in_one_rerun(good_store, tmp_path):
    store = store_copy(good_store, tmp_path)
    index = store.root / INDEX_NAME
    index.write_bytes(index.read_bytes()[:-40])  # a kill in the middle of the last append
    assert len(store.records()) == 1
    rerun_sweep(store)
    assert sorted(store.records()) == store.keys()
    assert all(json.loads(line)["key"] for line in index.read_text().splitlines())  # every line parses


def test_an_index_that_is_a_directory_is_one_line_exit_2(good_store, tmp_path, capsys):
    store = store_copy(good_store, tmp_path)
    index = store.root / INDEX_NAME
    index.unlink()
    index.mkdir()
    capsys.readouterr()
    assert main(["compare", f"{store.root}#scene=sphere", f"{store.root}#scene=plane"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"store index {index}: is a directory, not a file" in err
    pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")
    spec = tmp_path / "spec.toml"
    spec.write_text("[axes]\nscene = ['plane']\n")
    assert main(["sweep", str(spec), "--out", str(store.root), "--threads", "--workers", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a directory, not a file" in err and "Traceback" not in err
    assert index.is_dir() and sorted(store.keys()) == sorted(Store(good_store).keys())


# --------------------------------------------------------------------------- the reference cache


@pytest.fixture
def cache(tmp_path):
    return tmp_path / "cache"


def poison(ref):
    """Change a pixel of ``final`` in every place that records it -- the .npy, the .bin, their
    SHA-256 in oracle.json, buffers.exr and manifest.json -- so that Export.verify() passes."""
    path, meta = ref.path, json.loads((ref.path / "oracle.json").read_text())
    entry = meta["arrays"]["output_final"]
    array = bump_pixel(np.load(path / entry["npy"]))
    np.save(path / entry["npy"], array, allow_pickle=False)
    (path / entry["bin"]).write_bytes(array.astype("<f4").tobytes())
    entry["sha256"] = rewrite_layer(path / "buffers.exr", "final", lambda a: array)
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["buffers"]["final"]["sha256"] = entry["sha256"]
    (path / "manifest.json").write_text(json.dumps(manifest))
    (path / "oracle.json").write_text(json.dumps(meta))
    return meta


def test_an_edited_oracle_json_setting_is_rendered_again(cache):
    from hybridocc.testing import reference

    ref = reference("plane-small", cache_dir=cache)
    oracle = ref.path / "oracle.json"
    meta = json.loads(oracle.read_text())
    meta["settings"]["lights"] = 16  # 8 -> 16: the arrays still hold the 8-light render
    oracle.write_text(json.dumps(meta))
    with pytest.warns(HybridoccWarning, match=r"rendered again, its oracle.json records other settings than asked: "
                                              r"lights 16 \(asked 8\)"):
        again = reference("plane-small", cache_dir=cache)
    assert again.settings.lights == 8 and json.loads(oracle.read_text())["settings"]["lights"] == 8


def test_a_consistently_poisoned_reference_is_rendered_again(cache):
    from hybridocc.testing import reference

    ref = reference("plane-small", cache_dir=cache)
    good = np.array(ref["final"])
    poison(ref)
    load_export(ref.path).verify()  # every digest in the folder agrees with the poisoned files
    with pytest.warns(HybridoccWarning, match="is not the one the cache's index .* recorded when it was rendered"):
        again = reference("plane-small", cache_dir=cache)
    assert np.array_equal(again["final"], good)


def test_verify_re_renders_and_catches_a_cache_rewritten_whole(cache):
    """The threat model, honestly: whoever can rewrite the cache's index as well poisons the
    default check; ``verify=True`` (``--hybridocc-verify``) re-renders and catches it."""
    from hybridocc.oracle.testing import CACHE_INDEX_DIR, reference_digest
    from hybridocc.testing import reference

    ref = reference("plane-small", cache_dir=cache)
    good = np.array(ref["final"])
    meta = poison(ref)
    index = next((cache / ref.path.parent.name / CACHE_INDEX_DIR).glob("*.json"))
    record = json.loads(index.read_text())
    record["reference_sha256"] = reference_digest(meta)
    index.write_text(json.dumps(record))
    assert not np.array_equal(reference("plane-small", cache_dir=cache)["final"], good)  # used: the limit
    with pytest.warns(HybridoccWarning, match=r"held other bits than a fresh render \(output_final\)"):
        checked = reference("plane-small", cache_dir=cache, verify=True)
    assert np.array_equal(checked["final"], good)
    assert np.array_equal(reference("plane-small", cache_dir=cache)["final"], good)  # the cache is whole again
