"""The command-line options shared by the rendering commands: one definition each, so ``render``,
``export``, ``animate`` and ``truth`` spell and default them alike."""
from ..pipeline import RenderSettings

__all__ = ["add_scene_argument", "add_probe_options", "add_view_options", "add_settings_options",
           "add_render_options", "settings_from_args"]

_DEFAULTS = RenderSettings()


def add_scene_argument(parser, *, extra=""):
    """The optional SCENE positional: a built-in name or a mesh file."""
    parser.add_argument("scene", nargs="?", default="default",
                        help=f"built-in scene (default, sphere, plane, fins){extra} or a mesh file trimesh can load "
                             "(OBJ, PLY, STL, OFF, GLB/glTF) (default: %(default)s)")


def add_probe_options(parser):
    """--probe and --probe-layout."""
    parser.add_argument("--probe", default=None, metavar="FILE",
                        help="HDR light probe, EXR in lat-long (2:1) or angular-map (1:1) layout "
                             "(default: the built-in procedural sky with sun)")
    parser.add_argument("--probe-layout", default="auto", choices=("auto", "latlong", "angular"),
                        help="layout of --probe; auto decides by aspect ratio (default: %(default)s)")


def add_view_options(parser, *, default_out, seed_help):
    """--width, --height, --seed, --out and --quiet."""
    parser.add_argument("--width", type=int, default=_DEFAULTS.width, metavar="W",
                        help="image width in pixels (default: %(default)s)")
    parser.add_argument("--height", type=int, default=_DEFAULTS.height, metavar="H",
                        help="image height in pixels (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=_DEFAULTS.seed, metavar="S",
                        help=f"{seed_help} (default: %(default)s)")
    parser.add_argument("--out", default=default_out, metavar="DIR",
                        help="output directory, created if missing (default: %(default)s)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_settings_options(parser, *, default_out="out"):
    """The probe, RenderSettings, --out and --quiet options shared by every rendering command."""
    add_probe_options(parser)
    parser.add_argument("--lights", type=int, default=_DEFAULTS.lights, metavar="N",
                        help="directional lights sampled from the probe, 1..4096 (default: %(default)s)")
    parser.add_argument("--shadow-res", type=int, default=_DEFAULTS.shadow_resolution, metavar="R",
                        help="shadow-map resolution R x R (default: %(default)s)")
    parser.add_argument("--ssao-samples", type=int, default=_DEFAULTS.ssao_samples, metavar="K",
                        help="SSAO samples per pixel, even (default: %(default)s)")
    parser.add_argument("--ssao-radius", type=float, default=None, metavar="R",
                        help="SSAO sphere radius in world units (default: 3%% of the scene's bounding-box diagonal)")
    parser.add_argument("--shadow-bias", type=float, default=_DEFAULTS.shadow_bias, metavar="B",
                        help="constant shadow bias in shadow-map texels (default: %(default)s)")
    parser.add_argument("--noise-radius", type=float, default=_DEFAULTS.noise_radius, metavar="T",
                        help="shadow lookup noise radius in texels, 0 disables the noise (default: %(default)s)")
    add_view_options(parser, default_out=default_out,
                     seed_help="seed of the noise texture, SSAO kernel and dither pattern")


def add_render_options(parser, *, default_out="out"):
    """The SCENE argument and the options of :func:`add_settings_options` (render, export)."""
    add_scene_argument(parser)
    add_settings_options(parser, default_out=default_out)


def settings_from_args(args):
    """The :class:`RenderSettings` of parsed :func:`add_settings_options` arguments."""
    return RenderSettings(width=args.width, height=args.height, lights=args.lights,
                          shadow_resolution=args.shadow_res, shadow_bias=args.shadow_bias,
                          noise_radius=args.noise_radius, ssao_samples=args.ssao_samples,
                          ssao_radius=args.ssao_radius, seed=args.seed)
