"""``hybridocc export``: every input and every stage output a GPU implementation needs.

Contract (docs/oracle.md, "Export"): :func:`export` renders a configuration with
:func:`hybridocc.render` and writes, into one directory published whole
(:func:`hybridocc.formats.manifest.run_folder`):

* ``oracle.json`` -- the format name and version, every parameter (render settings, camera,
  shadow-map, noise and SSAO parameters, derived scalars such as ``P00``, ``P11`` and the SSAO
  bias), and an index of the arrays with dtype, shape, SHA-256 and a one-line description;
* every array twice, as ``NAME.npy`` and as ``NAME.bin`` (raw little-endian, C order, no
  header): the flattened geometry, camera matrices, the light list, the per-light shadow
  frames (the normative 3 x 4 map matrices of :func:`hybridocc.fit_light_frames` and an
  equivalent view / orthographic projection pair), texel sizes, depth ranges and windows, a
  chosen subset of shadow maps, the noise texture and per-light tile shifts, the SSAO kernel,
  dither rotations and filter taps, and every stage output ``output_<layer>`` for
  :data:`hybridocc.pipeline.LAYERS`; for a textured scene also ``scene_uv``,
  ``scene_face_texture``, ``texture_wraps``, ``texture_<k>`` and ``output_uv`` (docs/spec.md,
  "Textures");
* ``buffers.exr``, ``final.png`` and ``manifest.json`` exactly as ``hybridocc render`` writes
  them, so an export directory is also a render directory (``hybridocc compare`` reads both).

The tables come from the public stage functions (``fit_light_frames``, ``render_shadow_maps``,
``noise_texture``, ``noise_shifts``, ``ssao_kernel``, ``dither_rotations``, ``filter_taps``)
with the render's settings, so re-running the stages from the exported files alone gives the
exported outputs bit for bit (tests/formats/test_export.py proves it stage by stage).
:func:`load_export` reads a directory back (:class:`Export`).
"""
import math
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .._validate import check_int
from .._version import __version__
from ..colour import LUMINANCE, luminance
from ..errors import InputFileError, ParameterError, ResourceError
from ..io import DEFAULT_EXPOSURE_EV, buffer_digest, describe_buffer, read_exr, read_json, write_json
from ..model.camera import Camera
from ..model.lights import Lights
from ..model.scene import Scene
from ..model.texture import WRAP_MODES, Texture
from ..inputs import apply_overrides, available_memory, describe_bytes
from ..pipeline import LAYERS, OUTPUT_FORMAT_VERSION, RenderSettings, render
from ..scenes import get_scene
from ..stages.shading import noise_shifts, noise_texture
from ..stages.shadow import FIT_MARGIN, ShadowFrames, fit_light_frames, light_view_projection, render_shadow_maps
from ..stages.ssao import DEFAULT_BIAS_FRACTION, dither_rotations, filter_taps, ssao_kernel
from .manifest import EXR_NAME, MANIFEST_NAME, ORACLE_NAME, library_versions, run_folder
from .render import stage_render

__all__ = ["FORMAT", "FORMAT_VERSION", "ORACLE_NAME", "export", "export_arrays", "default_shadow_map_indices",
           "parse_shadow_maps", "Export", "load_export"]

FORMAT = "hybridocc-oracle"
#: version of the export directory's layout (file names, arrays, oracle.json keys)
FORMAT_VERSION = 1
OUTPUT_PREFIX = "output_"

#: one-line description of every exported array, in the order they are written
DESCRIPTIONS = {
    "scene_vertices": "(V, 3) world-space vertex positions",
    "scene_indices": "(F, 3) vertex indices of each triangle (non-negative: may be read as uint32); "
                     "triangle index = row, drawn in this order",
    "scene_normals": "(V, 3) unit per-vertex normals",
    "scene_albedo": "(V, 3) linear per-vertex albedo in [0, 1]",
    "camera_view": "(4, 4) world-to-view matrix",
    "camera_projection": "(4, 4) view-to-clip matrix, NDC z in [0, 1]",
    "camera_view_projection": "(4, 4) world-to-clip = projection x view (summed left to right, what the "
                              "rasterizer uses)",
    "camera_view_to_world": "(3, 4) camera-to-world matrix used to reconstruct world positions",
    "light_directions": "(N, 3) unit vectors towards the lights",
    "light_irradiance": "(N, 3) RGB irradiance of each light",
    "light_luminance": "(N,) Rec. 709 luminance of each light's irradiance (visibility weights)",
    "shadow_matrices": "(N, 3, 4) world -> (x_texel, y_texel, depth) of each light's map (normative)",
    "shadow_view": "(N, 4, 4) world-to-light-view matrix (rows e1, e2, d): camera looking along -d",
    "shadow_projection": "(N, 4, 4) orthographic light-view-to-clip matrix, NDC z in [0, 1], window y down",
    "shadow_texel_size": "(N,) world size of a shadow-map texel",
    "shadow_depth_range": "(N,) world length of each map's depth range",
    "shadow_windows": "(N, 6) u0, u1, v0, v1, t0, t1 of each light's window (derived, informative)",
    "shadow_map_indices": "(M,) the lights whose maps are exported",
    "shadow_maps": "(M, R, R) shadow maps of those lights, depth in [0, 1], 1 = empty",
    "noise_texture": "(S, S, 2) lookup-noise offsets in the unit disk",
    "noise_shifts": "(N, 2) per-light (row, col) offsets into the noise tile",
    "ssao_kernel": "(K, 3) SSAO sample points in the unit ball, point-symmetric",
    "ssao_rotations": "(T, T, 3, 3) dither rotation of each tile cell, acting on column vectors",
    "ssao_filter_taps": "(2 (T // 2) + 1,) 1-D weights of the edge-aware filter",
}
#: the arrays written for textured scenes only (docs/spec.md "Textures")
TEXTURE_DESCRIPTIONS = {
    "scene_uv": "(V, 2) per-vertex texture coordinates (TEXCOORD_0; v = 0 is the image's bottom row)",
    "scene_face_texture": "(F,) index of each triangle's base-colour texture, -1 = untextured",
    "texture_wraps": "(T, 2) wrap modes (s, t) of each texture: 0 repeat, 1 clamp to edge, 2 mirrored repeat",
}
#: description of ``texture_<k>``, one per texture of a textured scene
TEXTURE_DESCRIPTION = "(H, W, 3) linear RGB base-colour texture (sRGB-decoded), row 0 = the image's top row"
OUTPUT_DESCRIPTIONS = {
    "final": "(H, W, 3) global x ao", "global": "(H, W, 3) global part, linear RGB",
    "visibility": "(H, W) luminance-weighted shadow visibility", "ao": "(H, W) filtered ambient occlusion",
    "ao_raw": "(H, W) raw dithered ambient occlusion", "depth": "(H, W) NDC depth, 1 = background",
    "normal": "(H, W, 3) interpolated unit normal (0 on background)",
    "albedo": "(H, W, 3) interpolated albedo (0 on background)",
    "position": "(H, W, 3) world position reconstructed from depth",
    "triangle_id": "(H, W) index of the covering triangle, -1 = background",
    "uv": "(H, W, 2) interpolated texture coordinates the albedo was sampled at (textured scenes only)",
}


# --------------------------------------------------------------------------------------------
# The arrays
# --------------------------------------------------------------------------------------------


def default_shadow_map_indices(lights):
    """The shadow maps exported by default: the first, the brightest (largest luminance) and the
    last light, sorted, without repeats."""
    e = np.asarray(lights.irradiance, np.float64)
    return sorted({0, int(np.argmax(luminance(e))), len(e) - 1})


def parse_shadow_maps(text, n_lights):
    """Light indices from ``"0,5,17"``, ``"all"`` or ``"none"`` (None or ``"default"``: None).

    Raises ParameterError for anything else or an index outside [0, n_lights).
    """
    if text is None or text == "default":
        return None
    if isinstance(text, str):
        text = text.strip()
        if text == "all":
            return list(range(n_lights))
        if text in ("none", ""):
            return []
        try:
            indices = [int(part) for part in text.split(",")]
        except ValueError:
            raise ParameterError(f"shadow maps must be comma-separated light indices, 'all' or 'none', got {text!r}")
    else:
        indices = list(text)
    for index in indices:
        check_int("shadow-map index (a light index)", index, 0, n_lights - 1)
    return sorted({int(i) for i in indices})


def check_export_size(settings, n_maps, out_dir):
    """Refuse, before rendering, an export whose shadow maps would not fit in memory or on disk.

    The maps are held in memory (float32, ``n_maps x resolution^2 x 4`` bytes, plus one copy
    while they are written) and written twice (``.npy`` and ``.bin``).
    """
    maps = n_maps * settings.shadow_resolution**2 * 4
    need, have = 2 * maps, available_memory()  # the render's own needs are checked by render()
    what = f"{n_maps} shadow map(s) of {settings.shadow_resolution}^2"
    if need > 0.8 * have:
        raise ResourceError(f"exporting {what} needs about {describe_bytes(need)} of memory but only "
                            f"{describe_bytes(have)} are available; export fewer maps (e.g. --shadow-maps 0,5,17) "
                            "or lower the shadow resolution")
    folder = os.path.abspath(os.fspath(out_dir))
    while not os.path.exists(folder):
        folder = os.path.dirname(folder)
    free = shutil.disk_usage(folder).free
    if 2 * maps > free:
        raise ResourceError(f"exporting {what} writes about {describe_bytes(2 * maps)} but {folder} has only "
                            f"{describe_bytes(free)} free")


def export_arrays(result, scene, *, shadow_maps=None):
    """Every exported array of a render, in memory: ``{name: numpy.ndarray}`` (see DESCRIPTIONS).

    Parameters
    ----------
    result : RenderResult
        From :func:`hybridocc.render` of ``scene``.
    scene : Scene
        The scene that was rendered.
    shadow_maps : list of int or None, keyword-only
        Lights whose maps to include; None = :func:`default_shadow_map_indices`.
    """
    settings, camera, lights = result.settings, result.camera, result.lights
    n = len(lights)
    indices = default_shadow_map_indices(lights) if shadow_maps is None else parse_shadow_maps(shadow_maps, n)
    frames = fit_light_frames(lights.directions, scene.bounds, settings.shadow_resolution)
    views, projections, windows = light_view_projection(frames, lights.directions)
    e = np.ascontiguousarray(lights.irradiance, np.float64)
    arrays = {
        "scene_vertices": scene.vertices, "scene_indices": scene.faces, "scene_normals": scene.normals,
        "scene_albedo": scene.albedo,
        "camera_view": camera.view_matrix, "camera_projection": camera.projection_matrix,
        "camera_view_projection": camera.view_projection, "camera_view_to_world": camera.view_to_world,
        "light_directions": lights.directions, "light_irradiance": e,
        "light_luminance": luminance(e),
        "shadow_matrices": frames.matrices, "shadow_view": views, "shadow_projection": projections,
        "shadow_texel_size": frames.texel_size, "shadow_depth_range": frames.depth_range,
        "shadow_windows": windows, "shadow_map_indices": np.asarray(indices, np.int32),
        "shadow_maps": render_shadow_maps(scene, frames, np.asarray(indices, np.int64), fill_rule=settings.fill_rule),
        "noise_texture": noise_texture(size=settings.noise_size, seed=settings.seed),
        "noise_shifts": noise_shifts(n, size=settings.noise_size, seed=settings.seed).astype(np.int32),
        "ssao_kernel": ssao_kernel(settings.ssao_samples, seed=settings.seed),
        "ssao_rotations": dither_rotations(tile=settings.ssao_tile, seed=settings.seed),
        "ssao_filter_taps": filter_taps(settings.ssao_tile),
    }
    if scene.textures:
        arrays.update({"scene_uv": scene.uv, "scene_face_texture": scene.face_texture,
                       "texture_wraps": np.array([[WRAP_MODES[t.wrap_s], WRAP_MODES[t.wrap_t]] for t in scene.textures],
                                                 np.int32)})
        arrays.update({f"texture_{k}": t.image for k, t in enumerate(scene.textures)})
    for layer in output_layers(result):
        arrays[OUTPUT_PREFIX + layer] = result.buffers[layer]
    return {name: np.ascontiguousarray(array) for name, array in arrays.items()}


def output_layers(result):
    """:data:`LAYERS`, then ``uv`` where the render has one (a textured scene)."""
    return LAYERS + (("uv",) if "uv" in result.buffers else ())


def _parameters(result, scene, arrays):
    settings, camera = result.settings, result.camera
    proj = camera.projection_matrix
    radius = float(result.inputs.get("ssao_radius", settings.ssao_radius_for(scene)))
    return {
        "scene": {"name": scene.name, "vertices": int(len(scene.vertices)), "triangles": int(scene.triangle_count),
                  "bounds": scene.bounds.tolist()},
        "camera": {"eye": list(camera.eye), "target": list(camera.target), "up": list(camera.up),
                   "fov_y": camera.fov_y, "near": camera.near, "far": camera.far, "width": camera.width,
                   "height": camera.height, "p00": float(proj[0, 0]), "p11": float(proj[1, 1])},
        "lights": {"count": len(result.lights), "luminance_weights": [float(v) for v in LUMINANCE]},
        "shadow": {"resolution": settings.shadow_resolution, "bias_texels": settings.shadow_bias,
                   "noise_radius": settings.noise_radius, "half_texel_diagonal": 0.5 * math.sqrt(2.0),
                   "fit_margin": FIT_MARGIN, "fill_rule": settings.fill_rule,
                   "map_indices": [int(i) for i in arrays["shadow_map_indices"]]},
        "noise": {"size": settings.noise_size, "seed": settings.seed},
        "ssao": {"samples": settings.ssao_samples, "radius": radius, "bias": DEFAULT_BIAS_FRACTION * radius,
                 "bias_fraction": DEFAULT_BIAS_FRACTION, "tile": settings.ssao_tile,
                 "depth_tolerance": settings.ssao_depth_tolerance, "seed": settings.seed},
    }


def _array_entry(name, array):
    entry = describe_buffer(array)
    entry.update(npy=f"{name}.npy", bin=f"{name}.bin", byte_order="little")
    entry["description"] = (DESCRIPTIONS.get(name) or TEXTURE_DESCRIPTIONS.get(name)
                            or OUTPUT_DESCRIPTIONS.get(name[len(OUTPUT_PREFIX):])
                            or (TEXTURE_DESCRIPTION if name.startswith("texture_") else ""))
    return entry


class _Chunks:
    """A file seen through its ``write`` only: NumPy then writes an array in 16 MiB chunks
    through it, so a full disk or ``ulimit -f`` raises the OSError of that write (ENOSPC,
    EFBIG), where its ``tofile`` path reports only "N requested and M written"; same bytes."""

    def __init__(self, handle):
        self.write = handle.write


def _write_npy(path, array):
    with open(path, "xb") as handle:
        np.save(_Chunks(handle), array, allow_pickle=False)


def _write_bin(path, array):
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
    with open(path, "xb") as handle:
        handle.write(data.reshape(-1).view(np.uint8).data)  # the array's bytes, without a copy


def export(out_dir, scene="default", probe=None, *, settings=None, camera=None, probe_layout="auto",
           shadow_maps=None, metadata=None, progress=None, exposure=DEFAULT_EXPOSURE_EV, **overrides):
    """Render a configuration and write everything a GPU implementation needs into ``out_dir``.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Created with its parents; an earlier run's folder is replaced whole (a user's own
        files in it stay: :func:`hybridocc.formats.manifest.run_folder`).
    scene, probe, settings, camera, probe_layout, progress, **overrides
        As for :func:`hybridocc.render`.
    shadow_maps : list of int, str or None, keyword-only
        Lights whose shadow maps to write: indices, ``"0,5,17"``, ``"all"``, ``"none"``; None =
        the first, the brightest and the last (:func:`default_shadow_map_indices`).
    metadata : dict, optional
        JSON-ready data stored under ``oracle.json``'s ``"metadata"`` key.
    exposure : float or None, keyword-only; EV of ``final.png`` (:func:`hybridocc.io.preview_srgb`)

    Returns
    -------
    dict
        The content of ``oracle.json``.
    """
    resolved = apply_overrides(settings, RenderSettings, overrides)
    indices = parse_shadow_maps(shadow_maps, resolved.lights)  # validate before the render
    check_export_size(resolved, 3 if indices is None else len(indices), out_dir)
    result = render(scene, probe, settings=resolved, camera=camera, probe_layout=probe_layout, progress=progress)
    scene_obj = getattr(result, "scene", None) or get_scene(scene)
    arrays = export_arrays(result, scene_obj, shadow_maps=shadow_maps)
    oracle = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "output_format_version": OUTPUT_FORMAT_VERSION,
        "hybridocc_version": __version__, "settings": asdict(result.settings), "inputs": result.inputs,
        "parameters": _parameters(result, scene_obj, arrays),
        "arrays": {name: _array_entry(name, array) for name, array in arrays.items()},
        "outputs": list(output_layers(result)), "versions": library_versions(),
    }
    if metadata is not None:
        oracle["metadata"] = metadata
    with run_folder(out_dir) as staging:
        for name, array in arrays.items():
            _write_npy(staging.path(f"{name}.npy"), array)
            _write_bin(staging.path(f"{name}.bin"), array)
        stage_render(staging, result, exposure=exposure)
        write_json(staging.path(ORACLE_NAME), oracle)
    return oracle


# --------------------------------------------------------------------------------------------
# Reading an export back
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Export:
    """An export directory read back: ``path``, ``meta`` (the content of oracle.json).

    ``export[name]`` (or :meth:`array`) loads an array from its .npy file, checking dtype and
    shape against the index; :meth:`array` with ``source="bin"`` reads the raw .bin instead.
    The properties rebuild hybridocc objects from the files alone: ``settings``, ``camera``,
    ``scene``, ``lights``, ``frames``; ``outputs`` holds every stage output.
    """

    path: Path
    meta: dict

    @property
    def names(self):
        """Names of the exported arrays."""
        return list(self.meta["arrays"])

    def _entry(self, name):
        try:
            return self.meta["arrays"][name]
        except KeyError:
            raise ParameterError(f"{self.path}: no exported array {name!r} (have: {', '.join(self.names)})") from None

    def array(self, name, *, source="npy"):
        """The array ``name`` from its ``.npy`` (default) or raw little-endian ``.bin`` file."""
        if source not in ("npy", "bin"):
            raise ParameterError(f"source must be 'npy' or 'bin', got {source!r}")
        entry = self._entry(name)
        file = self.path / entry[source]
        try:
            if source == "npy":
                array = np.load(file, allow_pickle=False)
            else:
                array = np.fromfile(file, dtype=np.dtype(entry["dtype"]).newbyteorder("<"))
                array = array.reshape(entry["shape"]).astype(entry["dtype"])
        except (OSError, ValueError) as exc:
            raise InputFileError(f"{file}: cannot read ({exc})") from None
        if array.dtype.name != entry["dtype"] or list(array.shape) != entry["shape"]:
            raise InputFileError(f"{file}: holds {array.dtype} {array.shape}, the index says "
                                 f"{entry['dtype']} {tuple(entry['shape'])}")
        return array

    def __getitem__(self, name):
        return self.array(name)

    def verify(self):
        """Check every .npy and .bin against the SHA-256 of the index, and that ``buffers.exr`` and
        ``manifest.json`` beside it are this export's (their layers' digests are those of the
        exported outputs, not another run's); InputFileError if anything differs."""
        for name, entry in self.meta["arrays"].items():
            for source in ("npy", "bin"):
                if buffer_digest(self.array(name, source=source)) != entry["sha256"]:
                    raise InputFileError(f"{self.path / entry[source]}: SHA-256 differs from {ORACLE_NAME}")
        expected = {layer: self.meta["arrays"][OUTPUT_PREFIX + layer]["sha256"] for layer in self.meta["outputs"]
                    if OUTPUT_PREFIX + layer in self.meta["arrays"]}
        manifest = read_json(self.path / MANIFEST_NAME)
        layers = read_exr(self.path / EXR_NAME)
        for layer, digest in expected.items():
            recorded = manifest.get("buffers", {}).get(layer, {}).get("sha256") if isinstance(manifest, dict) else None
            if layer not in layers or buffer_digest(layers[layer]) != digest or recorded != digest:
                raise InputFileError(f"{self.path}: {EXR_NAME} / {MANIFEST_NAME} are not this export's (layer {layer!r} "
                                     "differs from the exported output): the folder mixes two runs")

    @property
    def parameters(self):
        return self.meta["parameters"]

    @property
    def settings(self):
        return RenderSettings(**self.meta["settings"])

    @property
    def camera(self):
        return Camera.from_dict(self.parameters["camera"])

    @property
    def scene(self):

        textured = {}
        if "scene_uv" in self.meta["arrays"]:
            names = {v: k for k, v in WRAP_MODES.items()}
            wraps = self["texture_wraps"]
            textured = dict(uv=self["scene_uv"], face_texture=self["scene_face_texture"],
                            textures=tuple(Texture(self[f"texture_{k}"], names[int(s)], names[int(t)])
                                           for k, (s, t) in enumerate(wraps)))
        return Scene(self["scene_vertices"], self["scene_indices"], self["scene_normals"], self["scene_albedo"],
                     self.parameters["scene"]["name"], **textured)

    @property
    def lights(self):
        return Lights(self["light_directions"], self["light_irradiance"])

    @property
    def frames(self):
        return ShadowFrames(self["shadow_matrices"], self["shadow_texel_size"], self["shadow_depth_range"],
                            int(self.parameters["shadow"]["resolution"]))

    @property
    def outputs(self):
        """``{layer: array}`` of every stage output."""
        return {layer: self[OUTPUT_PREFIX + layer] for layer in self.meta["outputs"]}


def load_export(path):
    """Read an export directory's ``oracle.json``; returns an :class:`Export`.

    Raises InputFileError when the directory or its index is missing, or was written in
    another format version.
    """
    path = Path(path)
    meta = read_json(path / ORACLE_NAME)
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise InputFileError(f"{path / ORACLE_NAME}: not a {FORMAT} version {FORMAT_VERSION} index "
                             f"(format {meta.get('format')!r}, version {meta.get('format_version')!r})")
    return Export(path, meta)
