"""Input resolution: from what a caller names (a scene name or file, a probe path, a light list,
a camera, keyword overrides) to the objects a render, a truth, an animation or a sweep uses.

Every entry point resolves its inputs here, by one rule each, so that ``render``,
``render_truth``, ``render_animation``, ``export`` and the sweep describe the same inputs in
the same words in their manifests.
"""
import os
import time
from dataclasses import fields, replace

import numpy as np

from ._validate import check_path
from .errors import ParameterError
from .io import file_digest
from .model.camera import Camera, frame_bounds
from .model.camera_spec import CameraSpec
from .model.lights import Lights
from .stages.sampling import sample_probe
from .model.probe import Probe, default_probe, load_probe
from .model.scene import DEFAULT_CREASE_ANGLE, Scene
from .scenes import BUILTIN_SCENES, get_scene


def resolve_scene(scene, crease_angle=DEFAULT_CREASE_ANGLE):
    """``(Scene, description)`` from a Scene, a built-in name or a mesh path (loaded with
    ``crease_angle``); a textured scene's description also records ``textures_sha256``
    (:meth:`~hybridocc.model.scene.Scene.texture_digest`)."""
    if isinstance(scene, Scene):
        info = {"source": "array"}
    elif str(scene) in BUILTIN_SCENES:
        info = {"source": f"builtin:{scene}"}
    else:
        info = {"source": check_path("scene (a Scene, a built-in name or a mesh file path)", scene)}
    resolved = get_scene(scene, crease_angle=crease_angle)
    if not info["source"].startswith(("array", "builtin:")):
        info["file_sha256"] = file_digest(info["source"])
        info["absolute_path"] = os.path.abspath(info["source"])
    info.update(name=resolved.name, triangles=int(resolved.triangle_count), vertices=int(len(resolved.vertices)),
                geometry_sha256=resolved.digest())
    if resolved.textures:  # the images alone too: a changed texture file is named as such, not as geometry
        info["textures_sha256"] = resolved.texture_digest()
    return resolved, info


def read_probe(probe, layout="auto"):
    """``(Probe, description)`` from None (the built-in default), a Probe, or an EXR / RGBE /
    PFM path (read with ``layout``), not turned; the description names the source only
    (:func:`turn_probe` completes it)."""
    if probe is None:
        return default_probe(), {"source": "builtin:default"}
    if isinstance(probe, Probe):
        return probe, {"source": "array"}
    if isinstance(probe, (str, os.PathLike)):
        return load_probe(probe, layout=layout), {"source": os.fspath(probe), "file_sha256": file_digest(probe),
                                                  "absolute_path": os.path.abspath(probe)}
    raise ParameterError(f"probe must be a hybridocc.Probe, a probe file path or None, got {type(probe).__name__}"
                         + (" (wrap an array in hybridocc.Probe(radiance, layout))" if isinstance(probe, np.ndarray) else ""))


def turn_probe(read, rotation=0.0):
    """``(Probe, description)`` of a :func:`read_probe` pair turned by a further ``rotation``
    degrees about +Y; the description gains the layout, shape, radiance digest and the probe's
    total ``rotation_deg``."""
    resolved, info = read
    digest = resolved.radiance_digest()  # kept by the probe, so every turned copy shares it
    if rotation:
        resolved = resolved.rotated(rotation)
    return resolved, dict(info, layout=resolved.layout, shape=list(resolved.radiance.shape), radiance_sha256=digest,
                          rotation_deg=resolved.rotation)


def resolve_probe(probe, layout="auto", rotation=0.0):
    """``(Probe, description)`` from None (the built-in default), a Probe, or an EXR / RGBE /
    PFM path (read with ``layout``), turned by a further ``rotation`` degrees about +Y; the
    description records the probe's total ``rotation_deg``."""
    return turn_probe(read_probe(probe, layout), rotation)


def resolve_lights(probe, light_list, n_lights, layout="auto", *, sample=True, rotation=0.0, background=False,
                   read=None):
    """``(probe, lights, description)``: the one rule for where a render's lights come from.

    An explicit ``light_list`` (a :class:`Lights`) is used as it is, and the probe is not read
    (returned as None) -- unless a ``background`` layer is asked for: then the probe is still
    resolved and turned, only to be shown (its description under ``background_probe``), and
    it must be given (None: ParameterError, nothing to show).  Otherwise the probe is resolved
    (:func:`resolve_probe`) and, when ``sample`` is true, sampled into ``n_lights`` lights
    (``sample=False`` -- the truth's level "probe" -- returns the probe and lights None).
    ``rotation`` turns the probe (degrees about +Y) before it is sampled or shown.  ``read``:
    the probe's :func:`read_probe` pair, when the caller has read it already.
    """
    if light_list is not None and sample:
        if not isinstance(light_list, Lights):
            raise ParameterError(f"light_list must be a hybridocc.Lights, got {type(light_list).__name__}")
        if not background:
            return None, light_list, {"source": "explicit light list"}
        if probe is None:
            raise ParameterError("background needs a probe to show; with an explicit light list, give the probe too")
        shown, info = turn_probe(read or read_probe(probe, layout), rotation)
        return shown, light_list, {"source": "explicit light list", "background_probe": info}
    probe, info = turn_probe(read or read_probe(probe, layout), rotation)
    return probe, (sample_probe(probe, n_lights) if sample else None), info


def resolve_camera(camera, settings, bounds, source=None):
    """``(Camera, settings)``: the one rule for a render's camera and image size.

    None frames ``bounds`` at the settings' size; a :class:`CameraSpec` is resolved at that
    size (:meth:`CameraSpec.resolve`; ``source`` is the scene file, for ``gltf``).  A given
    :class:`Camera` carries its own size: the settings' width and height must equal it or be
    left at their defaults, and the returned settings hold the camera's size (so the manifest
    records the image size that was rendered); any other pair is a ParameterError.
    """
    if camera is None:
        return frame_bounds(bounds, settings.width, settings.height), settings
    if isinstance(camera, CameraSpec):
        return camera.resolve(bounds, settings.width, settings.height, source=source), settings
    if not isinstance(camera, Camera):
        raise ParameterError(f"camera must be a hybridocc.Camera, got {type(camera).__name__}")
    asked, default = (settings.width, settings.height), (type(settings)().width, type(settings)().height)
    if asked != (camera.width, camera.height):
        if asked != default:
            raise ParameterError(f"the camera is {camera.width} x {camera.height} but width, height ask for "
                                 f"{asked[0]} x {asked[1]}; pass the camera's size or camera.with_size(...)")
        settings = replace(settings, width=camera.width, height=camera.height)
    return camera, settings


def resolve_view(scene, camera, settings):
    """``(Scene, inputs, Camera, settings)``: the resolved scene, ``{"scene": description}``,
    the camera and settings of :func:`resolve_camera`."""
    scene, scene_info = resolve_scene(scene, getattr(settings, "crease_angle", DEFAULT_CREASE_ANGLE))
    camera, settings = resolve_camera(camera, settings, scene.bounds, scene_info["source"])
    return scene, {"scene": scene_info}, camera, settings


def apply_overrides(settings, settings_class, overrides):
    """``settings`` (default ``settings_class()``) with keyword ``overrides`` replacing fields."""
    if settings is not None and not isinstance(settings, settings_class):
        raise ParameterError(f"settings must be a hybridocc.{settings_class.__name__}, got {type(settings).__name__}")
    known = {f.name for f in fields(settings_class)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(f"unknown {settings_class.__name__} parameter(s) {', '.join(unknown)}; "
                             f"known: {', '.join(sorted(known))}")
    return replace(settings or settings_class(), **overrides)


# --------------------------------------------------------------------------------------------
# shared by every entry point: memory, timing, a result's repr
# --------------------------------------------------------------------------------------------

def available_memory():
    """Bytes of memory available to this process (MemAvailable, else physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def describe_bytes(n):
    """A byte count with the precision it needs: ``64.0 GiB``, ``8.0 KiB``, ``1000 bytes`` (a
    message that said "0.0 GiB" on both sides of a comparison said nothing)."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def stopwatch(timings):
    """A ``lap(stage)`` function recording into ``timings`` the seconds since the previous lap."""
    clock = [time.perf_counter()]

    def lap(stage):
        now = time.perf_counter()
        timings[stage] = now - clock[0]
        clock[0] = now

    return lap


def result_repr(result):
    """``Name(WxH, buffers=[...], lights=N, total=S s)``: a short repr of a render-like result."""
    total = sum(v for k, v in result.timings.items() if "." not in k)
    lights = "None" if result.lights is None else len(result.lights)
    return (f"{type(result).__name__}({result.camera.width}x{result.camera.height}, buffers={list(result.buffers)}, "
            f"lights={lights}, total={total:.2f} s)")
