"""``hybridocc sweep``: run a spec into a store, or verify a store (docs/sweep.md).

* ``hybridocc sweep SPEC --out STORE [--scheduler ADDR] [--workers N] [--threads]
  [--numba-threads N] [--quiet]`` renders every entry of SPEC that STORE lacks or holds damaged;
  exit 0 when every entry is in the store, 1 when some failed (after one retry; the summary
  names them).
* ``hybridocc sweep --verify STORE [--sample K]`` reads and hashes the stored files of K
  entries (default all), renders them again and compares both with the digests entry.json
  records; it also checks the index against the entries; exit 0 when all match, 1 otherwise.

Bad input (a bad spec, an unreachable scheduler, a store the workers cannot see) raises a
HybridoccError, which ``hybridocc``'s ``main`` prints as one line with exit status 2.
"""
import sys

from .. import sweep
from ..errors import ParameterError
from ._commands import COMMANDS


def add_parser(subparsers):
    """Add the ``sweep`` command to the ``hybridocc`` argparse sub-parsers; returns its parser."""
    parser = subparsers.add_parser(
        "sweep", help=COMMANDS["sweep"],
        description="Render the entries a sweep SPEC (TOML) names -- the cartesian product of its [axes] or its "
                    "listed [[entries]] -- into the content-addressed store STORE, skipping entries that are "
                    "present and valid and rendering damaged ones again.  Runs on dask.distributed: a local "
                    "cluster sized to this machine, or --scheduler.  Needs the 'dist' extra.  Format and "
                    "example: docs/sweep.md.")
    parser.add_argument("spec", nargs="?", default=None, metavar="SPEC", help="the sweep spec, a TOML file")
    parser.add_argument("--out", default=None, metavar="STORE",
                        help="the store directory, created if missing (with --scheduler: a path every worker sees)")
    parser.add_argument("--verify", default=None, metavar="STORE",
                        help="instead of a sweep: hash the stored files of entries of STORE, render them again "
                             "and compare both with the digests entry.json records; check the index")
    parser.add_argument("--sample", type=int, default=None, metavar="K",
                        help="with --verify: K entries spread over the store (default: all)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="address of a running dask.distributed scheduler, e.g. tcp://10.0.0.5:8786 "
                             "(default: a local cluster)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="local cluster size: worker processes (threads with --threads) (default: one per core)")
    parser.add_argument("--threads", action="store_true",
                        help="local cluster of worker threads in one process instead of worker processes")
    parser.add_argument("--numba-threads", type=int, default=None, metavar="N",
                        help="Numba threads per entry (default: 1 on the local cluster, the workers' own on "
                             "--scheduler)")
    parser.add_argument("--max-entries", type=int, default=sweep.MAX_ENTRIES, metavar="N",
                        help=f"the most points SPEC may ask for (default {sweep.MAX_ENTRIES:,}; a larger spec is "
                             "refused before it is expanded)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    return parser


def run(args):
    """Run ``hybridocc sweep`` from parsed arguments; returns the exit status 0 or 1."""
    common = dict(scheduler=args.scheduler, workers=args.workers, processes=not args.threads if not args.scheduler
                  else None, numba_threads=args.numba_threads, progress=not args.quiet)
    if args.verify is not None:
        if args.spec is not None or args.out is not None:
            raise ParameterError("--verify STORE takes no SPEC and no --out")
        report = sweep.verify_store(args.verify, sample=args.sample, **common)
        print(report.format())
        return 0 if report.ok else 1
    if args.spec is None or args.out is None:
        raise ParameterError("hybridocc sweep needs SPEC and --out STORE (or --verify STORE)")
    if args.sample is not None:
        raise ParameterError("--sample applies to --verify only")
    summary = sweep.run_sweep(args.spec, args.out, max_entries=args.max_entries, **common)
    if not args.quiet or not summary.ok:
        print(summary.format(), file=sys.stderr)
    return 0 if summary.ok else 1
