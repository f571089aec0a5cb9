"""What one entry of a store is (docs/sweep.md, "The store"): its key, the files its method
writes, when what they say agrees with the key's inputs, and the index line that caches it.

Shared by the directory store (:mod:`hybridocc.formats.store`) and the object store
(:mod:`hybridocc.formats.object_store`).
"""
import hashlib
import json
import os
import time
from pathlib import Path

from ..errors import InputFileError, ParameterError
from ..io import read_exr, read_json
from ..pipeline import RenderSettings
from ..truth import TruthSettings
from .export import load_export

__all__ = ["STORE_FORMAT", "STORE_FORMAT_VERSION", "ENTRY_NAME", "ENTRY_FORMAT", "MARKER_NAME", "ENTRIES_DIR",
           "REQUIRED_FILES", "POINT_PARAMETERS", "INDEX_FIELDS", "PARAMETER_ALIASES", "StoreEntry", "canonical_json",
           "entry_key", "is_key", "now_utc", "entry_problem", "check_store_marker", "index_record", "parse_index_lines"]

STORE_FORMAT = "hybridocc-store"
STORE_FORMAT_VERSION = 1
MARKER_NAME = "store.json"
ENTRIES_DIR = "entries"
ENTRY_NAME = "entry.json"
ENTRY_FORMAT = "hybridocc-store-entry"
#: the files every entry of a method holds (an export's arrays besides: those its oracle.json lists)
REQUIRED_FILES = {"render": ("buffers.exr", "final.png", "manifest.json"),
                  "truth": ("buffers.exr", "truth_extra.exr", "final.png", "manifest.json"),
                  "export": ("buffers.exr", "final.png", "manifest.json", "oracle.json")}
#: parameters of an entry that are not settings fields (the rest must equal the key's settings)
POINT_PARAMETERS = ("method", "scene", "probe", "probe_layout", "frame", "shadow_maps")
#: the fields of an index line that must equal its entry's (what lookups select on and report)
INDEX_FIELDS = ("method", "parameters", "digests")
#: spec axis names accepted in parameter lookups beside the settings field names
PARAMETER_ALIASES = {"shadow_res": "shadow_resolution"}


def canonical_json(obj):
    """The canonical JSON text of ``obj``: sorted keys, no spaces, no NaN (what keys hash)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def entry_key(inputs):
    """SHA-256 (64 lowercase hex digits) of :func:`canonical_json` of an entry's inputs."""
    return hashlib.sha256(canonical_json(inputs).encode("ascii")).hexdigest()


def is_key(text):
    return isinstance(text, str) and len(text) == 64 and all(c in "0123456789abcdef" for c in text)


def now_utc():
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _scene_problem(parameters, manifest_inputs):
    """Why the scene the parameters name is not the one the manifest records ("" if it is)."""
    wanted = parameters.get("scene")
    scene = manifest_inputs.get("scene") if isinstance(manifest_inputs.get("scene"), dict) else {}
    animation = manifest_inputs.get("animation")
    if isinstance(animation, dict):  # a frame of a built-in animation
        if animation.get("name") != wanted or animation.get("frame") != parameters.get("frame"):
            return (f"its parameters name {wanted!r} frame {parameters.get('frame')!r}, manifest.json frame "
                    f"{animation.get('frame')!r} of {animation.get('name')!r}")
        return ""
    source = scene.get("source")
    if source == "array" and parameters.get("frame") is not None:
        return ""  # a frame handed over as arrays (a truth or export of an animation): checked by its geometry digest
    if isinstance(source, str) and source.startswith("builtin:"):
        recorded = source.removeprefix("builtin:")
    elif isinstance(source, str):  # a file: the spec names it relative to itself, the task absolutely
        recorded, wanted = os.path.basename(source), os.path.basename(str(wanted))
    else:
        return "manifest.json records no scene source"
    return "" if recorded == wanted else f"its parameters name scene {wanted!r}, manifest.json {recorded!r}"


def entry_problem(path, meta):
    """Why the entry at ``path`` with ``entry.json`` content ``meta`` does not describe itself
    consistently, or "" when it does.  The files' bytes are checked by :meth:`Store.check`; this
    checks what they say against the key's inputs (which hash to the key):

    * the entry lists every file its method writes (:data:`REQUIRED_FILES`; an export also the
      ``.npy`` and ``.bin`` of every array its ``oracle.json`` indexes);
    * its parameters: the method, and every settings field equal to the inputs' (so a lookup by
      ``lights=999`` cannot select an entry rendered with 4 lights), and the shadow-map selection;
    * ``manifest.json``: the settings, camera, scene geometry and probe radiance digests of the
      inputs, the scene the parameters name (built-in or animation name, or file name), and the
      buffer digests of ``entry.json``; an export's ``oracle.json``: the ``array:NAME`` digests.
    """
    path = Path(path)
    method, inputs, parameters = meta.get("method"), meta.get("inputs"), meta.get("parameters")
    files, digests = meta.get("files"), meta.get("digests")
    if not (isinstance(inputs, dict) and isinstance(parameters, dict) and isinstance(files, dict)
            and isinstance(digests, dict) and isinstance(inputs.get("settings"), dict)):
        return f"{ENTRY_NAME} lacks inputs, parameters, files or digests"
    if method not in REQUIRED_FILES or inputs.get("method") != method or parameters.get("method") != method:
        return f"{ENTRY_NAME} names method {method!r}, its inputs {inputs.get('method')!r}"
    absent = [name for name in REQUIRED_FILES[method] if name not in files]
    if absent:
        return f"{ENTRY_NAME} lists no {', '.join(absent)}"
    settings = {k: v for k, v in parameters.items() if k not in POINT_PARAMETERS}
    if settings != inputs["settings"]:
        differ = sorted(n for n in set(settings) | set(inputs["settings"]) if settings.get(n) != inputs["settings"].get(n))
        return f"its parameters disagree with its inputs in {', '.join(differ)}"
    if method == "export" and parameters.get("shadow_maps") != inputs.get("shadow_maps"):
        return "its parameters disagree with its inputs in shadow_maps"
    try:
        manifest = json.loads((path / "manifest.json").read_bytes().decode("utf-8"))
        recorded = {name: entry["sha256"] for name, entry in manifest["buffers"].items()}
        agree = (all(manifest["settings"].get(n) == v for n, v in inputs["settings"].items())
                 and manifest["camera"] == inputs["camera"]
                 and manifest["inputs"]["scene"].get("geometry_sha256") == inputs["scene"]["geometry_sha256"]
                 and manifest["inputs"]["probe"].get("radiance_sha256") == inputs["probe"]["radiance_sha256"])
        scene = _scene_problem(parameters, manifest["inputs"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return f"manifest.json unreadable ({exc})"
    if not agree:
        return "manifest.json records other settings, camera, scene or probe than the key's inputs"
    if scene:
        return scene
    if recorded != {n: d for n, d in digests.items() if not n.startswith("array:")}:
        return f"manifest.json records other buffer digests than {ENTRY_NAME}"
    if method == "export":
        try:
            arrays = json.loads((path / "oracle.json").read_bytes().decode("utf-8"))["arrays"]
            indexed = {f"array:{name}": entry["sha256"] for name, entry in arrays.items()}
            listed = {entry[kind] for entry in arrays.values() for kind in ("npy", "bin")}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            return f"oracle.json unreadable ({exc})"
        if indexed != {n: d for n, d in digests.items() if n.startswith("array:")}:
            return f"oracle.json records other array digests than {ENTRY_NAME}"
        if not listed <= set(files):
            return f"{ENTRY_NAME} lists no {', '.join(sorted(listed - set(files))[:3])}"
    return ""


class StoreEntry:
    """One valid entry of a store: ``key``, ``path`` (its directory), ``meta`` (entry.json),
    ``method``, ``parameters``, ``digests``; ``settings`` and ``outputs`` (the buffers, read on
    first use) so that it serves wherever an export (:class:`hybridocc.formats.export.Export`) does in
    :mod:`hybridocc.testing`; ``export`` (the Export of an entry of method ``export``)."""

    def __init__(self, path, meta):
        self.path = Path(path)
        self.meta = meta
        self._outputs = None

    def __repr__(self):
        return f"StoreEntry({self.key[:16]}, method={self.method!r}, path={str(self.path)!r})"

    @property
    def key(self):
        return self.meta["key"]

    @property
    def method(self):
        return self.meta["method"]

    @property
    def parameters(self):
        return self.meta["parameters"]

    @property
    def digests(self):
        return self.meta["digests"]

    @property
    def manifest(self):
        return read_json(self.path / "manifest.json")

    @property
    def settings(self):
        """The RenderSettings (render, export) or TruthSettings (truth) of the entry."""
        settings = self.meta["task"]["settings"]
        if self.method == "truth":
            return TruthSettings(**settings)

        return RenderSettings(**settings)

    @property
    def export(self):
        if self.method != "export":
            raise ParameterError(f"store entry {self.key[:16]} is a {self.method}, not an export")

        return load_export(self.path)

    @property
    def outputs(self):
        """Every buffer of the entry: buffers.exr's layers (and truth_extra.exr's, for a truth)."""
        if self._outputs is None:
            layers = read_exr(self.path / "buffers.exr")
            extra = self.path / "truth_extra.exr"
            if extra.is_file():
                layers.update(read_exr(extra))
            self._outputs = layers
        return self._outputs

    def __getitem__(self, layer):
        return self.outputs[layer]


def check_store_marker(meta, where):
    """The store id of a parsed ``store.json``; InputFileError when it is not a marker this reads."""
    if not isinstance(meta, dict) or meta.get("format") != STORE_FORMAT:
        raise InputFileError(f"{where}: not a {STORE_FORMAT} marker")
    if meta.get("version") != STORE_FORMAT_VERSION:
        raise InputFileError(f"{where}: store format version {meta.get('version')!r}, this hybridocc reads "
                             f"{STORE_FORMAT_VERSION}")
    if not isinstance(meta.get("id"), str) or not meta["id"].isalnum():
        raise InputFileError(f"{where}: the marker holds no store id")
    return meta["id"]


def index_record(meta):
    """The index line of an entry's meta (entry.json)."""
    return {"key": meta["key"], "method": meta["method"], "parameters": meta["parameters"],
            "digests": meta["digests"], "time_s": meta.get("time_s"), "worker": meta.get("worker"),
            "written_utc": meta.get("written_utc"), "output_format_version": meta["inputs"].get("output_format_version")}


def parse_index_lines(lines):
    """``(kept, unparsed)``: the lines (text) that parse as index records, in order, and the
    number of non-blank ones that do not (a write cut short, or an edit)."""
    kept, unparsed = [], 0
    for line in lines:
        try:
            record = json.loads(line)
        except ValueError:
            record = None
        if isinstance(record, dict) and is_key(record.get("key")):
            kept.append(line)
        elif line.strip():
            unparsed += 1
    return kept, unparsed
