"""Sweeps: many renders, truths and exports into one content-addressed store, run on Dask.

A *spec* (TOML, docs/sweep.md) names values (:mod:`.spec`; at most :data:`MAX_ENTRIES` points
unless the caller raises the limit); :func:`plan` turns it into entries, each with the key of
:mod:`hybridocc.formats.store` and the memory it needs (:mod:`.planning`); :func:`run_sweep`
(:mod:`.run`) produces the entries the store lacks (or holds damaged), one at a time on a worker
(:mod:`.entry`), on a ``dask.distributed`` cluster -- by default a local one sized to the
machine (:mod:`.cluster`) --, retries a failing entry once (not one refused: a HybridoccError)
and reports it in the summary, in one line, without stopping the others; an entry too large
for the workers' memory is reported without being sent.  :func:`verify_store` (:mod:`.verify`) renders a sample of a
store's entries again and compares their bits.

Dask (``dask``, ``distributed``) is the optional extra ``dist``: it is imported only when a
sweep runs.  The library prints nothing; ``progress=True`` shows a tqdm bar over entries on
stderr.
"""
from ..errors import DistDependencyError
from .cluster import DEFAULT_PROCESSES
from .entry import execute_entry, produce, recompute_digests
from .planning import Plan, entry_needs, plan, resolve_probe_source
from .run import SweepSummary, run_sweep
from .spec import AXES, MAX_ENTRIES, METHODS, Spec, known_names, load_spec, parse_spec
from .verify import StoreVerifyReport, sample_keys, verify_store

__all__ = ["METHODS", "AXES", "Spec", "load_spec", "parse_spec", "known_names", "Plan", "plan", "run_sweep",
           "verify_store", "sample_keys", "SweepSummary", "StoreVerifyReport", "DistDependencyError",
           "execute_entry", "produce", "recompute_digests", "resolve_probe_source", "DEFAULT_PROCESSES",
           "MAX_ENTRIES", "entry_needs"]
