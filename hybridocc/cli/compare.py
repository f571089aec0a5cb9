"""``hybridocc compare REF CANDIDATE``: the figures of every layer; exit 0 pass, 1 fail, 2 bad input."""
import warnings

from ..errors import ParameterError, UninformativeReferenceWarning
from ..io import write_json, write_png
from ..io.atomic import check_output_file
from ..formats.layers import load_layers
from ..oracle.compare import compare
from ._commands import COMMANDS


def _planes(manifest):
    """(near, far) of the camera in REF's manifest.json, or None."""
    camera = manifest.get("camera") if isinstance(manifest, dict) else None
    if not isinstance(camera, dict) or "near" not in camera or "far" not in camera:
        return None
    return camera["near"], camera["far"]


def _output_name(path, layer, several):
    if not several:
        return path
    root, dot, ext = str(path).rpartition(".")
    return f"{root}.{layer}.{ext}" if dot else f"{path}.{layer}"


def add_parser(subparsers):
    """Add the ``compare`` command to the ``hybridocc`` argument parser's subparsers."""
    parser = subparsers.add_parser(
        "compare", help=COMMANDS["compare"],
        description="Compare the layers of CANDIDATE with those of REF (each a directory written by hybridocc "
                    "render / export, an EXR file, or a .npy array) and print the figures: max and mean "
                    "absolute error, RMSE, relative RMSE, PSNR, SSIM, max ULP distance, the pixels over the "
                    "threshold and those failing after the position-tolerant test, the alignment test (a "
                    "shifted candidate fails).  Depth is compared in view depth with the near and far planes "
                    "of REF's manifest.json (or --near-far), else in NDC.  A reference layer that is constant "
                    "or nearly so gets a warning.  Tolerances default to "
                    "the layer's (docs/oracle.md); the options override them.  Exit status: 0 if every layer "
                    "passes, 1 if any fails, 2 on bad input (missing files or layers, sizes or dtypes that "
                    "differ, NaN or Inf in the candidate unless --nonfinite fail).  A store entry is read, and checked "
                    "against the SHA-256s of its entry.json, never rendered.")
    parser.add_argument("reference", metavar="REF", help="reference: directory with buffers.exr, .exr, .npy, or a "
                                                         "store entry STORE#KEY or STORE#name=value,..., STORE a store "
                                                         "directory or URL (s3://bucket/refs: read through "
                                                         "$HYBRIDOCC_STORE_CACHE, else "
                                                         "$XDG_CACHE_HOME/hybridocc/stores, by default "
                                                         "~/.cache/hybridocc/stores)")
    parser.add_argument("candidate", metavar="CANDIDATE", help="candidate: directory with buffers.exr, .exr, .npy or "
                                                               "a store entry")
    parser.add_argument("--layer", action="append", default=None, metavar="NAME",
                        help="layer to compare; repeat for several, 'all' for every layer of REF (default: final)")
    parser.add_argument("--max-abs", type=float, default=None, metavar="X",
                        help="absolute threshold per element (default: the layer's)")
    parser.add_argument("--max-rel", type=float, default=None, metavar="X",
                        help="relative threshold, times |reference| (default: the layer's)")
    parser.add_argument("--max-ulp", type=int, default=None, metavar="N",
                        help="an element also matches within N ULP (default: the layer's, usually none)")
    parser.add_argument("--position-tolerance", type=int, default=None, metavar="D",
                        help="a pixel may match one up to D pixels away, checked both ways (default: the layer's)")
    parser.add_argument("--max-failing-fraction", type=float, default=None, metavar="F",
                        help="pass when at most this fraction of pixels fail (default: the layer's)")
    parser.add_argument("--max-over-threshold-fraction", type=float, default=None, metavar="F",
                        help="at most this fraction of pixels may be over the threshold before the position "
                             "tolerance; 1 lifts the cap (default: the layer's)")
    parser.add_argument("--no-shift-test", action="store_true",
                        help="skip the alignment test that fails a candidate shifted by whole pixels")
    parser.add_argument("--near-far", type=float, nargs=2, default=None, metavar=("NEAR", "FAR"),
                        help="camera planes for comparing depth in view depth (default: REF's manifest.json; "
                             "without either, depth is compared in NDC)")
    parser.add_argument("--data-range", default=None, metavar="R",
                        help="data range of PSNR and SSIM: a number or pQ, the Q-th percentile of the reference "
                             "minus its minimum (default: reference max - min)")
    parser.add_argument("--nonfinite", choices=("error", "fail"), default="error",
                        help="NaN or Inf in the candidate: bad input (exit 2) or failing pixels (default: %(default)s)")
    parser.add_argument("--diff", default=None, metavar="FILE.png",
                        help="write the diff heat map (with several layers: FILE.<layer>.png); an existing FILE "
                             "must be a regular file (not a link, FIFO or device), which is replaced")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="write the figures as JSON (an existing FILE must be a regular file, as for --diff)")
    return parser


def run(args):
    """Run ``hybridocc compare``; returns the exit status 0 (pass) or 1 (fail).

    Bad input raises :class:`~hybridocc.errors.HybridoccError`, which ``hybridocc``'s ``main``
    prints and turns into status 2.
    """
    if args.json:  # before any work: a FIFO, a device, a link or a folder there is refused, never replaced
        check_output_file(args.json, "--json file")
    ref_layers, manifest = load_layers(args.reference)
    cand_layers, _ = load_layers(args.candidate)
    names = args.layer or ["final"]
    if "all" in names:
        if None in ref_layers:
            raise ParameterError(f"{args.reference}: a .npy file holds one array; name the layer with --layer")
        names = list(ref_layers)
    names = list(dict.fromkeys(names))
    if (None in ref_layers or None in cand_layers) and len(names) > 1:
        raise ParameterError("a .npy file holds one array: compare it as a single --layer")
    pairs = []
    for name in names:
        pair = []
        for what, path, layers in (("reference", args.reference, ref_layers), ("candidate", args.candidate,
                                                                              cand_layers)):
            if None in layers:
                pair.append(layers[None])
            elif name in layers:
                pair.append(layers[name])
            else:
                raise ParameterError(f"{what} {path} has no layer {name!r} (it has: {', '.join(layers)})")
        pairs.append((name, *pair))
    if args.diff:
        for name in names:
            check_output_file(_output_name(args.diff, name, len(names) > 1), "--diff file")
    settings = manifest.get("settings") if manifest is not None else None
    samples = settings.get("ssao_samples") if isinstance(settings, dict) else None
    planes = args.near_far if args.near_far is not None else _planes(manifest)
    results = []
    for name, reference, candidate in pairs:
        results.append(compare(reference, candidate, layer=name, max_abs=args.max_abs, max_rel=args.max_rel,
                               max_ulp=args.max_ulp, position_tolerance=args.position_tolerance,
                               max_failing_fraction=args.max_failing_fraction, data_range=args.data_range,
                               max_over_threshold_fraction=args.max_over_threshold_fraction,
                               shift_test=False if args.no_shift_test else None, ssao_samples=samples,
                               near_far=planes, nonfinite=args.nonfinite))
    for result in results:
        print(result.summary())
    for result in results:
        if result.uninformative:
            warnings.warn(f"layer {result.layer!r}: uninformative reference: {result.uninformative}",
                          UninformativeReferenceWarning)
    if args.diff:
        for result in results:
            write_png(_output_name(args.diff, result.layer, len(results) > 1), result.diff_image())
    if args.json:
        write_json(args.json, {"passed": all(results), "layers": [r.to_dict() for r in results]})
    failed = [r.layer for r in results if not r]
    print(f"{'FAIL' if failed else 'PASS'}: {len(results) - len(failed)} of {len(results)} layers pass"
          + (f" (failing: {', '.join(failed)})" if failed else ""))
    return 1 if failed else 0
