"""One store entry, on a worker: render, truth or export it into a directory, check its inputs
against the plan's, and publish it into the store.
"""
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

import numba

from .._version import __version__
from ..animation.render import get_animation, iter_render_animation
from ..errors import HybridoccError, InputFileError
from ..formats.export import export
from ..formats.render import write_render
from ..formats.store import Store, index_record
from ..formats.truth import write_truth
from ..formats.manifest import PNG_NAME
from ..io import buffer_digest, read_json
from ..model.camera import Camera
from ..oracle.reproducibility import png_pixels
from ..pipeline import RenderSettings, render
from ..truth.render import TruthSettings, render_truth
from .planning import resolve_probe_source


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


def produce(entry, directory):
    """Render / ray-cast / export the entry ``{"key", "inputs", "task", ...}`` into
    ``directory``; returns its digests (buffer name -> SHA-256; exports also ``array:NAME``)."""

    task, inputs = entry["task"], entry["inputs"]
    method, camera = task["method"], Camera.from_dict(inputs["camera"])
    probe, _ = resolve_probe_source(task["probe"], task["probe_layout"])
    if task["frame"] is not None:
        scene = get_animation(task["scene"]).frame(task["frame"])
    else:
        scene = task["scene"]
    if method == "render":
        settings = RenderSettings(**task["settings"])
        if task["frame"] is not None:
            (result,) = iter_render_animation(get_animation(task["scene"]), probe, frames=[task["frame"]],
                                              settings=settings, camera=camera)
        else:
            result = render(scene, probe, settings=settings, camera=camera, probe_layout=task["probe_layout"])
        _check_inputs(result.inputs, inputs)
        manifest = write_render(result, directory)
    elif method == "truth":
        result = render_truth(scene, probe, settings=TruthSettings(**task["settings"]), camera=camera,
                              probe_layout=task["probe_layout"])
        _check_inputs(result.inputs, inputs)
        manifest = write_truth(result, directory)
    else:
        description = export(directory, scene, probe, settings=RenderSettings(**task["settings"]), camera=camera,
                        probe_layout=task["probe_layout"], shadow_maps=task["shadow_maps"])
        _check_inputs(description["inputs"], inputs)
        manifest = read_json(Path(directory) / "manifest.json")
        digests = {name: e["sha256"] for name, e in manifest["buffers"].items()}
        digests.update({f"array:{name}": e["sha256"] for name, e in description["arrays"].items()})
        return digests
    return {name: e["sha256"] for name, e in manifest["buffers"].items()}


def _check_inputs(described, inputs):
    """The scene and probe rendered are the ones the key was computed from (files may change)."""
    if described["scene"].get("geometry_sha256") != inputs["scene"]["geometry_sha256"]:
        raise InputFileError("the scene changed since the sweep was planned (its geometry digest differs)")
    if described["probe"].get("radiance_sha256") != inputs["probe"]["radiance_sha256"]:
        raise InputFileError("the probe changed since the sweep was planned (its radiance digest differs)")


def execute_entry(entry, store_root, numba_threads=None):
    """Run on a worker: produce the entry into a staging directory of the store and publish it
    (:meth:`hybridocc.formats.store.Store.write_entry`); returns its index record."""

    _set_numba_threads(numba_threads)
    store = Store(store_root)

    def writer(directory):
        clock = time.perf_counter()
        digests = produce(entry, directory)
        return {"digests": digests, "time_s": round(time.perf_counter() - clock, 6)}

    meta = {"method": entry["task"]["method"], "inputs": entry["inputs"], "parameters": entry["parameters"],
            "task": entry["task"], "worker": _worker_name(), "hybridocc_version": __version__}
    return index_record(store.write_entry(entry["key"], meta, writer))


#: the name, among :func:`recompute_digests`' digests, of the SHA-256 of ``final.png``'s decoded
#: pixels (the PNG's bytes depend on the zlib build; entry.json records no such digest)
PREVIEW_DIGEST = "pixels:final.png"


def preview_shape(entry):
    """(H, W, 3): the shape of an entry's ``final.png`` (the camera of its inputs)."""
    camera = entry["inputs"]["camera"]
    return (int(camera["height"]), int(camera["width"]), 3)


def recompute_digests(entry, numba_threads=None):
    """Run on a worker: produce the entry again in a temporary directory; returns its digests
    (as :func:`produce`) and :data:`PREVIEW_DIGEST`, that of the fresh ``final.png``'s pixels."""
    _set_numba_threads(numba_threads)
    directory = tempfile.mkdtemp(prefix="hybridocc-verify-")
    try:
        digests = produce(entry, directory)
        digests[PREVIEW_DIGEST] = buffer_digest(png_pixels(Path(directory) / PNG_NAME, preview_shape(entry)))
        return digests
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def store_visible(root, store_id):
    """Run on each worker: whether it sees the store ``root`` with this id."""
    try:
        return Store(root).id == store_id
    except HybridoccError:
        return False
