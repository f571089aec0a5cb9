"""``hybridocc truth``: the ray-cast ground truth (docs/truth.md)."""
import sys

from ..formats.truth import write_truth
from ..formats.manifest import check_run_folder
from ..truth import LEVELS, TruthSettings, render_truth
from ._commands import COMMANDS
from ._options import (add_crease_option, add_probe_options, add_scene_argument, add_view_options, camera_from_args,
                       add_picture_options, default_out, exposure_from_args)
from ._progress import compile_note, progress_bar


def add_parser(subparsers):
    """Add the ``truth`` command to the ``hybridocc`` argparse sub-parsers; returns its parser."""
    defaults = TruthSettings()
    parser = subparsers.add_parser(
        "truth", help=COMMANDS["truth"],
        description="Render the ground truth of SCENE: direct lighting from the probe with exact visibility by "
                    "Embree ray casting, at level 'lights' (hybridocc's N lights, exact shadows) or 'probe' "
                    "(the probe itself, stratified Monte Carlo).  Writes DIR/buffers.exr in the layer layout "
                    "of `hybridocc render` (final = global, ao = 1), DIR/truth_extra.exr (unshadowed, "
                    "stderr), DIR/final.png and DIR/manifest.json.  Needs the 'truth' extra (embreex).")
    add_scene_argument(parser)
    add_probe_options(parser)
    parser.add_argument("--level", default=defaults.level, choices=LEVELS,
                        help="lights: the same N lights as render, exact visibility; probe: the probe itself "
                             "(default: %(default)s)")
    parser.add_argument("--lights", type=int, default=defaults.lights, metavar="N",
                        help="lights sampled from the probe, level lights (default: %(default)s)")
    parser.add_argument("--samples", type=int, default=defaults.samples, metavar="M",
                        help="stratified probe samples per pixel and repeat, level probe (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=defaults.repeats, metavar="R",
                        help="independent stratifications averaged; their spread is the error estimate "
                             "(default: %(default)s)")
    parser.add_argument("--tolerance", type=float, default=None, metavar="T",
                        help="double --samples until the relative standard error is below T "
                             "(default: fixed --samples)")
    parser.add_argument("--max-samples", type=int, default=defaults.max_samples, metavar="M",
                        help="cap of --samples under --tolerance (default: %(default)s)")
    parser.add_argument("--ray-offset", type=float, default=None, metavar="EPS",
                        help="ray origin offset along the geometric normal, world units "
                             "(default: 1e-4 x the scene's bounding-box diagonal)")
    add_view_options(parser, default_out=default_out("truth"), seed_help="seed of the strata jitter")
    add_crease_option(parser)
    add_picture_options(parser, background=False)
    return parser


def run(args):
    """Run ``hybridocc truth`` from parsed arguments; returns the exit status (0).

    Raises HybridoccError on bad input (the CLI turns it into one line and status 2).
    """
    exposure = exposure_from_args(args)
    settings = TruthSettings(width=args.width, height=args.height, level=args.level, lights=args.lights,
                             samples=args.samples, repeats=args.repeats, tolerance=args.tolerance,
                             max_samples=args.max_samples, ray_offset=args.ray_offset, seed=args.seed,
                             probe_rotation=args.probe_rotation, crease_angle=args.crease_angle)
    compile_note(args.quiet)
    check_run_folder(args.out)  # before the render, not after it
    progress, close = progress_bar(args.quiet, unit="px")
    try:
        result = render_truth(args.scene, args.probe, settings=settings, camera=camera_from_args(args),
                              probe_layout=args.probe_layout,
                              progress=progress)
    finally:
        close()
    write_truth(result, args.out, exposure=exposure)
    if not args.quiet:
        s = result.stats
        extra = (f", M = {s['samples']} x {s['repeats']}, relative standard error {s['relative_stderr']:.2e}"
                 if settings.level == "probe" else "")
        print(f"wrote {args.out}/buffers.exr, truth_extra.exr, final.png, manifest.json "
              f"({sum(result.timings.values()):.2f} s, {s['rays']} rays{extra})", file=sys.stderr)
    return 0
