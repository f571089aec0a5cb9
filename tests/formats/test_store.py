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
from hybridocc.io import read_exr
from hybridocc.formats.store import ENTRY_NAME, Store, parse_entry_reference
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
    assert err.count("\n") == 1 and "2 store entries match" in err
    assert parse_entry_reference(str(store.root)) is None and parse_entry_reference("no/such#x") is None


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
