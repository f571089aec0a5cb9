"""``hybridocc animate``: an animation rendered frame by frame (docs/animation.md)."""
import sys
import time

from ..animation import BUILTIN_ANIMATIONS, DEFAULT_FPS, get_animation, iter_render_animation
from ..animation.model import check_fps
from ..formats.animation import ANIMATION_MANIFEST_NAME, PREVIEW_NAME, PREVIEWS, check_out_dir, write_animation
from ..formats.manifest import check_run_folder
from ._commands import COMMANDS
from ._options import (add_asset_option, add_picture_options, add_settings_options, camera_from_args, default_out,
                       exposure_from_args, settings_from_args)
from ._progress import compile_note, progress_bar


def add_parser(subparsers):
    """Add the ``animate`` sub-command to ``subparsers`` (from ``parser.add_subparsers``)."""
    parser = subparsers.add_parser(
        "animate", help=COMMANDS["animate"],
        description="Render the frames of an animation with hybrid self shadowing -- the light probe is sampled "
                    "once, every frame is rendered from scratch with one fixed camera -- and write "
                    "DIR/frame_KKKK/{buffers.exr,final.png,manifest.json} per frame, DIR/preview.gif and "
                    "DIR/animation.json.")
    parser.add_argument("scene", nargs="*", default=["flag"],
                        help=f"built-in animation ({', '.join(sorted(BUILTIN_ANIMATIONS))}) or mesh files of one "
                             "topology, one per frame, in order; quoted glob patterns are expanded and sorted "
                             "naturally (default: flag)")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help="render frames 0..N-1 (default: all files of a sequence, one loop (2 s) of a built-in)")
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS, metavar="F",
                        help="frames per second: the built-ins' time step, the preview's rate (default: %(default)g)")
    parser.add_argument("--preview", default="gif", choices=PREVIEWS,
                        help="animated preview of the tone-mapped frames (default: %(default)s)")
    add_settings_options(parser, default_out=default_out("animate"))
    add_picture_options(parser)
    add_asset_option(parser)  # mesh-sequence files
    return parser


def run(args):
    """Run ``hybridocc animate`` from parsed ``args``; returns the exit status (0).

    Raises HybridoccError for bad input (the CLI's ``main`` prints it and exits 2); every
    input is checked and the first frame rendered before anything is written.
    """
    settings, camera, exposure = settings_from_args(args), camera_from_args(args), exposure_from_args(args)
    fps = check_fps(args.fps)
    out_dir = check_run_folder(check_out_dir(args.out))
    animation = get_animation(args.scene, fps=fps)
    frames = animation.frame_indices(args.frames)
    compile_note(args.quiet)
    progress, close = progress_bar(args.quiet, frames=len(frames))
    clock = time.perf_counter()
    try:
        results = iter_render_animation(animation, args.probe, frames=frames, settings=settings, camera=camera,
                                        probe_layout=args.probe_layout, progress=progress)
        manifest = write_animation(results, out_dir, preview=args.preview, fps=fps, exposure=exposure)
    finally:
        close()
    if not args.quiet:
        n = manifest["frame_count"]
        last = manifest["frames"][-1]["dir"]
        preview = f", {PREVIEW_NAME}" if manifest["preview"] else ""
        print(f"wrote {n} frame(s) to {out_dir}/ ({manifest['frames'][0]['dir']} .. {last}{preview}, "
              f"{ANIMATION_MANIFEST_NAME}; {manifest['timings_s']['frame_mean']:.2f} s per frame, "
              f"{time.perf_counter() - clock:.1f} s in all)", file=sys.stderr)
    return 0
