"""Stores on object storage (issue 28, docs/sweep.md): sweeps into ``s3://`` -- a real
S3-protocol server on loopback that these tests start and stop (tests/s3_server.py: moto's
server mode, reached through s3fs) -- and into ``memory://``, with the guarantees of a store
directory: an entry appears whole or not at all (its objects first, ``entry.json`` last, by an
exclusive put), a rerun resumes, damaged entries are redone, two sweeps into one store never
mix, ``--verify`` works, and a consumer reads verified bytes through the read-through cache.

A ``memory://`` store lives in one process: its sweeps run on workers that are threads of this
one; the ``s3://`` sweeps also on worker processes.  Entries are tiny (32 x 24, 2-3 lights,
64^2 maps); every entry's bits are compared with those of the worker's own function run here.
"""
import contextlib
import hashlib
import json
import logging
import os
import secrets
import subprocess
import sys
import threading

import pytest

from hybridocc import sweep
from hybridocc.cli import main
from hybridocc.errors import HybridoccError, InputFileError, ParameterError
from hybridocc.io import buffer_digest
from hybridocc.formats.store_location import open_store

from s3_server import enable_versioning, get_objects, new_bucket, object_versions, remove_bucket, s3_filesystem

pytest.importorskip("distributed", reason="sweeps need the dist extra (dask, distributed)")
pytest.importorskip("s3fs", reason="stores on s3:// need the s3 extra (fsspec, s3fs); make test installs it")

TINY = {"width": 32, "height": 24, "shadow_res": 64, "ssao_samples": 4}
#: 4 render entries
FOUR = {"fixed": TINY, "axes": {"scene": ["sphere", "plane"], "lights": [2, 3]}}
#: 6 render entries: one per kind of damage
SIX = {"fixed": TINY, "axes": {"scene": ["sphere", "plane", "fins"], "lights": [2, 3]}}
#: two sweeps that share their first two entries
SHARED = [{"scene": "plane", "lights": 2}, {"scene": "plane", "lights": 3}]
SWEEP_A = {"fixed": TINY, "entries": SHARED + [{"scene": "sphere", "lights": 2}]}
SWEEP_B = {"fixed": TINY, "entries": SHARED + [{"scene": "fins", "lights": 3}]}
BACKENDS = ["s3", "memory"]
#: the longest any one wait of these tests may take (a sweep of a few tiny entries takes seconds)
PATIENCE_S = 120


def planned(spec):
    """``{key: task}`` of a spec's entries, in spec order."""
    return {task["key"]: task for task in sweep.plan(sweep.parse_spec(spec)).tasks}


# ------------------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module", autouse=True)
def store_cache(tmp_path_factory):
    """The read-through cache of every store opened without ``cache_dir`` (sweeps, the CLI,
    worker processes started from here): a folder of this module, not ``~/.cache``."""
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("store-cache")
        patch.setenv("HYBRIDOCC_STORE_CACHE", os.fspath(folder))
        yield folder


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """``{key: buffer digests}`` of every entry these tests write, produced in this process by
    the function the sweep runs on its workers (:func:`hybridocc.sweep.produce`)."""
    tasks = {}
    for spec in (SIX, SWEEP_A, SWEEP_B):
        tasks.update(planned(spec))
    return {key: sweep.produce(task, tmp_path_factory.mktemp("reference")) for key, task in tasks.items()}


@pytest.fixture(scope="module")
def thread_client():
    """A Dask cluster of two worker threads in this process (they see its ``memory://``)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def process_client(s3_server):  # noqa: F811 - the fixture of s3_server.py
    """A Dask LocalCluster of two worker processes, started after the S3 environment is set
    (a process inherits it when it starts)."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.wait_for_workers(2, timeout=PATIENCE_S)
        yield client


@pytest.fixture
def memory_store_url():
    """``"memory://<fresh name>/store"``, removed afterwards."""
    import fsspec

    name = f"hybridocc-test-{secrets.token_hex(6)}"
    yield f"memory://{name}/store"
    try:
        fsspec.filesystem("memory").rm(f"/{name}", recursive=True)
    except FileNotFoundError:
        pass


@pytest.fixture(params=BACKENDS)
def store_url(request):
    """A fresh, empty store location on each backend."""
    return request.getfixturevalue(f"{request.param}_store_url")


@pytest.fixture(scope="module", params=BACKENDS)
def pristine(request, thread_client):
    """A store of the SIX entries on each backend, swept once; tests take copies of it."""
    if request.param == "s3":
        request.getfixturevalue("s3_server")
        bucket = new_bucket()
        url = f"s3://{bucket}/pristine/store"
    else:
        bucket = None
        url = f"memory://hybridocc-pristine-{secrets.token_hex(6)}/store"
    summary = sweep.run_sweep(SIX, url, client=thread_client, numba_threads=1)
    assert summary.ok and len(summary.rendered) == 6, summary.format()
    yield url
    if bucket is not None:
        remove_bucket(bucket)
    else:
        filesystem(url)[0].rm(filesystem(url)[1].rsplit("/", 1)[0], recursive=True)


# ------------------------------------------------------------------------------------------ helpers


def filesystem(url):
    """``(fs, path)`` of a store URL, with no listing cache (what the test sees is the store now)."""
    import fsspec

    if url.startswith("s3://"):
        return s3_filesystem(), url[len("s3://"):]
    fs, path = fsspec.url_to_fs(url)
    return fs, path.rstrip("/")


def contents(url):
    """``{path relative to the store: bytes}`` of every object of the store at ``url``."""
    fs, root = filesystem(url)
    names = fs.find(root)
    if url.startswith("s3://"):
        data = dict(zip(names, get_objects(names)))
    else:
        data = fs.cat(names) if names else {}
    return {name[len(root) + 1:]: blob for name, blob in data.items()}


def copy_store(url, pid):
    """A copy of the store at ``url`` beside it, as if a process ``pid`` of this host (one that
    has exited) had written it: every entry's files are moved under a token of that process
    (``host.pid.random``, the host as the store's own tokens spell it), which its entry.json
    names.  Returns the copy's URL and the token."""
    fs, root = filesystem(url)
    protocol, _, _ = url.partition("://")
    target = f"{root.rsplit('/', 2)[0]}/copy-{secrets.token_hex(4)}/store"
    objects = contents(url)
    (host,) = {json.loads(blob)["objects"].rsplit(".", 2)[0] for name, blob in objects.items()
               if name.endswith("/entry.json")}
    writer = f"{host}.{pid}.{secrets.token_hex(4)}"
    copied = {}
    for name, blob in objects.items():
        parts = name.split("/")
        if parts[0] == "entries" and len(parts) == 4:
            parts[2] = writer
        elif parts[0] == "entries" and parts[2:] == ["entry.json"]:
            blob = json.dumps(dict(json.loads(blob), objects=writer), sort_keys=True, indent=2).encode()
        copied[f"{target}/{'/'.join(parts)}"] = blob
    fs.pipe(copied)
    return (f"{protocol}://{target.lstrip('/')}" if protocol == "s3" else f"{protocol}://{target}"), writer


def sha256(data):
    return hashlib.sha256(data).hexdigest()


def entry_json(objects, key):
    return json.loads(objects[f"entries/{key}/entry.json"])


def objects_of(objects, key):
    """The file names of ``key``'s entry (from its entry.json in ``objects``)."""
    return sorted(entry_json(objects, key)["files"])


def assert_whole(url, keys):
    """The store at ``url`` holds exactly the entries ``keys``, each whole: its ``entry.json``
    names one objects folder holding exactly the files it lists, each with the SHA-256 it
    records, and no other object under its key; the index shards hold a line of each; and the
    store holds nothing else (no objects of unpublished writes, no leftover of a loser)."""
    objects = contents(url)
    expected = {"store.json"} | {name for name in objects if name.startswith("index/") and name.endswith(".jsonl")}
    for key in keys:
        assert f"entries/{key}/entry.json" in objects, f"{key[:16]} has no entry.json"
        meta = entry_json(objects, key)
        assert meta["key"] == key
        under = {name for name in objects if name.startswith(f"entries/{key}/")}
        files = {f"entries/{key}/{meta['objects']}/{name}": digest for name, digest in meta["files"].items()}
        assert under == {f"entries/{key}/entry.json"} | set(files), (key[:16], sorted(under - set(files)))
        for name, digest in files.items():
            assert sha256(objects[name]) == digest, name
        expected |= under
    assert set(objects) == expected, sorted(set(objects) - expected)
    indexed = {json.loads(line)["key"] for name in expected if name.startswith("index/")
               for line in objects[name].decode("utf-8").splitlines() if line.strip()}
    assert indexed == set(keys)


def stored_digests(url, **options):
    store = open_store(url, **options)
    return {key: store.entry(key).digests for key in store.keys()}


@pytest.fixture(scope="module")
def dead_pid():
    """The id of a process of this host that has exited (a sweep long over)."""
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True, timeout=60)
    return int(done.stdout)


# ------------------------------------------------------------------------------------------ sweeps


def test_a_sweep_into_an_object_store_then_a_rerun_renders_and_writes_nothing(store_url, request, reference):
    """On s3:// the sweep runs on a LocalCluster of two worker processes; the rerun finds every
    entry valid, renders none and does not write one object."""
    s3 = store_url.startswith("s3://")
    client = request.getfixturevalue("process_client" if s3 else "thread_client")
    keys = planned(FOUR)
    first = sweep.run_sweep(FOUR, store_url, client=client, numba_threads=1)
    assert first.ok and sorted(first.rendered) == sorted(keys) and not first.skipped, first.format()
    assert_whole(store_url, keys)
    assert stored_digests(store_url) == {key: reference[key] for key in keys}
    if s3:  # rendered and uploaded by the worker processes, not here
        store = open_store(store_url)
        writers = {store.read_meta(key)["worker"] for key in keys}
        assert all(f"pid {os.getpid()})" not in writer for writer in writers), writers
    before = contents(store_url)
    again = sweep.run_sweep(FOUR, store_url, client=client, numba_threads=1)
    assert again.ok and sorted(again.skipped) == sorted(keys) and not again.rendered and not again.redone
    assert contents(store_url) == before


#: run on each worker by ``client.run(exec, KILLER, {...})``: the worker kills itself (SIGKILL)
#: just before its ``before``-th upload of an object of the entry ``target`` -- after it has
#: uploaded some of the entry's objects -- once in the whole cluster (the first to create ``flag``)
KILLER = r"""
import os, signal
import s3fs

real = getattr(s3fs.S3FileSystem, "_test_real_call_s3", s3fs.S3FileSystem._call_s3)
s3fs.S3FileSystem._test_real_call_s3 = real
uploads = []

async def _call_s3(self, method, *args, **kwargs):
    if method == "put_object" and f"entries/{target}/" in kwargs.get("Key", ""):
        uploads.append(kwargs["Key"])
        if len(uploads) == before:
            try:
                os.close(os.open(flag, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass
            else:
                os.kill(os.getpid(), signal.SIGKILL)
    return await real(self, method, *args, **kwargs)

s3fs.S3FileSystem._call_s3 = _call_s3
"""
DISARM = r"""
import s3fs
if hasattr(s3fs.S3FileSystem, "_test_real_call_s3"):
    s3fs.S3FileSystem._call_s3 = s3fs.S3FileSystem._test_real_call_s3
"""


def test_a_worker_killed_mid_entry_leaves_no_entry_and_the_rerun_redoes_it(s3_store_url, process_client, reference,
                                                                          tmp_path):
    """A worker process dies (SIGKILL) after uploading two of an entry's three files: the entry
    is absent -- not listed, not valid, not damaged, lookups refuse it -- though its objects lie
    in the bucket; the rerun renders it (and whatever else the dead worker held) and removes
    the dead writer's objects."""
    keys = planned(FOUR)
    target = list(keys)[1]
    flag = os.fspath(tmp_path / "killed")
    scheduler = process_client.cluster.scheduler
    allowed = scheduler.allowed_failures
    scheduler.allowed_failures = 0  # a task whose worker dies fails at once (no rescheduling by Dask)
    try:
        process_client.run(exec, KILLER, {"target": target, "before": 3, "flag": flag})
        cut = sweep.run_sweep(FOUR, s3_store_url, client=process_client, numba_threads=1, retries=0)
    finally:
        scheduler.allowed_failures = allowed
        process_client.run(exec, DISARM, {})
    failed = {key for key, _, _, _ in cut.failures}
    assert os.path.exists(flag) and target in failed and target not in cut.rendered, cut.format()
    assert sorted(failed | set(cut.rendered)) == sorted(keys)
    store = open_store(s3_store_url)
    assert sorted(store.keys()) == sorted(cut.rendered)
    for key in failed:
        assert store.check(key)[0] == "missing", store.check(key)
        with pytest.raises(HybridoccError):
            store.entry(key)
    left = sorted(name for name in contents(s3_store_url) if name.startswith(f"entries/{target}/"))
    assert len(left) == 2 and all(name.count("/") == 3 for name in left), left  # two files of one writer
    assert target not in store.records() and not store.find(**keys[target]["parameters"])
    process_client.wait_for_workers(2, timeout=PATIENCE_S)  # the nanny restarted the dead one
    rerun = sweep.run_sweep(FOUR, s3_store_url, client=process_client, numba_threads=1)
    assert rerun.ok and sorted(rerun.rendered) == sorted(failed) and not rerun.redone, rerun.format()
    assert sorted(rerun.skipped) == sorted(set(keys) - failed)
    assert_whole(s3_store_url, keys)  # the dead writer's objects are gone
    assert stored_digests(s3_store_url) == {key: reference[key] for key in keys}


def test_two_concurrent_sweeps_into_one_store_never_mix(store_url, reference, monkeypatch):
    """Two sweeps, each on its own cluster (of threads: they see this test's patch), start
    together on a new store and share two entries; both render the first shared entry before
    either publishes it (they wait for each other), so both race to publish it: one entry.json
    wins, the other's objects go, each key is one whole entry, the index holds every entry,
    and (s3, a versioned bucket) every entry.json and the store.json were written once."""
    s3 = store_url.startswith("s3://")
    if s3:
        enable_versioning(store_url[len("s3://"):].split("/")[0])
    keys_a, keys_b = planned(SWEEP_A), planned(SWEEP_B)
    raced = list(keys_a)[0]
    met = threading.Barrier(2, timeout=PATIENCE_S / 4)  # broken well before the join if one never comes
    original = sweep.entry.produce

    def meeting(entry, directory):  # the worker threads of in-process clusters see this patch
        digests = original(entry, directory)
        if entry["key"] == raced:
            met.wait()  # both have rendered it; neither has published it
        return digests

    monkeypatch.setattr(sweep.entry, "produce", meeting)
    start, outcome = threading.Barrier(2, timeout=PATIENCE_S), {}

    def run(name, spec, client):
        try:
            start.wait()
            outcome[name] = sweep.run_sweep(spec, store_url, client=client, numba_threads=1)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            outcome[name] = exc

    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:  # the clusters start here, one after the other (two starting
        clients = []                       # in two threads at once can race in distributed's imports)
        for _ in range(2):
            cluster = stack.enter_context(LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                                       dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR))
            clients.append(stack.enter_context(Client(cluster)))
        threads = [threading.Thread(target=run, args=(name, spec, client), daemon=True)
                   for name, spec, client in (("a", SWEEP_A, clients[0]), ("b", SWEEP_B, clients[1]))]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(PATIENCE_S)
    assert not any(thread.is_alive() for thread in threads), outcome
    a, b = outcome["a"], outcome["b"]
    assert isinstance(a, sweep.SweepSummary) and isinstance(b, sweep.SweepSummary), outcome
    assert a.ok and b.ok, (a.format(), b.format())
    assert raced in a.rendered and raced in b.rendered  # the race did happen
    keys = {**keys_a, **keys_b}
    assert_whole(store_url, keys)
    assert stored_digests(store_url) == {key: reference[key] for key in keys}
    records, stale, unparsed = open_store(store_url).index_state()
    assert sorted(records) == sorted(keys) and not stale and not unparsed
    if s3:
        prefix = store_url[len("s3://"):].split("/", 1)[1]
        versions = object_versions(store_url[len("s3://"):].split("/")[0], prefix)
        published = {name: count for name, count in versions.items()
                     if name.endswith("/entry.json") or name.endswith("/store.json")}
        assert published == {f"{prefix}/store.json": 1, **{f"{prefix}/entries/{k}/entry.json": 1 for k in keys}}


class CountingWrites(dict):
    """memory://'s object table, counting the writes of each path (a memory file system keeps
    no versions)."""

    def __init__(self, data):
        super().__init__(data)
        self.writes = {}

    def __setitem__(self, path, value):
        self.writes[path] = self.writes.get(path, 0) + 1
        super().__setitem__(path, value)


def test_creators_racing_for_a_new_store_all_get_the_id_of_its_one_marker(store_url, monkeypatch):
    """Eight threads create the same new store at once: each gets the id of the one store.json,
    written once (s3: a versioned bucket keeps every write; memory://: its object table counts
    them, over ten new stores, the threads switching every microsecond -- as processes on a
    bucket interleave -- not every few ms, longer than a check and a put take)."""
    s3 = store_url.startswith("s3://")
    if s3:
        bucket, prefix = store_url[len("s3://"):].split("/", 1)
        enable_versioning(bucket)
    else:
        from fsspec.implementations.memory import MemoryFileSystem

        table = CountingWrites(MemoryFileSystem.store)
        monkeypatch.setattr(MemoryFileSystem, "store", table)
    switch = sys.getswitchinterval()
    try:
        for attempt in range(1 if s3 else 10):
            url = store_url if s3 else f"{store_url}/{attempt}"
            barrier, ids = threading.Barrier(8, timeout=PATIENCE_S), []

            def create():
                barrier.wait()
                ids.append(open_store(url, create=True).id)

            threads = [threading.Thread(target=create, daemon=True) for _ in range(8)]
            sys.setswitchinterval(switch if s3 else 1e-6)
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join(PATIENCE_S)
            sys.setswitchinterval(switch)
            marker = json.loads(contents(url)["store.json"])
            assert ids == [marker["id"]] * 8, attempt
            if not s3:
                path = filesystem(url)[1] + "/store.json"
                assert table.writes.get(path) == 1, (attempt, table.writes.get(path))
    finally:
        sys.setswitchinterval(switch)
    if s3:
        assert object_versions(bucket, prefix) == {f"{prefix}/store.json": 1}


# ------------------------------------------------------------------------------------------ damage


def flip_a_byte(data):
    middle = len(data) // 2
    return data[:middle] + bytes([data[middle] ^ 0x01]) + data[middle + 1:]


def damage(fs, root, objects, keys):
    """Damage one entry of ``keys`` (the SIX, in order) per kind; returns ``{key: the reason
    the store must give}``.  Each kind is what a tool, a person or a failing disk could do to
    the objects of a bucket."""
    k = list(keys)
    metas = {key: entry_json(objects, key) for key in k}
    files = {key: f"{root}/entries/{key}/{metas[key]['objects']}" for key in k}
    reasons = {}
    # a buffer's bytes: one bit, the size unchanged (the cache of this host holds the good copy)
    path = f"{files[k[0]]}/buffers.exr"
    fs.pipe_file(path, flip_a_byte(fs.cat_file(path)))
    reasons[k[0]] = "buffers.exr does not match its recorded SHA-256"
    # a file gone
    fs.rm_file(f"{files[k[1]]}/final.png")
    reasons[k[1]] = "final.png is missing"
    # entry.json cut short
    meta_path = f"{root}/entries/{k[2]}/entry.json"
    fs.pipe_file(meta_path, fs.cat_file(meta_path)[:100])
    reasons[k[2]] = "unreadable entry.json"
    # entry.json claims other parameters (a lookup of lights=999 would select it)
    meta = dict(metas[k[3]], parameters=dict(metas[k[3]]["parameters"], lights=999))
    fs.pipe_file(f"{root}/entries/{k[3]}/entry.json", json.dumps(meta).encode())
    reasons[k[3]] = "its parameters disagree with its inputs in lights"
    # manifest.json edited and its SHA-256 recorded again: the files agree, what they say does not
    manifest = json.loads(fs.cat_file(f"{files[k[4]]}/manifest.json"))
    first = sorted(manifest["buffers"])[0]
    manifest["buffers"][first]["sha256"] = "0" * 64
    edited = json.dumps(manifest).encode()
    fs.pipe_file(f"{files[k[4]]}/manifest.json", edited)
    meta = dict(metas[k[4]], files=dict(metas[k[4]]["files"], **{"manifest.json": sha256(edited)}))
    fs.pipe_file(f"{root}/entries/{k[4]}/entry.json", json.dumps(meta).encode())
    reasons[k[4]] = "manifest.json records other buffer digests than entry.json"
    # a foreign entry.json: another entry's, put under this key
    fs.pipe_file(f"{root}/entries/{k[5]}/entry.json", objects[f"entries/{k[0]}/entry.json"])
    reasons[k[5]] = "entry.json is not this entry's"
    return reasons


def test_damaged_objects_are_found_and_the_next_sweep_redoes_them(pristine, dead_pid, thread_client, reference):
    """Six kinds of damage, one per entry, each found for the reason it is, the entry refused
    to readers, and the next sweep renders exactly those entries again, bit for bit; the
    damaged objects do not survive it."""
    url, _ = copy_store(pristine, dead_pid)
    keys = planned(SIX)
    store = open_store(url)
    assert all(store.check(key) == ("valid", "") for key in keys)  # the cache of this host now holds every file
    fs, root = filesystem(url)
    reasons = damage(fs, root, contents(url), keys)
    store = open_store(url)
    for key, reason in reasons.items():
        status, why = store.check(key)
        assert status == "damaged" and reason in why, (key[:16], status, why, reason)
        with pytest.raises(InputFileError, match="damaged"):
            store.entry(key)
    summary = sweep.run_sweep(SIX, url, client=thread_client, numba_threads=1)
    assert summary.ok and sorted(summary.redone) == sorted(reasons) == sorted(summary.rendered), summary.format()
    assert_whole(url, keys)
    assert stored_digests(url) == {key: reference[key] for key in keys}


def test_objects_of_a_dead_writer_are_no_entry_and_the_sweep_removes_them(pristine, dead_pid, thread_client,
                                                                          reference):
    """Objects without an entry.json are an unpublished write, not an entry: an entry whose
    entry.json is gone is missing, and a dead writer's objects beside a valid entry change
    nothing.  The sweep renders the missing entry and removes the objects of dead writers of
    this host -- not those of a live process (it may be about to publish them)."""
    url, writer = copy_store(pristine, dead_pid)
    keys = planned(SIX)
    fs, root = filesystem(url)
    objects = contents(url)
    gone, beside, busy = list(keys)[:3]
    fs.rm_file(f"{root}/entries/{gone}/entry.json")
    host = writer.rsplit(".", 2)[0]
    other_dead, live = f"{host}.{dead_pid}.0badf00d", f"{host}.{os.getppid()}.0badf00d"  # pytest's parent lives on
    orphans = {f"entries/{key}/{token}/{name}": objects[f"entries/{key}/{writer}/{name}"]
               for key, token in ((beside, other_dead), (busy, live)) for name in objects_of(objects, key)}
    fs.pipe({f"{root}/{name}": blob for name, blob in orphans.items()})
    store = open_store(url)
    assert gone not in store.keys() and store.check(gone)[0] == "missing"
    assert store.check(beside) == ("valid", "") and store.check(busy) == ("valid", "")
    with pytest.raises(HybridoccError):
        store.entry(gone)
    summary = sweep.run_sweep(SIX, url, client=thread_client, numba_threads=1)
    assert summary.ok and summary.rendered == [gone] and not summary.redone, summary.format()
    after = contents(url)
    assert all(after.get(name) == blob for name, blob in orphans.items() if f"/{live}/" in name)  # left alone
    fs.rm([f"{root}/{name}" for name in orphans if f"/{live}/" in name])
    assert_whole(url, keys)  # the dead writers' objects are gone
    assert stored_digests(url) == {key: reference[key] for key in keys}


def test_foreign_objects_are_never_part_of_an_entry(pristine, dead_pid, tmp_path):
    """Objects no entry.json lists -- one in an entry's objects folder, a folder that is not a
    key, a loose object under a key -- are not entries, not read as an entry's files, and not
    brought into a reader's cache."""
    url, _ = copy_store(pristine, dead_pid)
    keys = planned(SIX)
    fs, root = filesystem(url)
    objects = contents(url)
    key = list(keys)[0]
    token = entry_json(objects, key)["objects"]
    fs.pipe({f"{root}/entries/{key}/{token}/extra.exr": b"not of this entry",
             f"{root}/entries/{key}/notes.txt": b"a loose object",
             f"{root}/entries/not-a-key/entry.json": objects[f"entries/{key}/entry.json"],
             f"{root}/entries/{'0' * 64}/x/buffers.exr": b"half a write"})
    store = open_store(url, cache_dir=tmp_path)
    assert store.keys() == sorted(keys)
    entry = store.entry(key)
    assert sorted(name for name in os.listdir(entry.path) if not name.startswith(".")) == objects_of(objects, key)
    assert entry.digests == entry_json(objects, key)["digests"]
    assert store.check("0" * 64)[0] == "missing"


# ------------------------------------------------------------------------------------------ --verify, the CLI


def test_hybridocc_sweep_and_verify_at_a_url(store_url, tmp_path, capsys):
    """``hybridocc sweep SPEC --out URL`` and ``hybridocc sweep --verify URL``: all match; then
    a buffer's digest edited in manifest.json and entry.json (the files' SHA-256 recorded
    again: the entry stays valid) is a MISMATCH of the stored file and the fresh render, a
    file deleted is damaged, an index line edited and a shard that does not parse are noted;
    exit 1.  One more sweep repairs the index (its lines sort after the future-dated shard)."""
    spec = tmp_path / "spec.toml"
    spec.write_text('[fixed]\nwidth = 32\nheight = 24\nshadow_res = 64\nssao_samples = 4\n'
                    '[axes]\nscene = ["sphere", "plane"]\nlights = [2, 3]\n')
    threads = ["--threads", "--workers", "2", "--numba-threads", "1", "--quiet"]
    assert main(["sweep", str(spec), "--out", store_url, *threads]) == 0
    assert main(["sweep", "--verify", store_url, *threads]) == 0
    assert "4 of 4 entries match bit for bit" in capsys.readouterr().out
    store = open_store(store_url)
    tampered, damaged, edited = store.keys()[:3]
    fs, root = filesystem(store_url)
    objects = contents(store_url)
    meta = entry_json(objects, tampered)
    old = meta["digests"]["triangle_id"]
    manifest_path = f"{root}/entries/{tampered}/{meta['objects']}/manifest.json"
    manifest = fs.cat_file(manifest_path).replace(old.encode(), b"0" * 64)
    fs.pipe_file(manifest_path, manifest)
    meta = json.loads(json.dumps(meta).replace(old, "0" * 64))
    meta["files"]["manifest.json"] = sha256(manifest)
    fs.pipe_file(f"{root}/entries/{tampered}/entry.json", json.dumps(meta).encode())
    assert open_store(store_url).check(tampered) == ("valid", "")
    fs.rm_file(f"{root}/entries/{damaged}/{entry_json(objects, damaged)['objects']}/final.png")
    (shard,) = [name for name in objects if name.startswith("index/") and edited.encode() in objects[name]]
    lines = [json.loads(line) for line in objects[shard].decode().splitlines()]
    for line in lines:
        if line["key"] == edited:
            line["parameters"]["lights"] = 999
    fs.pipe_file(f"{root}/{shard}", "".join(json.dumps(line) + "\n" for line in lines).encode())
    # a shard that does not parse, named as if written in 2999 (by a writer whose clock runs ahead):
    # the lines appended after it must still win
    fs.pipe_file(f"{root}/index/29991231T235959000000Z-foreign.jsonl", b'{"key": "not a key"\n')
    assert main(["sweep", "--verify", store_url, *threads]) == 1
    out = capsys.readouterr().out
    assert f"{tampered[:16]} render  MISMATCH" in out
    assert "1 of 10 buffers differ (triangle_id: stored file and fresh render)" in out
    assert f"{damaged[:16]} ?       damaged" in out and "final.png is missing" in out
    assert f"the line of {edited[:16]} disagrees with its entry.json" in out
    assert "1 line(s) do not parse" in out
    assert "2 of 4 entries match bit for bit" in out
    with pytest.raises(ParameterError, match="no store entry matches"):
        open_store(store_url).lookup(lights=999)
    assert main(["sweep", str(spec), "--out", store_url, *threads]) == 0  # renders the damaged entry again
    records, stale, unparsed = open_store(store_url).index_state()
    assert not stale and not unparsed and sorted(records) == store.keys(), sorted(stale)


# ------------------------------------------------------------------------------------------ consumers


def test_a_consumer_reads_verified_bytes_through_the_cache(pristine, dead_pid, tmp_path, reference, monkeypatch):
    """``open_store(URL, cache_dir=...).lookup(...)``: the entry's files land in the cache with
    the SHA-256 entry.json records and hold the reference's buffers; a cached file changed
    afterwards is fetched again; a store object damaged behind a cache that was emptied is
    refused -- and nothing renders."""
    def no_render(*args, **kwargs):
        raise AssertionError("a consumer of a store rendered")

    monkeypatch.setattr(sweep.entry, "produce", no_render)
    url, _ = copy_store(pristine, dead_pid)
    keys = planned(SIX)
    store = open_store(url, cache_dir=tmp_path / "cache")
    entry = store.lookup(scene="sphere", lights=2)
    key = entry.key
    assert keys[key]["parameters"]["scene"] == "sphere" and entry.path.is_relative_to(tmp_path / "cache")
    objects = contents(url)
    meta = entry_json(objects, key)
    for name, digest in meta["files"].items():
        assert sha256((entry.path / name).read_bytes()) == digest, name
    assert {name: buffer_digest(layer) for name, layer in entry.outputs.items()} == reference[key]
    cached = entry.path / "buffers.exr"
    cached.write_bytes(flip_a_byte(cached.read_bytes()))  # same size; the object in the store is intact
    again = open_store(url, cache_dir=tmp_path / "cache").lookup(scene="sphere", lights=2)
    assert sha256((again.path / "buffers.exr").read_bytes()) == meta["files"]["buffers.exr"]
    assert {name: buffer_digest(layer) for name, layer in again.outputs.items()} == reference[key]
    fs, root = filesystem(url)
    path = f"{root}/entries/{key}/{meta['objects']}/buffers.exr"
    fs.pipe_file(path, flip_a_byte(fs.cat_file(path)))
    with pytest.raises(InputFileError, match="damaged"):
        open_store(url, cache_dir=tmp_path / "empty").lookup(scene="sphere", lights=2)
