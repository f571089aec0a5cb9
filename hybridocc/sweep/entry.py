"""One store entry, on a worker: render, truth or export it into a directory, check its inputs
against the plan's, and publish it into the store.

A worker keeps the scenes, probes and light lists it loaded for the next entries
(:mod:`hybridocc.sweep._worker_cache`), and each entry's ``entry.json`` records where its
seconds went (``timings``, :func:`execute_entry`).
"""
import gc
import os
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import numba
from numba.core import event as numba_event

from .._version import __version__
from ..animation.render import get_animation, iter_render_animation
from ..errors import HybridoccError, InputFileError, ResourceError
from ..formats.export import export
from ..formats.render import write_render
from ..formats.store import index_record
from ..formats.store_location import open_store
from ..formats.truth import write_truth
from ..formats.manifest import PNG_NAME
from ..io import buffer_digest, read_json
from ..model.camera import Camera
from ..oracle.reproducibility import png_pixels
from ..pipeline import RenderSettings, render
from ..truth.render import TruthSettings, render_truth
from ._worker_cache import WorkerCache, worker_cache

#: where :func:`produce` records the seconds of its phases while :func:`execute_entry` runs it
#: (per thread: a cluster of threads runs several entries in one process)
_recording = threading.local()

#: whether this process has run an entry (its first entry records the process's start-up)
_first_entry_done = False
_first_lock = threading.Lock()


def process_age():
    """Seconds since this process started (Linux: ``/proc/self/stat`` against ``/proc/uptime``,
    to 10 ms), or None where that cannot be read."""
    try:
        with open("/proc/self/stat") as handle:
            fields = handle.read().rpartition(")")[2].split()
        with open("/proc/uptime") as handle:
            uptime = float(handle.read().split()[0])
        return round(max(0.0, uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK")), 3)  # field 22: starttime
    except (OSError, ValueError, IndexError):
        return None


def _worker_name():
    try:
        from distributed import get_worker

        address = get_worker().address
    except (ImportError, ValueError):
        address = "local"
    return f"{address} ({socket.gethostname()} pid {os.getpid()})"


def _set_numba_threads(threads):
    if threads is None:
        return

    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def produce(entry, directory, cache=None):
    """Render / ray-cast / export the entry ``{"key", "inputs", "task", ...}`` into
    ``directory``; returns its digests (buffer name -> SHA-256; exports also ``array:NAME``).

    ``cache`` : the :class:`~hybridocc.sweep._worker_cache.WorkerCache` its scene, probe and light
    list are taken from and kept in (default: this process's, :func:`worker_cache`;
    ``WorkerCache(0)`` loads everything and keeps nothing).  The bits do not depend on it: the
    cache hands the render the objects it would load itself and the descriptions
    :mod:`hybridocc.inputs` gives of them.  An entry the render refuses for memory
    (ResourceError, MemoryError) while the cache holds anything is tried once more with the
    cache emptied.  An export takes its probe from the cache and loads its scene itself
    (:func:`hybridocc.formats.export.export` takes no light list, and records the scene's source).

    Inside :func:`execute_entry` the seconds of its phases are recorded (``load_s``,
    ``render_s``, ``write_s``) with what the cache held (``cache``: ``hit`` or ``miss`` per
    input), for the entry's ``timings``.
    """
    cache = worker_cache() if cache is None else cache
    timings = getattr(_recording, "timings", None)
    timings = {} if timings is None else timings
    try:
        return _produce(entry, directory, cache, timings)
    except (ResourceError, MemoryError):
        if not cache.bytes:
            raise
        cache.clear()  # the cache never turns an entry that fits without it into a failure
        gc.collect()
        timings["cache_emptied"] = True
        return _produce(entry, directory, cache, timings)


def _produce(entry, directory, cache, timings):
    task, inputs = entry["task"], entry["inputs"]
    method, camera, layout = task["method"], Camera.from_dict(inputs["camera"]), task["probe_layout"]
    settings = (TruthSettings if method == "truth" else RenderSettings)(**task["settings"])
    clock, status = time.perf_counter(), {}
    probe, status["probe"] = cache.probe(task["probe"], layout, inputs["probe"]["radiance_sha256"])
    scene = scene_info = lights = probe_info = None
    if task["frame"] is not None and method != "render":  # a truth or export of a frame: pose it here
        scene = get_animation(task["scene"]).frame(task["frame"])
    elif method != "export" and task["frame"] is None:
        (scene, scene_info), status["scene"] = cache.scene(task["scene"], settings.crease_angle,
                                                           inputs["scene"]["geometry_sha256"])
    if method == "render" or (method == "truth" and settings.level == "lights"):
        (lights, probe_info), status["lights"] = cache.lights(task["probe"], layout, probe, settings.lights,
                                                              settings.probe_rotation)
    timings["cache"] = {name: "hit" if hit else "miss" for name, hit in status.items()}
    timings["load_s"] = _lap(clock)
    clock = time.perf_counter()
    if method == "render":
        if task["frame"] is not None:
            (result,) = iter_render_animation(get_animation(task["scene"]), probe, frames=[task["frame"]],
                                              settings=settings, camera=camera, light_list=lights)
        else:
            result = render(scene, probe, settings=settings, camera=camera, light_list=lights, probe_layout=layout)
    elif method == "truth":
        result = render_truth(scene, probe, settings=settings, camera=camera, light_list=lights, probe_layout=layout)
    else:
        description = export(directory, task["scene"] if scene is None else scene, probe, settings=settings, camera=camera, probe_layout=layout,
                             shadow_maps=task["shadow_maps"])
        timings["render_s"] = _lap(clock)  # export writes its files itself: writing is counted here
        _check_inputs(description["inputs"], inputs)
        clock = time.perf_counter()
        manifest = read_json(Path(directory) / "manifest.json")
        digests = {name: e["sha256"] for name, e in manifest["buffers"].items()}
        digests.update({f"array:{name}": e["sha256"] for name, e in description["arrays"].items()})
        timings["write_s"] = _lap(clock)
        return digests
    # what render(path, probe) would have described: the scene's source and the probe the lights
    # came from (as hybridocc.animation.render does for the probe of its frames)
    if scene_info is not None:
        result.inputs["scene"] = dict(scene_info)
    if probe_info is not None:
        result.inputs["probe"] = dict(probe_info)
    timings["render_s"] = _lap(clock)
    _check_inputs(result.inputs, inputs)
    clock = time.perf_counter()
    manifest = (write_render if method == "render" else write_truth)(result, directory)
    timings["write_s"] = _lap(clock)
    return {name: e["sha256"] for name, e in manifest["buffers"].items()}


def _lap(clock):
    return round(time.perf_counter() - clock, 6)


def _check_inputs(described, inputs):
    """The scene and probe rendered are the ones the key was computed from (files may change)."""
    if described["scene"].get("geometry_sha256") != inputs["scene"]["geometry_sha256"]:
        raise InputFileError("the scene changed since the sweep was planned (its geometry digest differs)")
    if described["probe"].get("radiance_sha256") != inputs["probe"]["radiance_sha256"]:
        raise InputFileError("the probe changed since the sweep was planned (its radiance digest differs)")


def execute_entry(entry, store_root, numba_threads=None):
    """Run on a worker: produce the entry into a staging directory of the store and publish it
    (:meth:`hybridocc.formats.store.Store.write_entry`); returns its index record, with
    ``timings``.

    ``timings``, seconds (also in the entry's ``entry.json``, but for the last two, which end
    after it is written): ``load_s`` (scene, probe and light list, from the worker's cache or
    loaded), ``render_s`` (an export's includes writing its files), ``write_s`` (the render's or
    truth's files), ``jit_s`` (of those, the time Numba held its compiler lock: kernels loaded
    from its cache, or compiled), ``cache`` (``hit`` or ``miss`` per input), ``first`` (this
    process's first entry) and, on the first entry only, ``startup_s``: the process's age when
    the entry began (interpreter, imports, the worker's start and its wait for a first task;
    :func:`process_age`); then ``publish_s`` (the store's part: hashing the files,
    ``entry.json``, fsync, rename) and ``entry_s`` (the whole of this call).  In a cluster of
    threads the entries running at once share Numba's compiler lock, so ``jit_s`` counts the
    others' kernel loads too.
    """
    global _first_entry_done
    started = time.perf_counter()
    with _first_lock:
        first, _first_entry_done = not _first_entry_done, True
    timings = {"first": first}
    if first:
        timings["startup_s"] = process_age()
    _set_numba_threads(numba_threads)
    store = open_store(store_root)
    jit = numba_event.TimingListener()
    ended = []

    def writer(directory):
        clock = time.perf_counter()
        _recording.timings = timings
        try:
            with numba_event.install_listener("numba:compiler_lock", jit):
                digests = produce(entry, directory)
        finally:
            _recording.timings = None
        timings["jit_s"] = round(jit.duration if jit.done else 0.0, 6)
        ended.append(time.perf_counter())
        return {"digests": digests, "time_s": round(ended[0] - clock, 6), "timings": dict(timings)}

    meta = {"method": entry["task"]["method"], "inputs": entry["inputs"], "parameters": entry["parameters"],
            "task": entry["task"], "worker": _worker_name(), "hybridocc_version": __version__}
    record = index_record(store.write_entry(entry["key"], meta, writer))
    now = time.perf_counter()
    record["timings"] = dict(timings, publish_s=round(now - ended[0], 6), entry_s=round(now - started, 6))
    return record


#: the name, among :func:`recompute_digests`' digests, of the SHA-256 of ``final.png``'s decoded
#: pixels (the PNG's bytes depend on the zlib build; entry.json records no such digest)
PREVIEW_DIGEST = "pixels:final.png"


def preview_shape(entry):
    """(H, W, 3): the shape of an entry's ``final.png`` (the camera of its inputs)."""
    camera = entry["inputs"]["camera"]
    return (int(camera["height"]), int(camera["width"]), 3)


def recompute_digests(entry, numba_threads=None):
    """Run on a worker: produce the entry again in a temporary directory; returns its digests
    (as :func:`produce`) and :data:`PREVIEW_DIGEST`, that of the fresh ``final.png``'s pixels.
    Its scene, probe and lights are loaded afresh, not taken from the worker's cache: a
    verification does not lean on what it verifies."""
    _set_numba_threads(numba_threads)
    directory = tempfile.mkdtemp(prefix="hybridocc-verify-")
    try:
        digests = produce(entry, directory, WorkerCache(0))
        digests[PREVIEW_DIGEST] = buffer_digest(png_pixels(Path(directory) / PNG_NAME, preview_shape(entry)))
        return digests
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def store_visible(root, store_id):
    """Run on each worker: whether it sees the store ``root`` with this id."""
    try:
        return open_store(root).id == store_id
    except HybridoccError:
        return False
