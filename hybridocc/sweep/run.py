"""Running a sweep: plan the spec, skip what the store holds valid, produce the rest on the
cluster (a failing entry retried once), and summarise.

Nothing is created before the checks that can refuse a sweep have passed: the spec is planned,
the cluster reached and every entry checked against the workers' memory first; only then is a
new store created (and removed again if that, or the workers' view of it, fails).
"""
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from .._validate import check_int
from ..errors import HybridoccError, InputFileError
from ..formats.object_store import ObjectStore, store_exists
from ..formats.store import MARKER_NAME, Store, index_record
from ..formats.store_location import is_store_url, open_store as open_location
from .cluster import Cluster, entry_bar, import_distributed
from .entry import execute_entry
from .planning import describe_point, order_largest_first, plan
from .spec import MAX_ENTRIES, Spec, check_entry_count, load_spec, parse_spec


#: the share of a worker's available memory an entry may plan to use (the rule of hybridocc.render)
MEMORY_SHARE = 0.8


@dataclass
class SweepSummary:
    """What a sweep did: ``points`` asked for, ``entries`` (unique keys), ``skipped`` (present
    and valid), ``rendered`` (keys written now), ``redone`` (of those, damaged before),
    ``retried`` (keys that needed a second attempt), ``failures`` ((key, parameters, error,
    attempts)), ``wall_s``, ``cluster`` (a description) and ``keys`` (of every point)."""

    points: int
    entries: int
    skipped: list = field(default_factory=list)
    rendered: list = field(default_factory=list)
    redone: list = field(default_factory=list)
    retried: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    wall_s: float = 0.0
    cluster: str = ""
    keys: tuple = ()

    @property
    def ok(self):
        return not self.failures

    def format(self):
        lines = [f"{self.points} points, {self.entries} entries: {len(self.skipped)} present and valid, "
                 f"{len(self.rendered)} rendered ({len(self.redone)} of them damaged before, "
                 f"{len(self.retried)} on a second attempt), {len(self.failures)} failed; {self.wall_s:.1f} s"
                 + (f" on {self.cluster}" if self.cluster else "")]
        for key, parameters, error, attempts in self.failures:
            tries = f"after {attempts} attempt{'s' if attempts > 1 else ''}" if attempts else "not sent to a worker"
            lines.append(f"FAILED {key[:16]} ({describe_point(parameters)}) {tries}: {error}")
        return "\n".join(lines)


def gib(size):
    """``size`` bytes as GiB with one decimal, or as MiB below 1 GiB (never "0.0 GiB")."""
    return f"{size / 2**30:.1f} GiB" if size >= 2**30 else f"{max(1, round(size / 2**20))} MiB"


#: what to lower, by method, when an entry cannot fit (the advice of render, truth and export)
_LOWER = {"render": "lower the image size, shadow resolution or shadow batch size",
          "export": "lower the image size or shadow resolution, or export fewer shadow maps",
          "truth": "lower the image size or ray_batch"}


def too_large(entry, need, memory, free_disk):
    """Why ``entry`` (needing ``need`` = (memory, disk) bytes) cannot run on a worker with
    ``memory`` bytes available and a store with ``free_disk`` bytes free: one line, or None."""
    method = entry["task"]["method"]
    if need[0] > MEMORY_SHARE * memory:
        return (f"ResourceError: this {method} needs about {gib(need[0])} of memory but the workers have at most "
                f"{gib(memory)} available; {_LOWER[method]}")
    if need[1] > free_disk:
        return (f"ResourceError: this export writes about {gib(need[1])} of shadow maps but the store has only "
                f"{gib(free_disk)} free; export fewer maps or lower the shadow resolution")
    return None


def open_store(store):
    """The existing store at ``store`` (a Store, a path or an object-store URL), or None where
    none is yet."""
    if isinstance(store, Store):
        return store
    if is_store_url(store):
        return ObjectStore(store) if store_exists(store) else None
    if not Path(os.fspath(store), MARKER_NAME).is_file():
        return None
    return Store(store)


def create_store(root):
    """Create the store ``root``; on failure (a full disk, a read-only folder) remove what this
    call created and raise InputFileError.  Returns ``(store, remove)``: ``remove()`` deletes
    what the creation added (the folders it made, or the names it added to an existing folder)."""
    if is_store_url(root):  # an object store: nothing to create but its marker
        store = open_location(root, create=True)

        def forget():  # only the marker this call put, and only while the store holds nothing else
            if store.created and store.entry_count() == 0:
                store.remove_marker()

        return store, forget
    root = Path(os.fspath(root)).absolute()
    top = None  # the outermost folder this call creates, if root is missing
    for folder in (root, *root.parents):
        if os.path.lexists(folder):
            break
        top = folder
    present = set(os.listdir(root)) if top is None and root.is_dir() else None

    def remove():
        if top is not None:
            shutil.rmtree(top, ignore_errors=True)
        elif present is not None:
            for name in set(os.listdir(root)) - present:
                path = root / name
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path, ignore_errors=True)
                else:
                    path.unlink(missing_ok=True)

    try:
        return Store(root, create=True), remove
    except (HybridoccError, OSError) as exc:
        remove()
        if isinstance(exc, HybridoccError):
            raise
        raise InputFileError(f"{root}: cannot create the store ({exc.strerror or exc})") from None


def free_space(root):
    """Free bytes on the file system of ``root`` (or of its nearest existing parent); an object
    store has no such limit (infinity)."""
    if is_store_url(os.fspath(root)):
        return float("inf")
    folder = Path(os.fspath(root)).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return shutil.disk_usage(folder).free


def run_sweep(spec, store, *, scheduler=None, client=None, workers=None, processes=None, numba_threads=None,
              retries=1, progress=False, max_entries=MAX_ENTRIES):
    """Render every entry of ``spec`` that ``store`` lacks or holds damaged.

    Parameters
    ----------
    spec : Spec, dict (parsed TOML) or path of a TOML file
    store : Store or path (created if missing)
    scheduler : str, optional
        Address of an existing dask.distributed scheduler (``tcp://host:8786``); its workers must
        see the store under the same path.  Default: a LocalCluster sized to the machine.
    client : distributed.Client, optional; used instead of a new cluster (not closed).
    workers : int, optional; the local cluster's worker processes (or threads).
    processes : bool, optional; local cluster of processes (default :data:`DEFAULT_PROCESSES`)
        or of threads in this process.
    numba_threads : int, optional; Numba threads per entry (local cluster default 1).
    retries : int; times a failing entry is tried again (default 1; an entry refused -- a
        HybridoccError -- is not tried again).
    progress : bool; a tqdm bar over entries on stderr.
    max_entries : int or None; the most points the spec may ask for (default
        :data:`~hybridocc.sweep.spec.MAX_ENTRIES`; None: no limit), refused before planning.

    Returns
    -------
    SweepSummary
        Failures are reported there; they do not stop the other entries.  An entry that would
        need more memory than the workers have (the rule of :func:`hybridocc.render`) is not
        sent to a worker: it is a failure with 0 attempts.
    """
    started = time.perf_counter()
    origin = None if isinstance(spec, (Spec, dict)) else os.fspath(spec)
    if not isinstance(spec, Spec):
        spec = parse_spec(spec, max_entries=max_entries) if isinstance(spec, dict) else load_spec(
            spec, max_entries=max_entries)
    else:
        check_entry_count(len(spec.points), max_entries)
    retries = check_int("retries", retries, 0)
    cluster = Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    import_distributed()
    try:
        planned = plan(spec)
    except HybridoccError as exc:
        raise type(exc)(f"{origin}: {exc}" if origin else str(exc)) from None
    needs = dict(zip((entry["key"] for entry in planned.tasks), planned.needs))
    costs = dict(zip((entry["key"] for entry in planned.tasks), planned.costs))
    existing = open_store(store)
    summary = SweepSummary(len(spec.points), len(planned.tasks), keys=planned.keys)
    todo = list(planned.tasks)
    if existing is not None:
        todo = triage(existing, planned.tasks, summary)
    if todo:
        with cluster:  # reached (or started) before anything is created
            summary.cluster = cluster.description
            memory, free_disk = cluster.worker_memory(), free_space(existing.root if existing else store)
            refused = {e["key"]: too_large(e, needs.get(e["key"], (0, 0)), memory, free_disk) for e in todo}
            remove = None
            if existing is None:
                existing, remove = create_store(store)
            try:
                cluster.check_store(existing)
            except HybridoccError:
                if remove is not None:
                    remove()  # a new store the workers cannot see: leave nothing behind
                raise
            # an entry that cannot fit is a failure without a try: the render would refuse it on the worker
            summary.failures = [(e["key"], e["parameters"], refused[e["key"]], 0) for e in todo if refused[e["key"]]]
            # largest first: the last entries to finish are small ones, so the workers end together
            sent = order_largest_first([e for e in todo if not refused[e["key"]]], costs)
            produce_entries(cluster, existing, sent, summary, retries, progress)
        failed = {key for key, _, _, _ in summary.failures}
        summary.redone = [k for k in summary.redone if k not in failed]
    if isinstance(existing, ObjectStore):
        existing.compact_index()  # this run's shards (one per entry) -> one; drops lines that do not parse
    summary.wall_s = time.perf_counter() - started
    return summary


def triage(store, tasks, summary):
    """The tasks ``store`` lacks or holds damaged; the valid ones are recorded as skipped in
    ``summary`` (and added to the index if it lacks them), the damaged ones as redone."""
    store.clean_staging()
    records = store.records()
    todo, missing_index = [], []
    for entry in tasks:
        status, _ = store.check(entry["key"])
        if status == "valid":
            summary.skipped.append(entry["key"])
            if entry["key"] not in records:
                missing_index.append(index_record(store.read_meta(entry["key"])))
            continue
        if status == "damaged":
            summary.redone.append(entry["key"])
        todo.append(entry)
    store.append_index(missing_index)
    return todo


def produce_entries(cluster, store, todo, summary, retries, progress):
    """Produce ``todo`` on the (entered) ``cluster`` into ``store``; fills ``summary``."""
    if todo:
        bar = entry_bar(progress, len(todo), "entry")

        def done(entry, record, attempts):
            store.append_index([record])
            summary.rendered.append(entry["key"])
            if attempts > 1:
                summary.retried.append(entry["key"])
            if bar is not None:
                bar.update(1)

        try:
            failures = cluster.map_entries(execute_entry, todo, (store.url, cluster.numba_threads),
                                           retries=retries, on_done=done)
        finally:
            if bar is not None:
                bar.close()
        summary.failures += [(e["key"], e["parameters"], error, attempts) for e, error, attempts in failures]
