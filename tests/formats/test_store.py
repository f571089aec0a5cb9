"""The content-addressed store of references (hybridocc.formats.store), written without Dask: the
entries here are produced in this process by the function the sweep runs on its workers."""
import hashlib
import json
import os

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.errors import InputFileError, ParameterError
from hybridocc.io import file_digest, read_exr
from hybridocc.formats.store import ENTRY_NAME, Store
from hybridocc.formats.store_location import parse_entry_reference
from hybridocc.sweep import execute_entry, parse_spec, plan
from hybridocc.testing import reference_from_store

pytest_plugins = ["pytester"]

TINY = {"width": 32, "height": 24, "lights": 2, "shadow_res": 32, "ssao_samples": 4}


def entries(**axes):
    """The planned entries of a product spec over ``axes`` (lists) with the TINY settings."""
    fixed = {k: v for k, v in TINY.items() if k not in axes}
    return plan(parse_spec({"fixed": fixed, "axes": axes})).tasks


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store holding render entries of sphere and plane at 2 and 3 lights, and one export."""
    store = Store(tmp_path_factory.mktemp("store") / "refs", create=True)
    made = list(entries(scene=["sphere", "plane"], lights=[2, 3])) + list(entries(scene=["plane"], method=["export"]))
    store.append_index([execute_entry(entry, store.root) for entry in made])
    return store


def test_the_key_is_the_sha256_of_the_canonical_inputs(store):
    (entry,) = entries(scene=["sphere"])
    text = json.dumps(entry["inputs"], sort_keys=True, separators=(",", ":"))
    assert entry["key"] == hashlib.sha256(text.encode()).hexdigest()
    assert entry["inputs"]["scene"]["geometry_sha256"] == ho.get_scene("sphere").digest()
    assert entry["inputs"]["probe"]["radiance_sha256"] == hashlib.sha256(
        np.ascontiguousarray(ho.default_probe().radiance, "<f4").tobytes()).hexdigest()
    # a performance knob changes no bit, so no key; a setting does
    (batched,) = entries(scene=["sphere"], shadow_batch_size=[1])
    (more,) = entries(scene=["sphere"], lights=[3])
    assert batched["key"] == entry["key"] != more["key"]
    # a truth at level probe does not read the light count: both points are one entry
    truths = plan(parse_spec({"fixed": {"method": "truth", "width": 8, "height": 6, "samples": 16},
                              "axes": {"lights": [2, 3]}}))
    assert len(truths.tasks) == 1 and truths.keys[0] == truths.keys[1]


def test_entries_are_valid_and_record_the_digests_of_their_buffers(store):
    records = store.records()
    assert len(records) == 5 and len(store.keys()) == 5
    for key, record in records.items():
        assert store.check(key) == ("valid", "")
        path = store.path(key)
        layers = read_exr(path / "buffers.exr")
        assert record["digests"]["final"] == hashlib.sha256(layers["final"].astype("<f4").tobytes()).hexdigest()
        assert {n: record["digests"][n] for n in layers} == {
            n: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() for n, a in layers.items()}
        assert not [n for n in os.listdir(path) if n.startswith(".")]  # no temporaries left
    entry = store.lookup(scene="sphere", lights=3)
    direct = ho.render("sphere", width=32, height=24, lights=3, shadow_resolution=32, ssao_samples=4)
    assert np.array_equal(entry["final"].view(np.uint32), direct["final"].view(np.uint32))
    assert entry.settings == direct.settings
    assert not os.listdir(store.root / "staging")


@pytest.mark.parametrize("damage, reason", [
    (lambda p: (p / "buffers.exr").write_bytes((p / "buffers.exr").read_bytes()[:-100]), "buffers.exr does not match"),
    (lambda p: (p / "final.png").unlink(), "final.png is missing"),
    (lambda p: (p / ENTRY_NAME).unlink(), f"no {ENTRY_NAME}"),
    (lambda p: (p / ENTRY_NAME).write_text("{"), "unreadable"),
    (lambda p: (p / ENTRY_NAME).write_text(
        (p / ENTRY_NAME).read_text().replace('"lights": 2', '"lights": 5')), "do not hash to the key"),
])
def test_damage_is_detected(tmp_path, damage, reason):
    store = Store(tmp_path / "s", create=True)
    (entry,) = entries(scene=["plane"])
    execute_entry(entry, store.root)
    damage(store.path(entry["key"]))
    status, why = store.check(entry["key"])
    assert status == "damaged" and reason in why
    with pytest.raises(InputFileError, match="damaged"):
        store.entry(entry["key"])


def test_a_second_write_of_a_key_keeps_the_first_and_refuses_other_bits(tmp_path):
    store = Store(tmp_path / "s", create=True)
    (entry,) = entries(scene=["plane"])
    first = execute_entry(entry, store.root)
    again = execute_entry(entry, store.root)  # e.g. a task run twice after a lost worker
    assert again["written_utc"] == first["written_utc"] and again["digests"] == first["digests"]
    meta = json.loads((store.path(entry["key"]) / ENTRY_NAME).read_text())

    def other_bits(directory):
        (directory / "x.bin").write_bytes(b"0")
        return {"digests": {"final": "0" * 64}}

    with pytest.raises(InputFileError, match="other bits"):
        store.write_entry(entry["key"], {k: meta[k] for k in ("method", "inputs", "parameters", "task")}, other_bits)
    assert store.check(entry["key"]) == ("valid", "") and not os.listdir(store.root / "staging")


def test_lookup_by_key_prefix_or_parameters(store):
    key = store.find(scene="plane", lights=2, method="render")[0]["key"]
    assert store.lookup(key[:10]).key == key == store.lookup(scene="plane", lights=2, method="render").key
    assert store.lookup(scene="plane", method="export").export.meta["format"] == "hybridocc-oracle"
    with pytest.raises(ParameterError, match="2 store entries match scene='sphere'; they differ in lights"):
        store.lookup(scene="sphere")
    with pytest.raises(ParameterError, match="no store entry matches scene='sphere', lights=7"):
        store.lookup(scene="sphere", lights=7)
    with pytest.raises(ParameterError, match="at least 8"):
        store.lookup("abc")
    with pytest.raises(InputFileError, match="not a hybridocc store"):
        Store(store.root / "entries")
    assert [r["key"] for r in store.find(shadow_res=32)] == list(store.records())  # the spec's alias


def test_the_index_is_rebuilt_from_the_entries(store, tmp_path):
    import shutil

    copy = Store(tmp_path / "copy", create=True)
    for key in store.keys():
        shutil.copytree(store.path(key), copy.path(key))
    assert copy.records() == {}
    assert copy.rebuild_index() == 5
    rebuilt = copy.records()
    assert {k: r["digests"] for k, r in rebuilt.items()} == {k: r["digests"] for k, r in store.records().items()}


def test_stale_staging_of_dead_processes_is_removed(tmp_path):
    import socket
    import subprocess
    import sys

    store = Store(tmp_path / "s", create=True)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = store.root / "staging" / f"{'a' * 64}.{socket.gethostname()}.{int(dead.stdout)}.0000"
    alive = store.staging_dir("b" * 64)
    stale.mkdir()
    assert store.clean_staging() == 1
    assert not stale.exists() and alive.exists()


def test_creators_racing_for_a_new_store_all_get_its_one_id(tmp_path):
    """Eight threads create the same new store at once (five times): every one ends with the id
    of the one marker on disk, and nothing but the store's own files is left."""
    import threading

    from hybridocc.io import read_json

    def create(root, barrier, ids):
        barrier.wait()
        ids.append(Store(root, create=True).id)

    for attempt in range(5):
        root, barrier, ids = tmp_path / f"new{attempt}", threading.Barrier(8), []
        threads = [threading.Thread(target=create, args=(root, barrier, ids)) for _ in range(8)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert ids == [read_json(root / "store.json")["id"]] * 8
        assert sorted(os.listdir(root)) == ["entries", "staging", "store.json"]


def test_compare_takes_store_entries(store, capsys):
    key = store.find(scene="sphere", lights=2)[0]["key"]
    assert main(["compare", f"{store.root}#{key[:12]}", f"{store.root}#scene=sphere,lights=2", "--layer", "all"]) == 0
    assert "PASS: 10 of 10 layers pass" in capsys.readouterr().out
    assert main(["compare", f"{store.root}#scene=sphere,lights=2", f"{store.root}#scene=sphere,lights=3"]) == 1
    assert main(["compare", f"{store.root}#scene=sphere", f"{store.root}#{key}"]) == 2
    err = capsys.readouterr().err
    assert "2 store entries match scene='sphere'; they differ in lights:" in err
    # each match is listed with a selector that names it alone, and that selector works
    listed = [line.split()[1] for line in err.splitlines() if line.startswith("  ")]
    assert sorted(listed) == sorted(f"{store.root}#scene=sphere,lights={n}" for n in (2, 3))
    for selector in listed:
        found, key_of, query = parse_entry_reference(selector)
        assert found.lookup(**query).parameters["lights"] == query["lights"]
    assert parse_entry_reference(str(store.root)) is None and parse_entry_reference("no/such#x") is None


@pytest.mark.filterwarnings("ignore::hybridocc.errors.UninformativeReferenceWarning")  # a trivial reference on purpose
def test_reference_from_store_serves_the_testing_helpers(store, tmp_path):
    ref = reference_from_store(store.root, scene="plane", method="export", artifacts_dir=tmp_path)
    assert ref.inputs["ssao_kernel"].shape == (4, 3) and ref["ao"].shape == (24, 32)
    ref.assert_matches(ref["final"].copy(), layer="final")
    rendered = reference_from_store(store, scene="sphere", lights=3)
    assert rendered.settings.lights == 3 and rendered.path.parent.name == "entries"
    with pytest.raises(AssertionError, match="does not match"):
        rendered.assert_matches(rendered["ao"] * 0.5, layer="ao")


def test_the_pytest_fixture_takes_a_store_entry(pytester, store, monkeypatch):
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")
    key = store.find(scene="plane", method="export")[0]["key"]
    pytester.makepyfile(f"""
        import pytest
        STORE = {str(store.root)!r}

        def test_by_parameters(hybridocc_reference):
            ref = hybridocc_reference(store=STORE, scene="sphere", lights=2)
            assert ref["final"].shape == (24, 32, 3) and ref.settings.lights == 2

        def test_by_key(hybridocc_reference):
            ref = hybridocc_reference(store=STORE, key={key[:16]!r})
            assert ref.inputs["ssao_kernel"].shape == (4, 3)

        def test_ambiguous(hybridocc_reference):
            hybridocc_reference(store=STORE, scene="sphere")
    """)
    result = pytester.runpytest("-p", "hybridocc.oracle.pytest_plugin", "-W", "ignore::pytest.PytestAssertRewriteWarning")
    result.assert_outcomes(passed=2, failed=1)
    result.stdout.fnmatch_lines(["*ParameterError: *2 store entries match scene='sphere'; they differ in lights*"])


# ------------------------------------------------------------------- consistency and atomicity


@pytest.mark.parametrize("edit, reason", [
    (lambda meta, p: meta["parameters"].update(lights=999), "its parameters disagree with its inputs in lights"),
    (lambda meta, p: meta["parameters"].update(scene="sphere"), "its parameters name scene 'sphere', manifest.json 'plane'"),
    (lambda meta, p: meta["files"].pop("buffers.exr"), "entry.json lists no buffers.exr"),
    (lambda meta, p: meta["digests"].update(ao="0" * 64), "manifest.json records other buffer digests than entry.json"),
    (lambda meta, p: (p / "manifest.json").write_text((p / "manifest.json").read_text().replace(
        '"lights": 2', '"lights": 7')), "manifest.json records other settings"),
])
def test_an_entry_that_contradicts_itself_is_damaged(tmp_path, edit, reason):
    """Every file's bytes as entry.json records them (the SHA-256s recomputed after the edit),
    but what the files say disagrees with the key's inputs: damaged, so no lookup returns it."""
    store = Store(tmp_path / "s", create=True)
    (entry,) = entries(scene=["plane"])
    store.append_index([execute_entry(entry, store.root)])
    path = store.path(entry["key"])
    meta = json.loads((path / ENTRY_NAME).read_text())
    edit(meta, path)
    meta["files"] = {name: file_digest(path / name) for name in meta["files"]}
    (path / ENTRY_NAME).write_text(json.dumps(meta))
    status, why = store.check(entry["key"])
    assert status == "damaged" and reason in why
    with pytest.raises(InputFileError, match="damaged"):
        store.entry(entry["key"])


def prepared_entry(tmp_path_factory):
    """A complete entry written once, to copy from: (its directory, its entry.json)."""
    store = Store(tmp_path_factory.mktemp("prepared") / "s", create=True)
    (entry,) = entries(scene=["plane"])
    execute_entry(entry, store.root)
    path = store.path(entry["key"])
    return path, json.loads((path / ENTRY_NAME).read_text())


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    return prepared_entry(tmp_path_factory)


def copying_writer(source):
    """A writer that copies an entry's files (not entry.json) into the staging directory."""
    import shutil

    def writer(directory):
        meta = json.loads((source / ENTRY_NAME).read_text())
        for name in sorted(meta["files"]):
            shutil.copy(source / name, directory / name)
        return {"digests": meta["digests"], "time_s": meta["time_s"]}

    return writer


def entry_meta(meta):
    return {k: meta[k] for k in ("method", "inputs", "parameters", "task", "worker", "hybridocc_version")}


def assert_whole_or_absent(store, key):
    """The entry is valid or not there at all -- never damaged, never half there."""
    status, why = store.check(key)
    assert status in ("valid", "missing"), why
    if status == "missing":
        assert not store.path(key).exists()
        with pytest.raises(InputFileError, match="missing"):
            store.entry(key)
    return status


@pytest.mark.parametrize("step", ["writer", "entry.json", "fsync of staging", "rename"])
@pytest.mark.parametrize("before", ["no entry", "a damaged entry"])
def test_a_failure_at_any_step_of_write_entry_leaves_no_half_entry(tmp_path, monkeypatch, prepared, step, before):
    import hybridocc.formats.store as store_module

    source, meta = prepared
    key = meta["key"]
    store = Store(tmp_path / "s", create=True)
    if before == "a damaged entry":
        store.write_entry(key, entry_meta(meta), copying_writer(source))
        (store.path(key) / "final.png").write_bytes(b"damaged")
    writer = copying_writer(source)

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device (simulated)")

    if step == "writer":
        def writer(directory):  # noqa: F811 - one file written, then a failure
            (directory / "buffers.exr").write_bytes((source / "buffers.exr").read_bytes())
            fail()
    elif step == "entry.json":
        monkeypatch.setattr(store_module, "write_json", fail)
    elif step == "fsync of staging":
        monkeypatch.setattr(store_module, "fsync_dir", fail)
    else:
        monkeypatch.setattr(store_module.os, "rename", fail)
    with pytest.raises(OSError, match="simulated"):
        store.write_entry(key, entry_meta(meta), writer)
    monkeypatch.undo()
    status, why = store.check(key)
    if before == "no entry":
        assert status == "missing", why
    else:  # the old (damaged) entry, or none: never a mixture, never valid without being written
        assert status == "missing" or (store.path(key) / "final.png").read_bytes() == b"damaged", why
    assert not os.listdir(store.root / "staging")  # the staging directory is removed on the way out
    store.write_entry(key, entry_meta(meta), copying_writer(source))  # the next attempt completes it
    assert store.check(key) == ("valid", "")


KILLED_WRITER = r"""
import json, os, shutil, signal, sys
import hybridocc.formats.store as store_module
from hybridocc.formats.store import ENTRY_NAME, Store

source, root, step = sys.argv[1:4]
meta = json.loads(open(os.path.join(source, ENTRY_NAME)).read())

def die(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGKILL)

def writer(directory):
    for number, name in enumerate(sorted(meta["files"])):
        if step == "writer" and number == 1:
            die()  # a kill while the entry's files are being written
        shutil.copy(os.path.join(source, name), os.path.join(directory, name))
    return {"digests": meta["digests"], "time_s": meta["time_s"]}

if step == "entry.json":
    store_module.write_json = die
elif step == "fsync of staging":
    store_module.fsync_dir = die
elif step == "rename":
    store_module.os.rename = die
elif step == "after the rename":
    calls = []
    real = store_module.fsync_dir
    store_module.fsync_dir = lambda d: die() if calls.append(d) or len(calls) == 2 else real(d)
store = Store(root)
store.write_entry(meta["key"], {k: meta[k] for k in ("method", "inputs", "parameters", "task", "worker",
                                                     "hybridocc_version")}, writer)
print("not killed")
"""


@pytest.mark.parametrize("step", ["writer", "entry.json", "fsync of staging", "rename", "after the rename"])
def test_a_kill_at_any_step_of_write_entry_leaves_the_entry_whole_or_absent(tmp_path, prepared, step):
    """A writer process killed with SIGKILL at each step of publishing an entry: the entry is
    then valid (killed after the rename) or absent -- lookups never see a half entry -- and the
    next sweep's clean-up removes the dead process's staging directory."""
    import signal
    import subprocess
    import sys

    source, meta = prepared
    store = Store(tmp_path / "s", create=True)
    done = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(source), str(store.root), step],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == -signal.SIGKILL, done.stdout + done.stderr
    status = assert_whole_or_absent(store, meta["key"])
    assert status == ("valid" if step == "after the rename" else "missing")
    store.clean_staging()
    assert not os.listdir(store.root / "staging")
    store.write_entry(meta["key"], entry_meta(meta), copying_writer(source))
    assert store.check(meta["key"]) == ("valid", "")


def test_append_index_starts_a_new_line_after_a_line_cut_short(tmp_path, store):
    copy = Store(tmp_path / "s", create=True)
    records = list(store.records().values())[:2]
    copy.append_index(records[:1])
    index = copy.root / "index.jsonl"
    index.write_bytes(index.read_bytes()[:-30])  # the first line, cut short without its newline
    assert copy.index_state()[2] == 1
    copy.append_index(records[1:])
    lines = index.read_text().splitlines()
    assert [json.loads(line)["key"] for line in lines] == [records[1]["key"]]  # rewritten without the cut line


def test_an_index_that_is_not_a_file_is_one_line(tmp_path, store):
    import shutil

    copy = Store(shutil.copytree(store.root, tmp_path / "s"))
    (copy.root / "index.jsonl").unlink()
    (copy.root / "index.jsonl").mkdir()
    for call in (copy.records, lambda: copy.append_index([{"key": "0" * 64}]), copy.rebuild_index,
                 lambda: copy.lookup(scene="plane", method="export")):
        with pytest.raises(InputFileError, match=r"store index .*index.jsonl: is a directory, not a file") as info:
            call()
        assert "\n" not in str(info.value)


def test_store_locations_file_urls_and_missing_backends(store, tmp_path):
    from hybridocc.errors import StoreDependencyError
    from hybridocc.formats.store_location import is_store_url, open_store

    # a file:// URL and a plain path are the same directory store
    assert not is_store_url(str(store.root)) and not is_store_url(f"file://{store.root}")
    assert is_store_url("s3://bucket/refs") and is_store_url("memory://refs")
    same = open_store(f"file://{store.root}")
    assert type(same) is type(store) and same.id == store.id and same.keys() == store.keys()
    # an object store whose fsspec backend is not installed says which extra brings it
    with pytest.raises(StoreDependencyError, match=r"hybridocc\[gcs\]"):
        open_store("gs://bucket/refs")
    with pytest.raises(ParameterError, match="nosuchprotocol"):
        open_store("nosuchprotocol://bucket/refs")
    # an object-store URL holding no store is refused, and nothing is created there
    with pytest.raises(InputFileError, match="not a hybridocc store"):
        open_store("memory://no-store-here")
    import fsspec
    assert not fsspec.filesystem("memory").exists("/no-store-here/store.json")


def test_a_missing_entry_says_how_to_produce_it(store, tmp_path):
    from hybridocc.sweep.planning import plan
    from hybridocc.sweep.spec import parse_spec
    import tomllib

    query = {"scene": "sphere", "lights": 7, "shadow_res": 64, "method": "render"}
    with pytest.raises(ParameterError, match="no store entry matches") as caught:
        store.lookup(**query)
    message = str(caught.value)
    assert f"hybridocc sweep SPEC --out {store.root}" in message
    spec_text = "\n".join(line[2:] for line in message.split("holding:\n", 1)[1].splitlines())
    (entry,) = plan(parse_spec(tomllib.loads(spec_text))).tasks  # the spec it gives is one valid point ...
    wanted = {"shadow_resolution" if n == "shadow_res" else n: v for n, v in query.items()}
    assert {n: entry["parameters"][n] for n in wanted} == wanted  # ... which is the entry asked for
