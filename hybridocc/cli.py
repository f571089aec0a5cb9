"""The ``hybridocc`` command line.

* ``hybridocc render [SCENE] [options]`` renders a scene (a built-in name or a mesh file) lit by
  a light probe and writes ``buffers.exr``, ``final.png`` and ``manifest.json`` into ``--out``;
  ``--verify MANIFEST`` re-renders a manifest and compares every buffer's bits.
* ``hybridocc export`` writes everything a GPU implementation needs (docs/oracle.md).
* ``hybridocc compare REF CANDIDATE`` compares two renders (exit 0 pass, 1 fail, 2 bad input).
* ``hybridocc animate [SCENE ...] --frames N`` renders an animation (docs/animation.md).
* ``hybridocc truth [SCENE]`` renders the ray-cast ground truth (docs/truth.md).
* ``hybridocc sweep SPEC --out STORE`` renders a sweep into a store, on Dask (docs/sweep.md).

Bad input prints one line, ``hybridocc: error: ...``, and exits with status 2; nothing is
written.
"""
import argparse
import sys

from .animation import add_animate_parser, run_animate
from .compare import add_compare_parser, run_compare
from .errors import HybridoccError
from .export import add_export_parser, run_export
from .pipeline import RenderSettings
from .sweep_cli import add_sweep_parser, run_sweep
from .truth import add_truth_parser, run_truth

_DEFAULTS = RenderSettings()


def add_render_options(parser, *, default_out="out"):
    """The SCENE argument and the options of :func:`add_settings_options` (render, export, truth)."""
    parser.add_argument("scene", nargs="?", default="default",
                        help="built-in scene (default, sphere, plane, fins) or a mesh file trimesh can load "
                             "(OBJ, PLY, STL, OFF, GLB/glTF) (default: %(default)s)")
    add_settings_options(parser, default_out=default_out)


def add_settings_options(parser, *, default_out="out"):
    """The probe, RenderSettings, --out and --quiet options shared by every rendering command."""
    parser.add_argument("--probe", default=None, metavar="FILE",
                        help="HDR light probe, EXR in lat-long (2:1) or angular-map (1:1) layout "
                             "(default: the built-in procedural sky with sun)")
    parser.add_argument("--probe-layout", default="auto", choices=("auto", "latlong", "angular"),
                        help="layout of --probe; auto decides by aspect ratio (default: %(default)s)")
    parser.add_argument("--lights", type=int, default=_DEFAULTS.lights, metavar="N",
                        help="directional lights sampled from the probe, 1..4096 (default: %(default)s)")
    parser.add_argument("--shadow-res", type=int, default=_DEFAULTS.shadow_resolution, metavar="R",
                        help="shadow-map resolution R x R (default: %(default)s)")
    parser.add_argument("--width", type=int, default=_DEFAULTS.width, metavar="W",
                        help="image width in pixels (default: %(default)s)")
    parser.add_argument("--height", type=int, default=_DEFAULTS.height, metavar="H",
                        help="image height in pixels (default: %(default)s)")
    parser.add_argument("--ssao-samples", type=int, default=_DEFAULTS.ssao_samples, metavar="K",
                        help="SSAO samples per pixel, even (default: %(default)s)")
    parser.add_argument("--ssao-radius", type=float, default=None, metavar="R",
                        help="SSAO sphere radius in world units (default: 3%% of the scene's bounding-box diagonal)")
    parser.add_argument("--shadow-bias", type=float, default=_DEFAULTS.shadow_bias, metavar="B",
                        help="constant shadow bias in shadow-map texels (default: %(default)s)")
    parser.add_argument("--noise-radius", type=float, default=_DEFAULTS.noise_radius, metavar="T",
                        help="shadow lookup noise radius in texels, 0 disables the noise (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=_DEFAULTS.seed, metavar="S",
                        help="seed of the noise texture, SSAO kernel and dither pattern (default: %(default)s)")
    parser.add_argument("--out", default=default_out, metavar="DIR",
                        help="output directory, created if missing (default: %(default)s)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def settings_from_args(args):
    """The :class:`RenderSettings` of parsed :func:`add_render_options` arguments."""
    return RenderSettings(width=args.width, height=args.height, lights=args.lights,
                          shadow_resolution=args.shadow_res, shadow_bias=args.shadow_bias,
                          noise_radius=args.noise_radius, ssao_samples=args.ssao_samples,
                          ssao_radius=args.ssao_radius, seed=args.seed)


def _add_verify_option(parser):
    parser.add_argument("--verify", metavar="MANIFEST", default=None,
                        help="instead of rendering anew, re-render the configuration recorded in MANIFEST "
                             "(a manifest.json) and report buffer by buffer whether the bits match; "
                             "exit 0 if all match, 1 if any differs (other options are ignored)")


def build_parser():
    parser = argparse.ArgumentParser(prog="hybridocc", description="Reference renderer for hybrid self shadowing.")
    commands = parser.add_subparsers(dest="command", required=True)
    render_parser = commands.add_parser(
        "render", help="render a scene and write buffers.exr, final.png and manifest.json",
        description="Render SCENE lit by a light probe with hybrid self shadowing (shadow-mapped probe "
                    "lights x SSAO) and write DIR/buffers.exr (layers final, global, visibility, ao, ao_raw, "
                    "depth, normal, albedo, position, triangle_id), DIR/final.png and DIR/manifest.json.")
    add_render_options(render_parser)
    _add_verify_option(render_parser)
    add_export_parser(commands)
    add_compare_parser(commands)
    add_animate_parser(commands)
    add_truth_parser(commands)
    add_sweep_parser(commands)
    return parser


def _progress_bar(quiet):
    if quiet:
        return None, lambda: None
    from tqdm import tqdm

    bars = {}

    def progress(stage, done, total):
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=stage, unit="light", file=sys.stderr, leave=False)
        bar.update(done - bar.n)

    def close():
        for bar in bars.values():
            bar.close()

    return progress, close


def run_verify(args):
    from .reproducibility import verify_manifest

    progress, close = _progress_bar(args.quiet)
    try:
        report = verify_manifest(args.verify, progress=progress)
    finally:
        close()
    print(report.format())
    return 0 if report.ok else 1


def run_render(args):
    if args.verify is not None:
        return run_verify(args)
    from .output import write_render
    from .pipeline import render

    settings = settings_from_args(args)
    progress, close = _progress_bar(args.quiet)
    try:
        result = render(args.scene, args.probe, settings=settings, probe_layout=args.probe_layout, progress=progress)
    finally:
        close()
    write_render(result, args.out)
    if not args.quiet:
        total = sum(v for k, v in result.timings.items() if "." not in k)  # "global.*" are parts of "global"
        print(f"wrote {args.out}/buffers.exr, final.png, manifest.json ({total:.2f} s)", file=sys.stderr)
    return 0


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        if args.command == "render":
            return run_render(args)
        if args.command == "export":
            return run_export(args)
        if args.command == "compare":
            return run_compare(args)
        if args.command == "animate":
            return run_animate(args)
        if args.command == "truth":
            return run_truth(args)
        if args.command == "sweep":
            return run_sweep(args)
    except HybridoccError as exc:
        print(f"hybridocc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybridocc: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
