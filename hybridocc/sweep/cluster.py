"""The Dask cluster of a sweep: an existing scheduler, a given Client, or a LocalCluster sized to
the machine; the shared-store and memory checks on every worker; the progress bar over entries.

A task runs on a worker inside :func:`run_reporting`, which returns a failure as a value: Dask
never sees an exception, so its workers log no "Compute Failed" traceback, and the summary
holds one line per failing entry.
"""
import logging
import os
import sys

from .._validate import check_optional_int, check_text
from ..errors import DistDependencyError, HybridoccError, ParameterError
from ..inputs import available_memory
from .entry import store_visible


#: the local cluster's default: worker processes with one Numba thread each (True) or one
#: process with worker threads (False); chosen by the benchmark in docs/sweep.md
DEFAULT_PROCESSES = True


#: Dask settings of the local cluster: its workers run on the cores the entries need
LOCAL_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "500ms"}


#: how long a connection to ``--scheduler`` may take before the sweep gives up (a Dask duration)
CONNECT_TIMEOUT = "20s"


def one_line(error):
    """``"TypeName: message"`` of an exception, on one line (what a summary shows)."""
    return " ".join(f"{type(error).__name__}: {error}".split())


def run_reporting(function, *args):
    """Run on a worker: ``(True, function(*args))``, or ``(False, one line, retry)`` when it
    raises -- ``retry`` False for a HybridoccError (a refusal of the entry, the same on every
    try) unless it is ``retryable`` (a StoreAccessError: an object store that did not answer),
    True for anything else (a full disk, a lost file system: perhaps passing)."""
    try:
        return True, function(*args), False
    except Exception as exc:  # noqa: BLE001 - every failure of an entry is reported, none stops the sweep
        return False, one_line(exc), not isinstance(exc, HybridoccError) or getattr(exc, "retryable", False)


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
            address = check_text("scheduler", self.scheduler)
            try:
                self.client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
            except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError, or a protocol's own
                raise ParameterError(f"cannot reach the scheduler {address}: {' '.join(str(exc).split())}") from None
            self._own.append(self.client)
            self.description = f"scheduler {self.scheduler}"
            return self
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        count = self.workers or cores
        import dask

        # the workers share the machine's cores with the entries: no statistical profiler sampling
        # every thread each 10 ms, no dashboard, a calmer event-loop tick (LOCAL_CONFIG)
        with dask.config.set(LOCAL_CONFIG):
            if self.processes:
                cluster = distributed.LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                                   dashboard_address=None, silence_logs=logging.ERROR)
                self.description = f"local cluster: {count} worker process{'es' if count > 1 else ''}, 1 thread each"
            else:
                cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=count, processes=False,
                                                   dashboard_address=None, silence_logs=logging.ERROR)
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

    def worker_memory(self):
        """The most memory available to one worker, in bytes (each worker's MemAvailable:
        :func:`hybridocc.inputs.available_memory`); ParameterError when there is no worker."""
        seen = self.client.run(available_memory)
        if not seen:
            raise ParameterError("the Dask cluster has no workers")
        return max(seen.values())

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

        Entries start in the order given (each is submitted with a Dask priority that falls
        along the list; a retry keeps its entry's): pass them largest first
        (:func:`hybridocc.sweep.planning.order_largest_first`).
        ``on_done(entry, value, attempts)`` is called for each success; returns the failures as
        ``(entry, one-line error, attempts)``.  A HybridoccError (the entry refused, e.g. too
        large for the worker's memory) is not retried: it would be refused again.
        """
        from distributed import as_completed

        entries = list(entries)
        rank = {id(entry): len(entries) - i for i, entry in enumerate(entries)}

        def submit(entry, attempt):
            name = f"hybridocc-{function.__name__}-{entry['key'][:16]}-{attempt}-{os.urandom(4).hex()}"
            return self.client.submit(run_reporting, function, entry, *args, key=name, pure=False,
                                      priority=rank[id(entry)])

        pending = {}
        for entry in entries:
            pending[submit(entry, 1)] = (entry, 1)
        failures = []
        queue = as_completed(list(pending))
        for future in queue:
            entry, attempt = pending.pop(future)
            if future.status == "finished":
                ok, value, retry = future.result()
                if ok:
                    on_done(entry, value, attempt)
                    continue
                error = value
            else:  # the worker died or the future was lost: Dask's own error
                try:
                    error, retry = one_line(future.exception()), True
                except Exception as exc:  # noqa: BLE001 - a cancelled future
                    error, retry = one_line(exc), True
            if retry and attempt <= retries:
                try:
                    again = submit(entry, attempt + 1)
                except Exception as exc:  # noqa: BLE001 - e.g. the cluster is gone: report, go on
                    error = one_line(exc)
                else:
                    pending[again] = (entry, attempt + 1)
                    queue.add(again)
                    continue
            failures.append((entry, error, attempt))
        return failures


def entry_bar(progress, total, unit):
    if not progress or not total:
        return None

    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc="sweep", file=sys.stderr, leave=False)
