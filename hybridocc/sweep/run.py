"""Running a sweep: plan the spec, skip what the store holds valid, produce the rest on the
cluster (a failing entry retried once), and summarise.
"""
import os
import time
from dataclasses import dataclass, field

from .._validate import check_int
from ..errors import HybridoccError
from ..formats.store import Store, index_record
from .cluster import Cluster, entry_bar, import_distributed
from .entry import execute_entry
from .planning import describe_point, plan
from .spec import Spec, load_spec, parse_spec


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
            lines.append(f"FAILED {key[:16]} ({describe_point(parameters)}) after {attempts} attempts: {error}")
        return "\n".join(lines)


def run_sweep(spec, store, *, scheduler=None, client=None, workers=None, processes=None, numba_threads=None,
              retries=1, progress=False):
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
    retries : int; times a failing entry is tried again (default 1).
    progress : bool; a tqdm bar over entries on stderr.

    Returns
    -------
    SweepSummary
        Failures are reported there; they do not stop the other entries.
    """
    started = time.perf_counter()
    origin = None if isinstance(spec, (Spec, dict)) else os.fspath(spec)
    if not isinstance(spec, Spec):
        spec = parse_spec(spec) if isinstance(spec, dict) else load_spec(spec)
    retries = check_int("retries", retries, 0)
    cluster = Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    import_distributed()
    try:
        planned = plan(spec)
    except HybridoccError as exc:
        raise type(exc)(f"{origin}: {exc}" if origin else str(exc)) from None
    store = store if isinstance(store, Store) else Store(store, create=True)
    store.clean_staging()
    records = store.records()
    summary = SweepSummary(len(spec.points), len(planned.tasks), keys=planned.keys)
    todo, missing_index = [], []
    for entry in planned.tasks:
        status, _ = store.check(entry["key"])
        if status == "valid":
            summary.skipped.append(entry["key"])
            if entry["key"] not in records:
                missing_index.append(index_record(store._read_meta(entry["key"])))
            continue
        if status == "damaged":
            summary.redone.append(entry["key"])
        todo.append(entry)
    store.append_index(missing_index)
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
            with cluster:
                cluster.check_store(store)
                summary.cluster = cluster.description
                failures = cluster.map_entries(execute_entry, todo, (os.fspath(store.root), cluster.numba_threads),
                                               retries=retries, on_done=done)
        finally:
            if bar is not None:
                bar.close()
        summary.failures = [(e["key"], e["parameters"], error, attempts) for e, error, attempts in failures]
        failed = {e["key"] for e, _, _ in failures}
        summary.redone = [k for k in summary.redone if k not in failed]
    summary.wall_s = time.perf_counter() - started
    return summary
