"""``hybridocc render [SCENE]``: render and write buffers.exr, final.png and manifest.json;
``--verify MANIFEST`` re-renders a manifest and compares every buffer's bits: the manifest's
digest, the stored file's and the fresh render's (:func:`hybridocc.oracle.reproducibility.verify_manifest`)."""
import sys

from ..formats.manifest import check_run_folder
from ..formats.render import write_render
from ..oracle.reproducibility import verify_manifest
from ..pipeline import render
from ._commands import COMMANDS
from ._options import (add_picture_options, add_render_options, camera_from_args, default_out, exposure_from_args,
                       settings_from_args)
from ._progress import compile_note, progress_bar

__all__ = ["add_parser", "run"]

def add_parser(subparsers):
    parser = subparsers.add_parser(
        "render", help=COMMANDS["render"],
        description="Render SCENE lit by a light probe with hybrid self shadowing (shadow-mapped probe "
                    "lights x SSAO) and write DIR/buffers.exr (layers final, global, visibility, ao, ao_raw, "
                    "depth, normal, albedo, position, triangle_id), DIR/final.png and DIR/manifest.json.")
    add_render_options(parser, default_out=default_out("render"))
    add_picture_options(parser)
    parser.add_argument("--verify", metavar="MANIFEST", default=None,
                        help="instead of rendering anew, re-render the configuration recorded in MANIFEST "
                             "(a manifest.json) and report buffer by buffer whether the digest MANIFEST records, "
                             "the layer stored in buffers.exr beside it and the fresh render agree bit for bit, "
                             "and whether final.png holds the fresh render's preview; exit 0 if all agree, 1 if "
                             "any differs or a stored file is missing or unreadable (other options are ignored)")
    return parser

def run_verify(args):
    progress, close = progress_bar(args.quiet)
    try:
        report = verify_manifest(args.verify, progress=progress)
    finally:
        close()
    print(report.format())
    return 0 if report.ok else 1

def run(args):
    if args.verify is not None:
        return run_verify(args)
    settings, camera, exposure = settings_from_args(args), camera_from_args(args), exposure_from_args(args)
    compile_note(args.quiet)
    check_run_folder(args.out)  # before the render, not after it
    progress, close = progress_bar(args.quiet)
    try:
        result = render(args.scene, args.probe, settings=settings, camera=camera, probe_layout=args.probe_layout,
                        progress=progress)
    finally:
        close()
    write_render(result, args.out, exposure=exposure)
    if not args.quiet:
        total = sum(v for k, v in result.timings.items() if "." not in k)  # "global.*" are parts of "global"
        print(f"wrote {args.out}/buffers.exr, final.png, manifest.json ({total:.2f} s)", file=sys.stderr)
    return 0
