"""Planning a sweep: points -> entries, each with its method, settings, described inputs and the
key of :mod:`hybridocc.formats.store` (docs/sweep.md, "Keys").
"""
import json
import math
import os
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from .._validate import check_text
from ..animation.builtin import BUILTIN_ANIMATIONS
from ..animation.render import get_animation
from ..errors import HybridoccError, ParameterError
from ..formats.export import parse_shadow_maps
from ..formats.store import PARAMETER_ALIASES, entry_key
from ..io import check_input_file
from ..io.digest import json_default
from ..inputs import resolve_probe
from ..model.camera import frame_bounds
from ..model.probe import uniform_probe
from ..pipeline import OUTPUT_FORMAT_VERSION, RenderSettings, estimate_memory
from ..scenes import BUILTIN_SCENES, get_scene
from ..stages.supersample import supersample_camera
from ..truth.render import TruthSettings
from .spec import METHODS, render_fields, truth_fields


#: probe width of the named probe ``uniform`` (``uniform:R`` = radiance R)
UNIFORM_PROBE_WIDTH = 256


#: settings that change no output bit: left out of keys and parameters
_PERFORMANCE_ONLY = ("shadow_batch_size", "ray_batch")


#: TruthSettings fields that a truth level does not read (left at their defaults)
_TRUTH_UNUSED = {"probe": ("lights",), "lights": ("samples", "repeats", "tolerance", "max_samples", "seed")}


#: the probe files a sweep reads (those of hybridocc render --probe)
PROBE_FORMATS = ".exr, .hdr/.pic, .pfm"


#: peak bytes per pixel of a truth, an upper estimate: measured 290 B at 1024 x 768, 187 B at
#: 2048 x 1536 (level probe; 134 B at level lights) over a warm process, fixed costs included
TRUTH_BYTES_PER_PIXEL = 300


#: bytes per ray of a truth's ray batch (origins, directions, hits, weights), an upper estimate
TRUTH_BYTES_PER_RAY = 64


#: seconds of one core per unit of an entry's work, for :func:`entry_cost` (fitted to entries at
#: 320 x 240 -- default and fins scenes, 32 to 512 lights, 512^2 and 1024^2 maps, truths of both
#: levels -- on the 2-core VM of docs/sweep.md with one Numba thread, to within about 30 %):
#: per pixel of the sample grid (rasterising, SSAO filter, combining, writing)
COST_PER_PIXEL = 1.0e-6
#: per pixel and light (the global pass's shadow lookups)
COST_PER_PIXEL_LIGHT = 0.8e-8
#: per pixel and SSAO sample
COST_PER_AO_SAMPLE = 7e-9
#: per shadow-map texel and light (clearing, rendering into and reading a map)
COST_PER_MAP_TEXEL = 9e-9
#: per triangle and light (rasterising the scene into a shadow map)
COST_PER_LIGHT_TRIANGLE = 3.6e-8
#: per ray of a truth (Embree, shading)
COST_PER_RAY = 1.4e-7
#: per triangle of a truth's scene (building its ray-casting structure)
COST_PER_BVH_TRIANGLE = 1.2e-6


@dataclass(frozen=True)
class Plan:
    """``tasks`` (one per unique key, in spec order), ``keys`` (the key of each spec point),
    ``needs`` (per task, ``(memory, disk)``: the bytes it needs at its peak and writes beyond a
    render's files, by :func:`entry_needs`) and ``costs`` (per task, its estimated seconds on one
    core, by :func:`entry_cost`: what :func:`order_largest_first` sorts by)."""

    tasks: tuple
    keys: tuple
    needs: tuple = ()
    costs: tuple = ()


class _Resolver:
    """Loads each scene, animation and probe once while planning."""

    def __init__(self, base_dir):
        self.base_dir = base_dir
        self._scenes, self._animations, self._probes = {}, {}, {}

    def spec_file(self, text, what, missing):
        """``text`` as an absolute path against the spec's directory, if it names a regular file;
        ParameterError ``missing`` where nothing is there; a folder, a FIFO or a device is named
        as such (a FIFO would hang the loader)."""
        path = Path(self.base_dir, text)
        if not path.exists():
            raise ParameterError(missing)
        check_input_file(path, what)
        return os.fspath(path.absolute())

    def source(self, text):
        """A built-in name as is; a path made absolute against the spec's directory."""
        if text in BUILTIN_SCENES or text in BUILTIN_ANIMATIONS:
            return text
        return self.spec_file(text, "scene file",
                              f"scene {text!r} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}), a built-in "
                              f"animation ({', '.join(BUILTIN_ANIMATIONS)}) nor a mesh file")

    def scene(self, source, crease_angle):
        if (source, crease_angle) not in self._scenes:
            self._scenes[source, crease_angle] = get_scene(source, crease_angle=crease_angle)
        return self._scenes[source, crease_angle]

    def animation(self, name):
        if name not in self._animations:
            self._animations[name] = get_animation(name)
        return self._animations[name]

    def probe_source(self, text, layout):
        if text == "default" or text == "uniform" or text.startswith("uniform:"):
            return text
        return self.spec_file(text, "probe file", f"probe {text!r} is neither 'default', 'uniform[:RADIANCE]' nor a "
                                                  f"probe file ({PROBE_FORMATS}) in {self.base_dir}")

    def probe(self, source, layout):
        if (source, layout) not in self._probes:
            self._probes[(source, layout)] = resolve_probe_source(source, layout)
        return self._probes[(source, layout)]


def resolve_probe_source(source, layout="auto"):
    """``(Probe or None, description)`` of a probe source: ``default``, ``uniform[:R]`` or a path."""

    if source == "default":
        return resolve_probe(None)
    if source == "uniform" or source.startswith("uniform:"):
        text = source.partition(":")[2] or "1.0"
        try:
            radiance = float(text)
        except ValueError:
            raise ParameterError(f"probe {source!r}: the radiance after 'uniform:' must be a number") from None
        return resolve_probe(uniform_probe(radiance, width=UNIFORM_PROBE_WIDTH))
    return resolve_probe(source, layout)


def _text(point, name, default):
    return check_text(name, point.get(name, default))


#: settings fields that hold a float: a spec's ``ssao_radius = 1`` is ``1.0`` (one key for one render)
_FLOAT_FIELDS = {f.name for cls in (RenderSettings, TruthSettings) for f in fields(cls) if "float" in str(f.type)}


def _settings_values(point, names):
    values = {}
    for name, value in point.items():
        name = PARAMETER_ALIASES.get(name, name)
        if name in names:
            if name in _FLOAT_FIELDS and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)  # canonical JSON tells 1 from 1.0: the key must not
            values[name] = value
    if "size" in point:
        size = point["size"]
        if not (isinstance(size, list) and len(size) == 2):
            raise ParameterError(f"size must be [width, height], got {size!r}")
        if "width" in point or "height" in point:
            raise ParameterError("give size or width/height, not both")
        values["width"], values["height"] = size
    return values


_SHOWN = ("scene", "probe", "frame", "level", "lights", "shadow_res", "shadow_resolution", "ssao_samples", "seed",
          "width", "height", "size", "samples")


def describe_point(point):
    """A short description of a point or of an entry's parameters (the usual axes, then the rest of a point)."""
    shown = [k for k in _SHOWN if point.get(k) is not None]
    if "shadow_resolution" not in point:  # a spec point, not an entry's full parameters: show all it gives
        shown += [k for k in point if k not in _SHOWN and k != "method"]
    return ", ".join(f"{k}={point[k]}" for k in shown)


def entry_needs(method, settings, scene, camera, shadow_maps=None):
    """``(memory, disk)``: the bytes an entry needs at its peak and the bytes of shadow maps an
    export writes, by the rules the entry points refuse with -- :func:`hybridocc.render`'s
    :func:`~hybridocc.pipeline.estimate_memory` of its sample grid, for an export the larger of
    that and the maps held while written
    (:func:`hybridocc.formats.export.check_export_size`), for a truth
    :data:`TRUTH_BYTES_PER_PIXEL` per pixel plus its ray batch."""
    if method == "truth":
        memory = (camera.width * camera.height * TRUTH_BYTES_PER_PIXEL + settings.ray_batch * TRUTH_BYTES_PER_RAY
                  + 64 * 2**20)
        return memory, 0
    memory = estimate_memory(settings, scene, supersample_camera(camera, settings.supersample))
    if method != "export":
        return memory, 0
    maps = (3 if shadow_maps is None else len(shadow_maps)) * settings.shadow_resolution**2 * 4
    return max(memory, 2 * maps), 2 * maps  # held with one copy while written; written as .npy and .bin


def entry_cost(entry, triangles=0):
    """Estimated seconds of one core for a planned entry (``{"key", "inputs", "task", ...}``,
    a :attr:`Plan.tasks` item) whose scene has ``triangles`` triangles: a render or export
    ``S^2 P (COST_PER_PIXEL + L COST_PER_PIXEL_LIGHT + K COST_PER_AO_SAMPLE) + L (R^2
    COST_PER_MAP_TEXEL + T COST_PER_LIGHT_TRIANGLE)`` for P pixels, supersampling S, L lights,
    K SSAO samples, R^2 shadow maps and T triangles; a truth ``P COST_PER_PIXEL + T
    COST_PER_BVH_TRIANGLE`` plus ``COST_PER_RAY`` per ray: P L rays at level ``lights``, P x
    samples x repeats at level ``probe`` (a ``tolerance`` may double the samples: the estimate is
    of the first round).  For ordering entries, not a promise: the constants are fitted on one
    machine (see :data:`COST_PER_PIXEL`)."""
    task, camera = entry["task"], entry["inputs"]["camera"]
    settings, pixels = task["settings"], int(camera["width"]) * int(camera["height"])
    if task["method"] == "truth":
        per_pixel = settings["lights"] if settings["level"] == "lights" else settings["samples"] * settings["repeats"]
        rays = pixels * per_pixel
        return pixels * COST_PER_PIXEL + triangles * COST_PER_BVH_TRIANGLE + rays * COST_PER_RAY
    lights, samples = settings["lights"], pixels * settings.get("supersample", 1) ** 2
    return (samples * (COST_PER_PIXEL + lights * COST_PER_PIXEL_LIGHT + settings["ssao_samples"] * COST_PER_AO_SAMPLE)
            + lights * (settings["shadow_resolution"] ** 2 * COST_PER_MAP_TEXEL + triangles * COST_PER_LIGHT_TRIANGLE))


def order_largest_first(tasks, costs=None):
    """``tasks`` (planned entries, :attr:`Plan.tasks` items) as a new list, the largest estimated
    cost first, entries of equal cost in their given order.

    ``costs`` : mapping key -> estimated seconds (``dict(zip(keys, plan.costs))`` over the
    plan's tasks, :func:`entry_cost` with each scene's triangle count); None, or a key it lacks:
    :func:`entry_cost` of the task without its triangles.

    Largest first, so that the last entries to start are the shortest and no worker sits idle
    while another finishes a long one (longest processing time first: with exact times, within
    4/3 of the best makespan, Graham 1969; these are estimates)."""
    costs = {} if costs is None else costs
    cost = [costs[t["key"]] if t["key"] in costs else entry_cost(t) for t in tasks]
    order = sorted(range(len(tasks)), key=lambda i: -cost[i])  # stable: ties keep their order
    return [tasks[i] for i in order]


def plan(spec):
    """The entries of ``spec``: validates every point (settings, scenes, probes, frames) and
    computes its key.  Points with the same key (e.g. truths that differ only in a setting the
    truth does not read) become one entry.  Raises a HybridoccError naming the first bad point."""

    resolver = _Resolver(spec.base_dir)
    tasks, keys, needs, costs, seen = [], [], [], [], set()
    for number, point in enumerate(spec.points, 1):
        where = f"entry {number} ({describe_point(point)})"
        try:
            method = _text(point, "method", "render")
            if method not in METHODS:
                raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
            scene_text = _text(point, "scene", "default")
            probe_text = _text(point, "probe", "default")
            layout = _text(point, "probe_layout", "auto")
            scene_source = resolver.source(scene_text)
            probe_source = resolver.probe_source(probe_text, layout)
            if method == "truth":
                values = _settings_values(point, truth_fields())
                level = values.get("level", TruthSettings.level)
                for name in _TRUTH_UNUSED.get(level, ()):
                    values.pop(name, None)
                settings = TruthSettings(**values)
            else:
                settings = RenderSettings(**_settings_values(point, render_fields()))
            frame = point.get("frame")
            if scene_source in BUILTIN_ANIMATIONS:
                if frame is None:
                    raise ParameterError(f"scene {scene_source!r} is an animation: give the frame")
                animation = resolver.animation(scene_source)
                (frame,) = animation.frame_indices([frame])
                scene = animation.frame(frame)
                union = animation.bounds(None)
                camera = frame_bounds(union, settings.width, settings.height)
                if method != "truth" and settings.ssao_radius is None:
                    d = union[1] - union[0]

                    settings = replace(settings, ssao_radius=float(0.03 * math.sqrt(float(d @ d))))
            elif frame is not None:
                raise ParameterError(f"scene {scene_text!r} is not an animation: it has no frame")
            else:
                scene = resolver.scene(scene_source, settings.crease_angle)
                camera = frame_bounds(scene.bounds, settings.width, settings.height)
            _, probe_info = resolver.probe(probe_source, layout)
            shadow_maps = point.get("shadow_maps")
            if method == "export":
                shadow_maps = parse_shadow_maps(shadow_maps, settings.lights)
            elif shadow_maps is not None:
                raise ParameterError("shadow_maps applies to method export only")
        except HybridoccError as exc:
            raise type(exc)(f"{where}: {exc}") from None
        except TypeError as exc:  # a value of the wrong type for a settings field
            raise ParameterError(f"{where}: {exc}") from None
        settings_dict = {k: v for k, v in asdict(settings).items() if k not in _PERFORMANCE_ONLY}
        if method == "truth":
            for name in _TRUTH_UNUSED.get(settings.level, ()):
                settings_dict.pop(name)
        inputs = {"method": method, "output_format_version": OUTPUT_FORMAT_VERSION, "settings": settings_dict,
                  "scene": {"geometry_sha256": scene.digest()},
                  "probe": {"radiance_sha256": probe_info["radiance_sha256"], "layout": probe_info["layout"]},
                  "camera": camera.to_dict()}
        if method == "export":
            inputs["shadow_maps"] = shadow_maps
        inputs = _json_round_trip(inputs)
        key = entry_key(inputs)
        keys.append(key)
        if key in seen:
            continue
        seen.add(key)
        parameters = {"method": method, "scene": scene_text, "probe": probe_text, "probe_layout": layout,
                      "frame": frame, **settings_dict}
        if method == "export":
            parameters["shadow_maps"] = shadow_maps
        task = {"method": method, "scene": scene_source, "frame": frame, "probe": probe_source,
                "probe_layout": layout, "settings": asdict(settings), "shadow_maps": shadow_maps}
        tasks.append(_json_round_trip({"key": key, "inputs": inputs, "parameters": parameters, "task": task}))
        needs.append(entry_needs(method, settings, scene, camera, shadow_maps))
        costs.append(entry_cost(tasks[-1], scene.triangle_count))
    return Plan(tuple(tasks), tuple(keys), tuple(needs), tuple(costs))


def _json_round_trip(obj):
    """``obj`` as it reads back from JSON (numpy scalars become Python numbers, tuples lists)."""
    return json.loads(json.dumps(obj, default=json_default, allow_nan=False))
