"""Verifying a store: render a sample of its entries again and compare their bits with the
stored digests.
"""
from dataclasses import dataclass

from .._validate import check_optional_int
from ..formats.store import Store
from .cluster import Cluster, entry_bar
from .entry import recompute_digests
from .planning import describe_point


@dataclass
class StoreVerifyReport:
    """Rows of (key, method, parameters, status, detail); status ``match``, ``MISMATCH``,
    ``damaged`` or ``error``."""

    rows: list

    @property
    def ok(self):
        return all(status == "match" for _, _, _, status, _ in self.rows)

    def format(self):
        lines = [f"{'key':<16} {'method':<7} {'result':<9} parameters / detail"]
        for key, method, parameters, status, detail in self.rows:
            lines.append(f"{key[:16]:<16} {method:<7} {status:<9} {describe_point(parameters)}" + (f": {detail}" if detail else ""))
        good = sum(row[3] == "match" for row in self.rows)
        lines.append(f"{good} of {len(self.rows)} entries match bit for bit")
        return "\n".join(lines)


def sample_keys(keys, sample):
    """``sample`` keys spread evenly over the sorted ``keys`` (all of them when None or larger)."""
    keys = sorted(keys)
    sample = check_optional_int("sample", sample, 1)
    if sample is None or sample >= len(keys):
        return keys
    return [keys[(i * len(keys)) // sample] for i in range(sample)]


def verify_store(store, *, sample=None, scheduler=None, client=None, workers=None, processes=None,
                 numba_threads=None, progress=False):
    """Render ``sample`` entries of ``store`` (evenly spread over the sorted keys; all when None)
    again and compare every digest with the recorded one; damaged entries are reported as such."""
    store = store if isinstance(store, Store) else Store(store)
    keys = sample_keys(store.keys(), sample)
    cluster = Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    rows, entries = {}, []
    for key in keys:
        status, reason = store.check(key)
        if status != "valid":
            rows[key] = (key, "?", {}, "damaged", reason)
            continue
        meta = store._read_meta(key)
        entries.append({"key": key, "inputs": meta["inputs"], "task": meta["task"], "parameters": meta["parameters"],
                        "digests": meta["digests"]})
    if entries:
        bar = entry_bar(progress, len(entries), "entry")

        def done(entry, digests, attempts):
            recorded = entry["digests"]
            differ = sorted(n for n in set(recorded) | set(digests) if recorded.get(n) != digests.get(n))
            status = "MISMATCH" if differ else "match"
            detail = f"{len(differ)} of {len(recorded)} buffers differ ({', '.join(differ[:4])})" if differ else ""
            rows[entry["key"]] = (entry["key"], entry["task"]["method"], entry["parameters"], status, detail)
            if bar is not None:
                bar.update(1)

        try:
            with cluster:
                failures = cluster.map_entries(recompute_digests, entries, (cluster.numba_threads,), retries=0,
                                               on_done=done)
        finally:
            if bar is not None:
                bar.close()
        for entry, error, _ in failures:
            rows[entry["key"]] = (entry["key"], entry["task"]["method"], entry["parameters"], "error", error)
    return StoreVerifyReport([rows[k] for k in keys])
