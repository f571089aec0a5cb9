"""Verifying a store: read and hash the stored files of a sample of its entries, render them
again, and compare both with the digests their ``entry.json`` records; check the index against
the entries.
"""
from dataclasses import dataclass, field

from .._validate import check_optional_int
from ..errors import HybridoccError
from ..formats.manifest import PNG_NAME
from ..formats.store import INDEX_NAME
from ..formats.store_location import open_store
from ..io import buffer_digest
from ..oracle.reproducibility import png_pixels, stored_digests
from .cluster import Cluster, entry_bar
from .entry import PREVIEW_DIGEST, preview_shape, recompute_digests
from .planning import describe_point


@dataclass
class StoreVerifyReport:
    """Rows of (key, method, parameters, status, detail); status ``match``, ``MISMATCH``,
    ``damaged`` or ``error``; ``notes``: where ``index.jsonl`` disagrees with the entries (a
    sweep run over the same spec, or ``Store.rebuild_index()``, repairs it).

    ``ok`` when every row matches -- for every buffer, the digest ``entry.json`` records, the
    digest of what the stored file holds and the fresh render's are the same, and the stored
    ``final.png`` holds the fresh render's preview pixels -- and the index agrees."""

    rows: list
    notes: list = field(default_factory=list)

    @property
    def ok(self):
        return all(status == "match" for _, _, _, status, _ in self.rows) and not self.notes

    def format(self):
        lines = [f"{'key':<16} {'method':<7} {'result':<9} parameters / detail"]
        for key, method, parameters, status, detail in self.rows:
            lines.append(f"{key[:16]:<16} {method:<7} {status:<9} {describe_point(parameters)}" + (f": {detail}" if detail else ""))
        lines += [f"note: {note}" for note in self.notes]
        good = sum(row[3] == "match" for row in self.rows)
        lines.append(f"{good} of {len(self.rows)} entries match bit for bit (entry.json, the stored files and a "
                     "fresh render)")
        return "\n".join(lines)


def sample_keys(keys, sample):
    """``sample`` keys spread evenly over the sorted ``keys`` (all of them when None or larger)."""
    keys = sorted(keys)
    sample = check_optional_int("sample", sample, 1)
    if sample is None or sample >= len(keys):
        return keys
    return [keys[(i * len(keys)) // sample] for i in range(sample)]


def stored_entry_digests(store, key, meta):
    """``(digests, problems)`` of what the files of entry ``key`` hold: every buffer its
    ``entry.json`` (``meta``) records (:func:`~hybridocc.oracle.reproducibility.stored_digests`)
    and :data:`~hybridocc.sweep.entry.PREVIEW_DIGEST`, the decoded pixels of its ``final.png``."""
    path = store.path(key)
    digests, problems = stored_digests(path, list(meta["digests"]))
    try:
        digests[PREVIEW_DIGEST] = buffer_digest(png_pixels(path / PNG_NAME, preview_shape(meta)))
    except HybridoccError as exc:
        problems[PREVIEW_DIGEST] = str(exc)
    return digests, problems


def compare_entry(recorded, stored, problems, fresh):
    """``(status, detail)`` of one entry: ``match`` when every buffer ``entry.json`` records (and
    every one the fresh render gives) has the same digest in ``recorded``, ``stored`` and
    ``fresh``, and the stored preview's pixels are the fresh one's; else ``MISMATCH`` and the
    buffers that differ, each with where (``stored file``, ``fresh render``: which disagrees with
    ``entry.json``) or ``unreadable``."""
    names = sorted(set(recorded) | (set(fresh) - {PREVIEW_DIGEST}))
    differ = []
    for name in names:
        where = [what for what, digests in (("stored file", stored), ("fresh render", fresh))
                 if digests.get(name) is None or digests.get(name) != recorded.get(name)]
        if name in problems:
            where = ["unreadable"] + [w for w in where if w != "stored file"]
        if where:
            differ.append((name, where))
    preview = stored.get(PREVIEW_DIGEST)
    preview_ok = preview is not None and preview == fresh.get(PREVIEW_DIGEST)
    if not differ and preview_ok:
        return "match", ""
    parts = []
    if differ:
        parts.append(f"{len(differ)} of {len(names)} buffers differ ("
                     + ", ".join(f"{name}: {' and '.join(where)}" for name, where in differ[:4])
                     + (", ..." if len(differ) > 4 else "") + ")")
    if not preview_ok:
        parts.append(f"{PNG_NAME} " + ("does not hold the fresh render's preview" if preview is not None else "unreadable"))
    unread = sorted(set(problems.values()))
    if unread:
        parts.append("; ".join(unread[:2]))
    return "MISMATCH", "; ".join(parts)


def index_notes(store):
    """What is wrong with ``index.jsonl`` against the entries: lines that disagree with their
    entry's ``entry.json``, lines that do not parse, valid entries it has no line for."""
    records, stale, unparsed = store.index_state()
    notes = [f"{INDEX_NAME}: the line of {key[:16]} disagrees with its entry.json (method, parameters or digests)"
             for key in stale]
    if unparsed:
        notes.append(f"{INDEX_NAME}: {unparsed} line(s) do not parse (a write cut short?)")
    unindexed = [key for key in store.keys() if key not in records and key not in stale
                 and store.check(key)[0] == "valid"]
    if unindexed:
        notes.append(f"{INDEX_NAME}: no line for {len(unindexed)} valid entr{'y' if len(unindexed) == 1 else 'ies'} "
                     f"({', '.join(k[:16] for k in unindexed[:3])})")
    if notes:
        notes.append("a sweep run over the same spec, or Store.rebuild_index(), repairs the index")
    return notes


def verify_store(store, *, sample=None, scheduler=None, client=None, workers=None, processes=None,
                 numba_threads=None, progress=False):
    """Verify ``sample`` entries of ``store`` (evenly spread over the sorted keys; all when None).

    Each entry must be valid (:meth:`~hybridocc.formats.store.Store.check`: its files' bytes as
    ``entry.json`` records them, its manifest consistent); its stored files are then read and
    hashed buffer by buffer, and it is rendered again on the cluster: a buffer matches when the
    digest ``entry.json`` records, the stored file's and the fresh render's are the same, so a
    file changed together with its SHA-256 in ``entry.json`` still fails (the fresh render
    disagrees).  The index is checked against the entries (:func:`index_notes`).
    """
    store = open_store(store)
    keys = sample_keys(store.keys(), sample)
    notes = index_notes(store)
    cluster = Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    rows, entries, stored = {}, [], {}
    for key in keys:
        status, reason = store.check(key)
        if status != "valid":
            rows[key] = (key, "?", {}, "damaged", reason)
            continue
        meta = store.read_meta(key)
        stored[key] = stored_entry_digests(store, key, meta)  # read here: the client sees the store
        entries.append({"key": key, "inputs": meta["inputs"], "task": meta["task"], "parameters": meta["parameters"],
                        "digests": meta["digests"]})
    if entries:
        bar = entry_bar(progress, len(entries), "entry")

        def done(entry, digests, attempts):
            status, detail = compare_entry(entry["digests"], *stored[entry["key"]], digests)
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
    return StoreVerifyReport([rows[k] for k in keys], notes)
