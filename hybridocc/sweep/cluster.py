"""The Dask cluster of a sweep: an existing scheduler, a given Client, or a LocalCluster sized to
the machine; the shared-store check on every worker; the progress bar over entries.
"""
import logging
import os
import sys

from .._validate import check_optional_int
from ..errors import DistDependencyError, ParameterError
from .entry import store_visible


#: the local cluster's default: worker processes with one Numba thread each (True) or one
#: process with worker threads (False); chosen by the benchmark in docs/sweep.md
DEFAULT_PROCESSES = True


def import_distributed():
    try:
        import distributed
    except ImportError as exc:
        raise DistDependencyError("sweeps run on Dask: pip install 'hybridocc[dist]' "
                                  f"(dask and distributed; import failed: {exc})") from None
    return distributed


class Cluster:
    """A dask.distributed client: of an existing scheduler, of a given Client, or of a new
    LocalCluster (closed on exit)."""

    def __init__(self, *, scheduler=None, client=None, workers=None, processes=None, numba_threads=None):
        self.scheduler, self.client, self.workers = scheduler, client, workers
        self.processes = DEFAULT_PROCESSES if processes is None else bool(processes)
        self.numba_threads = numba_threads
        self._own = []
        workers = self.workers = check_optional_int("workers", workers, 1)
        if workers is not None and (scheduler is not None or client is not None):
            raise ParameterError("workers sizes the local cluster; an existing cluster has its own workers")
        self.numba_threads = check_optional_int("numba_threads", numba_threads, 1)

    def __enter__(self):
        distributed = import_distributed()
        if self.client is not None:
            self.description = f"client {self.client}"
            return self
        if self.scheduler is not None:
            try:
                self.client = distributed.Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ParameterError(f"cannot connect to the Dask scheduler at {self.scheduler} ({exc})") from None
            self._own.append(self.client)
            self.description = f"scheduler {self.scheduler}"
            return self
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        count = self.workers or cores
        if self.processes:
            cluster = distributed.LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
            self.description = f"local cluster: {count} worker process{'es' if count > 1 else ''}, 1 thread each"
        else:
            cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=count, processes=False,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
            self.description = f"local cluster: 1 worker, {count} thread{'s' if count > 1 else ''}"
        if self.numba_threads is None:
            self.numba_threads = 1
        self.client = distributed.Client(cluster)
        self._own += [self.client, cluster]
        self.description += f", {self.numba_threads} Numba thread{'s' if self.numba_threads > 1 else ''} per entry"
        return self

    def __exit__(self, *exc):
        for thing in self._own:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing a cluster that lost workers may complain
                pass
        return False

    def check_store(self, store):
        """Every worker sees the store (the same store.json id): else ParameterError."""
        seen = self.client.run(store_visible, os.fspath(store.root), store.id)
        blind = sorted(worker for worker, ok in seen.items() if not ok)
        if not seen:
            raise ParameterError("the Dask cluster has no workers")
        if blind:
            raise ParameterError(f"worker {blind[0]} cannot see the store {store.root}: the store must be on storage "
                                 "every worker shares, under the same path")

    def map_entries(self, function, entries, args, *, retries, on_done):
        """Run ``function(entry, *args)`` for each entry; retry a failure ``retries`` times.

        ``on_done(entry, value, attempts)`` is called for each success; returns the failures as
        ``(entry, one-line error, attempts)``.
        """
        from distributed import as_completed

        def submit(entry, attempt):
            name = f"hybridocc-{function.__name__}-{entry['key'][:16]}-{attempt}-{os.urandom(4).hex()}"
            return self.client.submit(function, entry, *args, key=name, pure=False)

        pending = {}
        for entry in entries:
            pending[submit(entry, 1)] = (entry, 1)
        failures = []
        queue = as_completed(list(pending))
        for future in queue:
            entry, attempt = pending.pop(future)
            if future.status == "finished":
                on_done(entry, future.result(), attempt)
                continue
            try:
                error = future.exception()
            except Exception as exc:  # noqa: BLE001 - a cancelled future
                error = exc
            if attempt <= retries:
                try:
                    again = submit(entry, attempt + 1)
                except Exception as exc:  # noqa: BLE001 - e.g. the cluster is gone: report, go on
                    error = exc
                else:
                    pending[again] = (entry, attempt + 1)
                    queue.add(again)
                    continue
            failures.append((entry, " ".join(f"{type(error).__name__}: {error}".split()), attempt))
        return failures


def entry_bar(progress, total, unit):
    if not progress or not total:
        return None

    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc="sweep", file=sys.stderr, leave=False)
