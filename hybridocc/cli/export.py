"""``hybridocc export``: every input and stage output a GPU implementation needs (docs/oracle.md)."""
import os
import sys

from ..formats.export import ORACLE_NAME, export
from ..formats.manifest import check_run_folder
from ._commands import COMMANDS
from ._options import (add_picture_options, add_render_options, camera_from_args, default_out, exposure_from_args,
                       settings_from_args)
from ._progress import compile_note, progress_bar


def add_parser(subparsers):
    """Add the ``export`` command (the render options, ``--shadow-maps``, ``--out``)."""
    parser = subparsers.add_parser(
        "export", help=COMMANDS["export"],
        description="Render SCENE like 'hybridocc render' and write into DIR the flattened geometry (.npy and "
                    "raw little-endian .bin), camera and per-light shadow matrices, the light list, shadow-map "
                    "parameters and selected maps, the noise texture and tile shifts, the SSAO kernel, dither "
                    "rotations and filter taps, every stage output, and oracle.json (every parameter and an "
                    "index of the arrays); also buffers.exr, final.png and manifest.json.  Format: "
                    "docs/oracle.md.")
    add_render_options(parser, default_out=default_out("export"))
    add_picture_options(parser)
    parser.add_argument("--shadow-maps", default=None, metavar="LIST",
                        help="lights whose shadow maps to write: comma-separated indices, 'all' or 'none' "
                             "(default: the first, the brightest and the last)")
    return parser


def run(args):
    """Run ``hybridocc export``; returns 0.  Bad input raises HybridoccError (status 2 in ``run_args``)."""
    settings, camera, exposure = settings_from_args(args), camera_from_args(args), exposure_from_args(args)
    compile_note(args.quiet)
    check_run_folder(args.out)  # before the render, not after it
    progress, close = progress_bar(args.quiet)
    try:
        oracle = export(args.out, args.scene, args.probe, settings=settings, camera=camera,
                        probe_layout=args.probe_layout, shadow_maps=args.shadow_maps, progress=progress,
                        exposure=exposure)
    finally:
        close()
    if not args.quiet:
        print(f"wrote {len(oracle['arrays'])} arrays (.npy and .bin), {ORACLE_NAME}, buffers.exr, final.png and "
              f"manifest.json to {os.fspath(args.out)}", file=sys.stderr)
    return 0
