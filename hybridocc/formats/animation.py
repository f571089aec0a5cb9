"""The directory of an animation: ``frame_KKKK/`` render directories, ``preview.gif`` and
``animation.json`` (docs/animation.md), published whole when the last frame is written."""
import os
import tempfile
from dataclasses import asdict

import numpy as np
from PIL import Image

from .._validate import check_real
from ..animation.model import DEFAULT_FPS, check_fps
from ..errors import InputFileError, ParameterError
from ..io import DEFAULT_EXPOSURE_EV, auto_exposure, buffer_digest, preview_description, tonemap_srgb, write_json
from ..pipeline import OUTPUT_FORMAT_VERSION, RenderResult
from .manifest import (ANIMATION_MANIFEST_NAME, FRAME_DIR_FORMAT, PREVIEW_NAME, library_versions, lights_manifest,
                       run_folder)
from .render import preview_image, preview_radiance, stage_render

__all__ = ["FRAME_DIR_FORMAT", "PREVIEW_NAME", "ANIMATION_MANIFEST_NAME", "PREVIEWS", "MAX_PREVIEW_FRAMES",
           "preview_step", "write_animation"]




PREVIEWS = ("gif", "none")
#: most frames in preview.gif: a longer animation shows every k-th frame, k = ceil(n / this),
#: so the GIF writer's memory (it holds its frames until it writes) does not grow with n
MAX_PREVIEW_FRAMES = 120


def _frame_seconds(timings):
    return float(sum(v for k, v in timings.items() if "." not in k))  # "global.*" are parts of "global"


def check_out_dir(out_dir):
    """``out_dir`` as a str, refused when it exists and is not a directory."""
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputFileError(f"{out_dir}: output directory path exists and is not a directory")
    return out_dir


def write_animation(results, out_dir, *, preview="gif", fps=None, exposure=DEFAULT_EXPOSURE_EV):
    """Write rendered frames as they come, then the preview and the animation manifest, and
    publish the folder whole.

    For each RenderResult (in order) ``frame_KKKK/`` gets ``buffers.exr``, ``final.png`` and
    ``manifest.json`` -- the same files ``hybridocc render`` writes, ``final.png`` at
    ``exposure``; after the last frame, ``preview.gif`` (if asked for) and ``animation.json``.
    They are written into a staging folder as the frames come (one frame's buffers in memory
    at a time) and ``out_dir`` appears, or replaces an earlier run's folder, only once
    everything is written (:func:`hybridocc.formats.manifest.run_folder`): a failure or a kill
    at any frame leaves the old folder as it was, with no ``frame_0000/`` of this run.  A
    user's own files in ``out_dir`` stay; an earlier run's frame folders go.  ``KKKK`` is the
    frame index, from ``inputs["animation"]["frame"]`` (else the position), 4 digits or more.

    Parameters
    ----------
    results : iterable of RenderResult
        E.g. :func:`iter_render_animation`; consumed one at a time.
    out_dir : str or os.PathLike
        Created (with its parents) when everything is written.
    preview : {"gif", "none"}, keyword-only
        ``gif``: an endlessly looping GIF (Pillow) of the frames' previews, all with ONE
        exposure so frames compare; GIF delays are whole centiseconds.
    fps : float, keyword-only; default: the results' ``inputs["animation"]["fps"]``, else 24
    exposure : float or None, keyword-only
        EV of every frame's ``final.png`` and of the GIF, in [-64, 64]
        (:func:`hybridocc.io.preview_srgb`, as :func:`~hybridocc.formats.render.write_render`
        and ``hybridocc render --exposure``; default 0): the GIF's frames are then the
        ``final.png`` images.  None: each ``final.png`` auto-exposed on its own, and the GIF
        tone-mapped (:func:`hybridocc.io.tonemap_srgb`) with the first frame's
        :func:`hybridocc.io.auto_exposure` for every frame.

    Returns
    -------
    dict
        The animation manifest (also written as ``animation.json``).

    Raises
    ------
    ParameterError
        No results, a bad ``preview``/``fps``/``exposure``, or frames of different sizes.
    InputFileError
        ``out_dir`` is not a directory or cannot be written.
    """
    if preview not in PREVIEWS and preview is not None:
        raise ParameterError(f"preview must be one of {PREVIEWS}, got {preview!r}")
    preview = None if preview in (None, "none") else preview
    if fps is not None:
        fps = check_fps(fps)
    if exposure is not None:
        try:
            exposure = check_real("exposure", exposure, -64.0, 64.0)
        except ParameterError:
            raise ParameterError(f"exposure must be a finite EV in [-64, 64] or None (automatic), got {exposure!r}") \
                from None
    out_dir = check_out_dir(out_dir)
    with run_folder(out_dir) as staging, _PreviewSpool() as previews:
        manifest = _write_frames(staging, results, previews, preview, fps, exposure)
    return manifest


def _write_frames(staging, results, previews, preview, fps, exposure):
    """Stage every frame, then the preview and ``animation.json``; returns the manifest."""
    scale = None  # the GIF's one scale of an automatic exposure
    entries, first = [], None
    used = set()
    for position, result in enumerate(results):
        if not isinstance(result, RenderResult):
            raise ParameterError(f"write_animation needs hybridocc.RenderResult frames, got {type(result).__name__}")
        info = result.inputs.get("animation", {})
        k = int(info.get("frame", position))
        directory = FRAME_DIR_FORMAT.format(k)
        if directory in used:
            raise ParameterError(f"frame {k} is written twice")
        used.add(directory)
        if first is None:
            first = (result, fps if fps is not None else float(info.get("fps", DEFAULT_FPS)))
            if exposure is None:
                scale = auto_exposure(preview_radiance(result))
        elif result.buffers["final"].shape != first[0].buffers["final"].shape:
            raise ParameterError(f"frame {k} is {result.buffers['final'].shape[:2]} pixels but the first frame is "
                                 f"{first[0].buffers['final'].shape[:2]}")
        manifest = stage_render(staging.subdir(directory), result, exposure=exposure)
        if preview:
            previews.append(preview_image(result, exposure) if scale is None
                            else tonemap_srgb(preview_radiance(result), exposure=scale))
        entries.append({"frame": k, "time_s": info.get("time_s"), "dir": directory,
                        "final_sha256": buffer_digest(result.buffers["final"]),
                        "frame_s": round(_frame_seconds(result.timings), 6),
                        "timings_s": manifest["timings_s"]})
    if first is None:
        raise ParameterError("no frames to write")
    result, fps = first
    camera = result.camera
    frame_times = [e["frame_s"] for e in entries]
    manifest = {
        "format": "hybridocc-animation",
        "output_format_version": OUTPUT_FORMAT_VERSION,
        "name": result.inputs.get("animation", {}).get("name", "animation"),
        "fps": fps,
        "frame_count": len(entries),
        "settings": asdict(result.settings),
        "inputs": {"probe": result.inputs.get("probe"), "scene": result.inputs.get("scene")},
        "camera": camera.to_dict(),
        "lights": lights_manifest(result.lights),
        "preview": None if not preview else {
            "file": PREVIEW_NAME, **preview_description(exposure),
            **({} if scale is None else {"exposure_scale": float(scale)}),
            "frame_step": preview_step(len(entries)),
            "frame_duration_ms": _gif_delay_ms(fps / preview_step(len(entries)))},
        "frames": entries,
        "timings_s": {"frame_mean": round(float(np.mean(frame_times)), 6), "frame_min": min(frame_times),
                      "frame_max": max(frame_times)},
        "versions": library_versions(),
    }
    if preview:
        _write_gif(staging.path(PREVIEW_NAME), previews, fps)
    write_json(staging.path(ANIMATION_MANIFEST_NAME), manifest)
    return manifest


def preview_step(count):
    """Every how many frames the preview shows one: ``ceil(count / MAX_PREVIEW_FRAMES)``."""
    return max(1, -(-count // MAX_PREVIEW_FRAMES))


def _gif_delay_ms(fps):
    """GIF frame delay: 1000 / fps rounded to whole centiseconds (the format's unit), >= 10 ms."""
    return max(10, 10 * int(round(100.0 / fps)))


class _PreviewSpool:
    """The tone-mapped preview frames, spooled to an unnamed temporary file as they come, so the
    frames do not stay in memory while the animation renders; read back one at a time."""

    def __init__(self):
        self._file = None
        self._shape = None
        self.count = 0

    def append(self, frame):
        frame = np.ascontiguousarray(frame, np.uint8)
        if self._file is None:
            self._file, self._shape = tempfile.TemporaryFile(), frame.shape
        self._file.write(frame.tobytes())
        self.count += 1

    def __iter__(self):
        if self._file is None:
            return
        self._file.seek(0)
        size = int(np.prod(self._shape))
        for _ in range(self.count):
            yield np.frombuffer(self._file.read(size), np.uint8).reshape(self._shape)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._file is not None:
            self._file.close()


def _write_gif(path, frames, fps):
    """The animated GIF of ``frames`` (an iterable of uint8 (H, W, 3)), through Pillow, as
    ``imageio.v3.imwrite(path, frames, extension=".gif", duration=..., loop=0)`` writes it --
    the same call, with the frames handed over one at a time.  Pillow's GIF writer keeps each
    frame palettised (1 byte per pixel, cropped to what changed) until it writes the file, so
    only every :func:`preview_step`-th frame goes in (at most MAX_PREVIEW_FRAMES), each shown
    for that many frame times."""
    step = preview_step(frames.count)
    fps = fps / step
    images = (Image.fromarray(frame) for k, frame in enumerate(frames) if k % step == 0)
    try:
        first = next(images)
        first.save(path, format="GIF", duration=_gif_delay_ms(fps), loop=0, save_all=True, append_images=images)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot write the GIF preview ({exc})") from exc
