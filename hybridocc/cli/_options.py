"""The command-line options shared by the rendering commands: one definition each, so ``render``,
``export``, ``animate`` and ``truth`` spell and default them alike."""
from .._validate import check_real
from ..errors import ParameterError
from ..model.camera_spec import parse_camera
from ..pipeline import RenderSettings

__all__ = ["add_scene_argument", "add_asset_option", "add_probe_options", "add_view_options", "add_settings_options",
           "add_render_options", "settings_from_args", "camera_from_args", "default_out", "add_picture_options",
    "exposure_from_args"]

_DEFAULTS = RenderSettings()


def add_scene_argument(parser, *, extra=""):
    """The optional SCENE positional: a built-in name or a mesh file; and --allow-outside-assets."""
    parser.add_argument("scene", nargs="?", default="default",
                        help=f"built-in scene (default, sphere, plane, fins){extra} or a mesh file trimesh can load "
                             "(OBJ, PLY, STL, OFF, GLB/glTF) (default: %(default)s)")
    add_asset_option(parser)


def add_asset_option(parser):
    """--allow-outside-assets: every command that reads mesh files takes it; the command line
    enters :func:`hybridocc.model.scene.trusted_assets` around the command when it is given."""
    parser.add_argument("--allow-outside-assets", action="store_true",
                        help="let a mesh file name textures and material libraries outside its own folder "
                             "(absolute paths, ../); refused by default, as a hostile file could name any file "
                             "readable here; only for trusted files")


def add_probe_options(parser):
    """--probe, --probe-layout and --probe-rotation."""
    parser.add_argument("--probe", default=None, metavar="FILE",
                        help="HDR light probe, OpenEXR, Radiance RGBE (.hdr, .pic) or PFM, in lat-long (2:1) or "
                             "angular-map (1:1) layout (default: the built-in procedural sky with sun)")
    parser.add_argument("--probe-layout", default="auto", choices=("auto", "latlong", "angular"),
                        help="layout of --probe; auto decides by aspect ratio (default: %(default)s)")
    parser.add_argument("--probe-rotation", type=float, default=_DEFAULTS.probe_rotation, metavar="DEG",
                        help="turn the probe DEG degrees about +Y, as Mitsuba's envmap to_world rotate about Y "
                             "(right-handed: 90 turns +X towards -Z) (default: %(default)s)")


def add_view_options(parser, *, default_out, seed_help):
    """--width, --height, --camera, --seed, --out and --quiet."""
    parser.add_argument("--width", type=int, default=_DEFAULTS.width, metavar="W",
                        help="image width in pixels (default: %(default)s)")
    parser.add_argument("--height", type=int, default=_DEFAULTS.height, metavar="H",
                        help="image height in pixels (default: %(default)s)")
    parser.add_argument("--camera", default=None, metavar="SPEC",
                        help="eye_x,eye_y,eye_z:target_x,target_y,target_z[:fov_y] (degrees, default 40; up +Y), "
                             "a JSON file {eye, target, up, fov_y, near, far, width, height} (all but eye and "
                             "target optional; a size must equal --width/--height), or 'gltf' (the scene file's "
                             "first camera node); near/far hug the scene's box unless given "
                             "(default: frame the scene's bounding box)")
    parser.add_argument("--seed", type=int, default=_DEFAULTS.seed, metavar="S",
                        help=f"{seed_help} (default: %(default)s)")
    parser.add_argument("--out", default=default_out, metavar="DIR",
                        help="output directory, created if missing (default: %(default)s)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


#: the one naming scheme of default output folders: out/<command>
def default_out(command):
    """``out/<command>``, the default ``--out`` of a command that writes a directory."""
    return f"out/{command}"


def add_settings_options(parser, *, default_out="out/render"):
    """The probe, RenderSettings, --out and --quiet options shared by every rendering command."""
    add_probe_options(parser)
    parser.add_argument("--lights", type=int, default=_DEFAULTS.lights, metavar="N",
                        help="directional lights sampled from the probe, 1..4096 (default: %(default)s)")
    parser.add_argument("--shadow-res", type=int, default=_DEFAULTS.shadow_resolution, metavar="R",
                        help="shadow-map resolution R x R (default: %(default)s)")
    parser.add_argument("--ssao-samples", type=int, default=_DEFAULTS.ssao_samples, metavar="K",
                        help="SSAO samples per pixel, even (default: %(default)s)")
    parser.add_argument("--shadow-batch-size", type=int, default=None, metavar="B",
                        help="shadow maps held in memory at once, 1..4096; lower it when memory runs short; "
                             "changes no output bit (default: up to 32 maps within 256 MiB)")
    parser.add_argument("--ssao-radius", type=float, default=None, metavar="R",
                        help="SSAO sphere radius in world units (default: 3%% of the scene's bounding-box diagonal)")
    parser.add_argument("--shadow-bias", type=float, default=_DEFAULTS.shadow_bias, metavar="B",
                        help="constant shadow bias in shadow-map texels (default: %(default)s)")
    parser.add_argument("--noise-radius", type=float, default=_DEFAULTS.noise_radius, metavar="T",
                        help="shadow lookup noise radius in texels, 0 disables the noise (default: %(default)s)")
    parser.add_argument("--supersample", type=int, default=_DEFAULTS.supersample, metavar="K",
                        help="K x K samples per pixel: every stage at K-times width and height, each layer reduced "
                             "by a float64 box filter (triangle_id: one sample), 1..16 (default: %(default)s = off)")
    add_view_options(parser, default_out=default_out,
                     seed_help="seed of the noise texture, SSAO kernel and dither pattern")
    add_crease_option(parser)


def add_crease_option(parser):
    """--crease-angle."""
    parser.add_argument("--crease-angle", type=float, default=_DEFAULTS.crease_angle, metavar="DEG",
                        help="shading of mesh files without normals: 0 flat (as glTF requires and Blender does), "
                             "180 smooth across every shared vertex, in between split at edges sharper than DEG; "
                             "files with normals keep theirs (default: %(default)s)")


def add_render_options(parser, *, default_out="out/render"):
    """The SCENE argument and the options of :func:`add_settings_options` (render, export)."""
    add_scene_argument(parser)
    add_settings_options(parser, default_out=default_out)


def add_picture_options(parser, *, background=True):
    """--exposure (render, export, truth, animate) and --background (render, export, animate)."""
    parser.add_argument("--exposure", default="0", metavar="EV",
                        help="exposure of final.png in EV: the radiance x 2^EV, clipped, sRGB-encoded, as Mitsuba's "
                             "film shows it; 'auto' = median luminance to 0.18 with an extended Reinhard curve "
                             "(white 4) (default: %(default)s)")
    if background:
        parser.add_argument("--background", action="store_true",
                            help="also write a 'background' layer, the probe seen behind the scene, and show it in "
                                 "final.png (every other layer keeps its bits)")


def exposure_from_args(args):
    """The preview exposure of ``--exposure``: a float EV, or None for 'auto'."""
    text = args.exposure
    if text == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        raise ParameterError(f"--exposure must be a number of EV or 'auto', got {text!r}") from None
    return check_real("--exposure", value, -64.0, 64.0)


def camera_from_args(args):
    """The :class:`~hybridocc.model.camera_spec.CameraSpec` of ``--camera``, or None."""
    return None if args.camera is None else parse_camera(args.camera)


def settings_from_args(args):
    """The :class:`RenderSettings` of parsed :func:`add_settings_options` arguments."""
    return RenderSettings(width=args.width, height=args.height, lights=args.lights,
                          shadow_resolution=args.shadow_res, shadow_bias=args.shadow_bias,
                          noise_radius=args.noise_radius, ssao_samples=args.ssao_samples,
                          ssao_radius=args.ssao_radius, seed=args.seed, probe_rotation=args.probe_rotation,
                          crease_angle=args.crease_angle, shadow_batch_size=args.shadow_batch_size,
                          background=getattr(args, "background", False), supersample=args.supersample)
