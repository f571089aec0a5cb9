"""Rendering an animation: the probe sampled once, every frame rendered from scratch with one camera."""
import time
from dataclasses import replace

from ..errors import InputFileError, ParameterError
from ..io import file_digest
from ..model.camera import Camera, frame_bounds
from ..model.camera_spec import CameraSpec
from ..model.scene import DEFAULT_CREASE_ANGLE, load_scene
from ..inputs import apply_overrides, read_probe, resolve_camera, resolve_lights
from ..pipeline import RenderSettings, render
from .builtin import get_animation
from .sequences import SEQUENCE_CREASE_ANGLE
from .model import Animation, bounds_diagonal


def frame_from_inputs(inputs):
    """The Scene of an animation frame from a frame manifest's ``inputs`` (for re-rendering).

    A frame of a built-in animation (``inputs["animation"]["source"]`` = ``builtin:NAME``) is
    rebuilt from its name, fps and frame index; a mesh-sequence frame is its recorded file.

    Raises
    ------
    InputFileError
        The frame was made from in-memory objects, or its file is missing.
    """
    info = inputs.get("animation") if isinstance(inputs, dict) else None
    if not isinstance(info, dict):
        raise InputFileError("not an animation frame (no inputs.animation)")
    if info.get("file"):
        return load_scene(info["file"], crease_angle=SEQUENCE_CREASE_ANGLE)
    source = info.get("source") or ""
    if source.startswith("builtin:"):
        return get_animation(source.removeprefix("builtin:"), fps=info["fps"]).frame(int(info["frame"]))
    raise InputFileError(f"frame {info.get('frame')} of animation {info.get('name')!r} was made from in-memory "
                         "objects; it cannot be rebuilt")


def animation_camera(animation, frames=None, *, width=640, height=480):
    """The default camera of an animation: :func:`~hybridocc.model.camera.frame_bounds` of the union
    of the bounding boxes of ``frames`` (see :meth:`Animation.frame_indices`)."""
    if not isinstance(animation, Animation):
        raise ParameterError(f"animation must be a hybridocc Animation, got {type(animation).__name__}")
    return frame_bounds(animation.bounds(frames), width, height)


def iter_render_animation(animation, probe=None, *, frames=None, settings=None, camera=None, light_list=None,
                          probe_layout="auto", progress=None, **overrides):
    """Render the frames of ``animation`` one at a time; return an iterator of RenderResult.

    Everything is validated and the light list sampled (once) before this returns; the
    frames are rendered lazily as the iterator is consumed, each by
    :func:`hybridocc.pipeline.render` with the same lights, camera and settings and nothing
    else carried over.

    Parameters
    ----------
    animation : Animation or str
        An Animation, or anything :func:`get_animation` takes.
    probe : Probe, str or None
        The light probe (None: the built-in default), sampled once into
        ``settings.lights`` lights and, with ``settings.background``, shown behind every frame.
        With ``light_list`` it is not sampled, only shown (a background then needs it).
    frames : int, sequence of int or None, keyword-only
        See :meth:`Animation.frame_indices`.
    settings : RenderSettings, keyword-only; keyword ``overrides`` replace its fields.
        ``ssao_radius=None`` is resolved once, to 3% of the union bounding box's diagonal.
    camera : Camera, keyword-only
        Default: :func:`animation_camera` of ``frames`` at the settings' size.
    light_list : Lights, keyword-only
        Use these lights instead of sampling the probe.
    probe_layout : {"auto", "latlong", "angular"}, keyword-only; layout of a probe given as a path
    progress : callable(stage: str, done: int, total: int), keyword-only
        Called with stage ``"frames"`` after each frame and with the render's own stages
        (``"shadow maps + global pass"``, per frame from 0).

    Returns
    -------
    iterator of RenderResult
        In ``frames`` order.  Each result's ``inputs["animation"]`` holds ``name``,
        ``frame``, ``time_s``, ``fps``, ``position`` (0-based place in this run) and
        ``count``; ``inputs["probe"]`` describes the probe the lights came from; its
        ``timings["pose"]`` is the time spent evaluating the frame's Scene.
    """
    animation = get_animation(animation) if not isinstance(animation, Animation) else animation
    settings = apply_overrides(settings, RenderSettings, overrides)
    indices = animation.frame_indices(frames)
    if camera is not None and not isinstance(camera, (Camera, CameraSpec)):
        raise ParameterError(f"camera must be a hybridocc.Camera, got {type(camera).__name__}")
    if progress is not None and not callable(progress):
        raise ParameterError("progress must be callable or None")
    # the only per-animation precomputation: the probe sampled into lights, once
    # the probe is read once: sampled here, and shown by every frame with a background (handed
    # over unturned, as a Probe: each render turns it, without reading or copying it)
    read = None
    if light_list is None or (settings.background and probe is not None):
        read = read_probe(probe, probe_layout)
    _, lights, probe_info = resolve_lights(probe, light_list, settings.lights, probe_layout,
                                           rotation=settings.probe_rotation, background=settings.background,
                                           read=read)
    shown = read[0] if settings.background else None
    sources = getattr(animation, "sources", None)
    if sources is not None:  # mesh files: loaded smooth (SEQUENCE_CREASE_ANGLE), as the settings record
        if settings.crease_angle not in (DEFAULT_CREASE_ANGLE, SEQUENCE_CREASE_ANGLE):
            raise ParameterError(f"a mesh sequence is loaded with crease_angle {SEQUENCE_CREASE_ANGLE} (smooth, so "
                                 f"vertices correspond across frames); got {settings.crease_angle}")
        settings = replace(settings, crease_angle=SEQUENCE_CREASE_ANGLE)
    if not isinstance(camera, Camera) or settings.ssao_radius is None:
        union = animation.bounds(indices)  # evaluates (and validates) every pose
        if not isinstance(camera, Camera):  # None or a CameraSpec: resolved for the union of the poses
            first = sources[indices[0]] if sources is not None else None
            camera, settings = resolve_camera(camera, settings, union, first)
        if settings.ssao_radius is None:
            settings = replace(settings, ssao_radius=0.03 * bounds_diagonal(union))

    def frames_iter():
        for position, k in enumerate(indices):
            clock = time.perf_counter()
            scene = animation.frame(k)
            pose_s = time.perf_counter() - clock
            result = render(scene, shown, light_list=lights, camera=camera, settings=settings, progress=progress)
            result.timings = {"pose": pose_s, **result.timings}
            result.inputs["probe"] = dict(probe_info)
            info = {"name": animation.name, "source": getattr(animation, "source", None), "frame": k,
                    "time_s": animation.time(k), "fps": animation.fps, "position": position, "count": len(indices)}
            if sources is not None and sources[k] is not None:
                # the frame IS that file: record it as render(path) would, so `render --verify` can redo it
                info["file"] = sources[k]
                result.inputs["scene"].update(source=sources[k], file_sha256=file_digest(sources[k]))
            result.inputs["animation"] = info
            if progress is not None:
                progress("frames", position + 1, len(indices))
            yield result

    return frames_iter()


def render_animation(animation, probe=None, *, frames=None, settings=None, camera=None, light_list=None,
                     probe_layout="auto", progress=None, **overrides):
    """Render the frames of ``animation``; a list of RenderResult (see :func:`iter_render_animation`).

    Holds every frame's buffers in memory: use :func:`iter_render_animation` with
    :func:`write_animation` for long animations.
    """
    return list(iter_render_animation(animation, probe, frames=frames, settings=settings, camera=camera,
                                      light_list=light_list, probe_layout=probe_layout, progress=progress,
                                      **overrides))
