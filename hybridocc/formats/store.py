"""A content-addressed store of reference renders, truths and exports (docs/sweep.md).

Layout of a store directory ``STORE``::

    STORE/store.json                 marker: format, version and a random store id
    STORE/index.jsonl                one JSON object per line, one line per entry written
    STORE/entries/<key>/             the usual render / truth / export directory + entry.json
    STORE/staging/                   entries being written (renamed into entries/ when complete)

* **Key** -- :func:`entry_key`: the SHA-256 (hex) of the canonical JSON (sorted keys, no
  spaces) of an entry's *inputs*: the method, the settings (performance-only knobs left out),
  the scene's geometry digest, the probe's radiance digest and layout, the camera, the
  output-format version and, for exports, the shadow-map selection.  Same inputs, same key,
  whoever renders it.
* **Entry** -- the files ``hybridocc render`` / ``truth`` / ``export`` write (through their
  all-or-nothing writers of :func:`hybridocc.io.atomic_output_dir`) into a staging directory,
  then ``entry.json`` (key, inputs, parameters, buffer digests, the SHA-256 of every file's
  bytes, time taken, worker), then one ``os.rename`` of the staging directory onto
  ``entries/<key>``: an entry appears complete or not at all.
* **Valid** -- :meth:`Store.check`: ``entry.json`` parses, its inputs hash to the directory's
  key, it lists every file its method writes, every file it lists exists with the recorded
  SHA-256, its parameters say what its inputs say, and its ``manifest.json`` (and an export's
  ``oracle.json``) agree with it (:func:`entry_problem`).  Anything else is *damaged*.
* **Index** -- ``index.jsonl``: key, method, parameters, digests, time taken, worker and time
  written of each entry, appended by the process that runs the sweep; a later line for the same
  key replaces an earlier one.  A line is a cache of its entry's ``entry.json``: one whose
  method, parameters or digests differ from the entry's is not used (:meth:`Store.index_state`
  reports it, lookups name it, and the sweep's next run appends the entry's own line).  It can
  always be rebuilt from the entries (:meth:`Store.rebuild_index`).
* **Lookup** -- :meth:`Store.entry` by key (or a unique prefix of at least 8 hex digits),
  :meth:`Store.find` / :meth:`Store.lookup` by parameters (``scene="default", lights=128``):
  the index selects, and the entry's own ``entry.json`` must then match the selector too.

Every problem with the caller's input (an unknown key, an ambiguous lookup, a directory that is
not a store) raises a :class:`~hybridocc.errors.HybridoccError` subclass.
"""
import hashlib
import json
import os
import secrets
import shutil
import socket
import time
from pathlib import Path

from ..errors import InputFileError, ParameterError
from ..io import check_input_file, file_digest, read_exr, read_json, write_json
from ..io.atomic import fsync_dir, write_bytes_atomic
from ..pipeline import RenderSettings
from ..truth import TruthSettings
from .export import load_export

__all__ = ["STORE_FORMAT", "STORE_FORMAT_VERSION", "ENTRY_NAME", "Store", "StoreEntry", "entry_key",
           "canonical_json", "parse_entry_reference", "PARAMETER_ALIASES"]

STORE_FORMAT = "hybridocc-store"
STORE_FORMAT_VERSION = 1
MARKER_NAME = "store.json"
INDEX_NAME = "index.jsonl"
ENTRIES_DIR = "entries"
STAGING_DIR = "staging"
ENTRY_NAME = "entry.json"
ENTRY_FORMAT = "hybridocc-store-entry"
MIN_PREFIX = 8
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


def _is_key(text):
    return isinstance(text, str) and len(text) == 64 and all(c in "0123456789abcdef" for c in text)


def _now_utc():
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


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


def _coerce(value):
    """A parameter value given as text (CLI, entry references) -> int, float, None, bool or str."""
    if not isinstance(value, str):
        return value
    low = value.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


def _matches(parameters, query):
    for name, want in query.items():
        name = PARAMETER_ALIASES.get(name, name)
        if name not in parameters:
            return False
        have = parameters[name]
        if isinstance(want, (list, tuple)):
            want = list(want)
        if have != want or isinstance(have, bool) != isinstance(want, bool):
            return False
    return True


class Store:
    """A store directory (module docstring).  ``Store(root)`` opens an existing store;
    ``Store(root, create=True)`` creates it (with its parents) if missing."""

    def __init__(self, root, *, create=False):
        self.root = Path(os.fspath(root)).absolute()
        marker = self.root / MARKER_NAME
        if not marker.is_file():
            if not create:
                raise InputFileError(f"{self.root}: not a hybridocc store (no {MARKER_NAME})")
            if self.root.exists() and not self.root.is_dir():
                raise InputFileError(f"{self.root}: store path exists and is not a directory")

            try:
                for sub in (ENTRIES_DIR, STAGING_DIR):
                    (self.root / sub).mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InputFileError(f"{self.root}: cannot create the store ({exc.strerror})") from None
            # the marker last, and only if no other process created it meanwhile: a store with a
            # marker has its folders, and creators racing all read the one marker that won
            write_json(marker, {"format": STORE_FORMAT, "version": STORE_FORMAT_VERSION,
                                "id": secrets.token_hex(16), "created_utc": _now_utc()}, exclusive=True)

        meta = read_json(marker)
        if not isinstance(meta, dict) or meta.get("format") != STORE_FORMAT:
            raise InputFileError(f"{marker}: not a {STORE_FORMAT} marker")
        if meta.get("version") != STORE_FORMAT_VERSION:
            raise InputFileError(f"{marker}: store format version {meta.get('version')!r}, this hybridocc reads "
                                 f"{STORE_FORMAT_VERSION}")
        self.id = meta["id"]

    def __repr__(self):
        return f"Store({str(self.root)!r})"

    # ---------------------------------------------------------------- entries on disk

    def path(self, key):
        """Directory of the entry ``key`` (whether or not it exists)."""
        return self.root / ENTRIES_DIR / key

    def keys(self):
        """Keys of every entry directory (valid or not), sorted."""
        try:
            return sorted(name for name in os.listdir(self.root / ENTRIES_DIR) if _is_key(name))
        except FileNotFoundError:
            return []

    def check(self, key):
        """``(status, reason)``: ``("valid", "")``, ``("missing", ...)`` or ``("damaged", reason)``."""
        path = self.path(key)
        if not path.is_dir():
            return "missing", "no entry directory"
        meta_path = path / ENTRY_NAME
        if not meta_path.is_file():
            return "damaged", f"no {ENTRY_NAME}"
        try:
            with open(meta_path, "rb") as handle:
                meta = json.loads(handle.read().decode("utf-8"))
            if meta.get("format") != ENTRY_FORMAT or meta.get("key") != key:
                return "damaged", f"{ENTRY_NAME} is not this entry's"
            if entry_key(meta["inputs"]) != key:
                return "damaged", "the recorded inputs do not hash to the key"
            files = dict(meta["files"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            return "damaged", f"unreadable {ENTRY_NAME} ({exc})"
        for name, digest in sorted(files.items()):
            file = path / name
            if os.path.basename(name) != name or name in ("", ".", "..") or not file.is_file():
                return "damaged", f"{name} is missing"
            try:
                if file_digest(file) != digest:
                    return "damaged", f"{name} does not match its recorded SHA-256"
            except OSError as exc:
                return "damaged", f"{name} is unreadable ({exc.strerror})"
        problem = entry_problem(path, meta)  # after the bytes: what the verified files say
        return ("damaged", problem) if problem else ("valid", "")

    def read_meta(self, key):
        """The content of ``key``'s ``entry.json`` (not checked: :meth:`check` or :meth:`entry` do that)."""
        return read_json(self.path(key) / ENTRY_NAME)


    def resolve_key(self, text):
        """The full key of ``text``: a key, or a unique prefix of at least 8 hex digits."""
        text = str(text).strip().lower()
        if _is_key(text):
            return text
        if len(text) < MIN_PREFIX or any(c not in "0123456789abcdef" for c in text):
            raise ParameterError(f"store key must be 64 hex digits or a prefix of at least {MIN_PREFIX}, got {text!r}")
        found = [k for k in self.keys() if k.startswith(text)]
        if len(found) != 1:
            raise ParameterError(f"{self.root}: {len(found)} entries have a key starting with {text!r}")
        return found[0]

    def entry(self, key):
        """The :class:`StoreEntry` of ``key`` (or a unique prefix); checked valid first."""
        key = self.resolve_key(key)
        status, reason = self.check(key)
        if status != "valid":
            raise InputFileError(f"{self.path(key)}: store entry is {status} ({reason}); run the sweep again")
        return StoreEntry(self.path(key), self.read_meta(key))

    # ---------------------------------------------------------------- the index

    def _parsed_lines(self):
        """``(lines, unparsed)``: the index's lines that parse as records (text, in file order) and
        the number of non-blank ones that do not.  An index that is not a regular file is an
        InputFileError."""
        path = self.root / INDEX_NAME
        if not os.path.lexists(path):
            return [], 0
        check_input_file(path, "store index")  # a directory or a FIFO: one line, not a traceback or a hang
        try:
            with open(path, "rb") as handle:
                lines = handle.read().decode("utf-8", errors="replace").splitlines()
        except OSError as exc:
            raise InputFileError(f"store index {path}: cannot be read ({exc.strerror})") from None
        kept, unparsed = [], 0
        for line in lines:
            try:
                record = json.loads(line)
            except ValueError:
                record = None
            if isinstance(record, dict) and _is_key(record.get("key")):
                kept.append(line)
            elif line.strip():
                unparsed += 1  # a write cut short, or an edit
        return kept, unparsed

    def _index_lines(self):
        """The index as written: ``({key: record}, lines that do not parse)``, the last line of
        each key winning."""
        kept, unparsed = self._parsed_lines()
        records = {}
        for line in kept:
            record = json.loads(line)
            records[record["key"]] = record
        return records, unparsed

    def _entry_meta(self, key):
        """The parsed entry.json of ``key``, or None when it is missing or does not parse as an object."""
        try:
            with open(self.path(key) / ENTRY_NAME, "rb") as handle:
                meta = json.loads(handle.read().decode("utf-8"))
        except (OSError, ValueError):
            return None
        return meta if isinstance(meta, dict) else None

    def index_state(self):
        """What the index says, checked against the entries: ``(records, stale, unparsed)``.

        ``records`` -- ``{key: record}`` of the lines that agree with their entry's ``entry.json``
        in :data:`INDEX_FIELDS` (method, parameters, digests) or whose entry.json cannot be read
        (a lookup of them then says the entry is missing or damaged), in order of first appearance;
        ``stale`` -- ``{key: record}`` of the entry's own record (:func:`index_record` of its
        ``entry.json``) for each key whose last line disagrees with it (an edited or foreign line);
        ``unparsed`` -- the number of lines that do not parse (a write cut short).
        """
        lines, unparsed = self._index_lines()
        records, stale = {}, {}
        for key, record in lines.items():
            meta = self._entry_meta(key)
            if meta is not None and any(record.get(f) != meta.get(f) for f in INDEX_FIELDS):
                try:
                    stale[key] = index_record(meta)
                except (KeyError, TypeError, AttributeError):
                    stale[key] = {"key": key}
                continue
            records[key] = record
        return records, stale, unparsed

    def records(self):
        """The index: ``{key: record}``, the last line of each key winning, in order of first appearance.

        Lines that do not parse (a write cut short) are skipped, and so are lines that disagree
        with their entry's ``entry.json`` (:meth:`index_state`): a sweep adds the entry's own line
        again for every valid entry this leaves out, so one run repairs the index.
        """
        return self.index_state()[0]

    def append_index(self, records):
        """Append index lines (dicts); all are written with one ``write`` call and fsync'ed.

        An index holding lines that do not parse (one cut short by a kill) is rewritten instead,
        atomically, without them: the lines that parse, then the new ones -- so one sweep run
        repairs it, whatever the damaged line held.
        """
        if not records:
            return
        data = "".join(canonical_json(r) + "\n" for r in records).encode("utf-8")
        path = self.root / INDEX_NAME
        if os.path.lexists(path):
            check_input_file(path, "store index")  # a directory or a FIFO: one line, not a traceback or a hang
            kept, unparsed = self._parsed_lines()
            if unparsed:
                write_bytes_atomic(path, "".join(line + "\n" for line in kept).encode("utf-8") + data)
                return
        try:
            fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputFileError(f"store index {path}: cannot be written ({exc.strerror})") from None
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":  # a last line without its newline, e.g. "{}"
                data = b"\n" + data
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)

    def rebuild_index(self):
        """Rewrite ``index.jsonl`` from the valid entries (atomically); returns their number."""

        path = self.root / INDEX_NAME
        if os.path.lexists(path):
            check_input_file(path, "store index")  # never rename over a directory or a device
        lines = []
        for key in self.keys():
            if self.check(key)[0] == "valid":
                lines.append(canonical_json(index_record(self.read_meta(key))) + "\n")
        write_bytes_atomic(path, "".join(lines).encode("utf-8"))
        return len(lines)

    def _candidates(self, query):
        """``(matching records, stale keys)``: records whose parameters hold ``query``, an index
        line that disagrees with its entry replaced by the entry's own record."""
        records, stale, _ = self.index_state()
        merged = dict(records)
        merged.update(stale)
        return [r for r in merged.values() if _matches(r.get("parameters", {}), query)], list(stale)

    def find(self, **query):
        """Index records whose parameters hold every ``name=value`` of ``query`` (``shadow_res``
        is an alias of ``shadow_resolution``), in index order.  Where an index line disagrees with
        its entry's ``entry.json`` (:meth:`index_state`), the entry's own record is used."""
        return self._candidates(query)[0]

    def lookup(self, key=None, **query):
        """The one :class:`StoreEntry` with ``key`` (or prefix), or whose parameters match ``query``.

        The entry found must be valid (:meth:`check`) and its own ``entry.json`` must match
        ``query``.  Raises ParameterError when none or several match (naming the parameters that
        differ, and index lines that disagree with their entries).
        """
        if key is not None:
            if query:
                raise ParameterError("give a store key or parameters, not both")
            return self.entry(key)
        found, stale = self._candidates(query)
        described = ", ".join(f"{k}={v!r}" for k, v in query.items()) or "no parameters"
        note = ""
        if stale:
            note = (f" ({INDEX_NAME} disagrees with {ENTRY_NAME} of {len(stale)} "
                    f"entr{'y' if len(stale) == 1 else 'ies'}, {', '.join(k[:16] for k in stale[:3])}: the entries' "
                    "own parameters were used; run the sweep again or Store.rebuild_index() to repair the index)")
        if not found:
            raise ParameterError(f"{self.root}: no store entry matches {described}{note}")
        if len(found) > 1:
            names = sorted({n for r in found for n, v in r["parameters"].items()
                            if any(o["parameters"].get(n) != v for o in found)})
            raise ParameterError(f"{self.root}: {len(found)} store entries match {described}; they differ in "
                                 f"{', '.join(names)}")
        entry = self.entry(found[0]["key"])
        if not _matches(entry.parameters, query):  # the entry changed since the index was read
            raise InputFileError(f"{entry.path}: the store entry's {ENTRY_NAME} does not match {described}; "
                                 "run the sweep again")
        return entry

    # ---------------------------------------------------------------- writing entries

    def staging_dir(self, key):
        """A new, empty staging directory for ``key`` (named after the host and process)."""
        name = f"{key}.{socket.gethostname()}.{os.getpid()}.{secrets.token_hex(4)}"
        path = self.root / STAGING_DIR / name
        path.mkdir(parents=True)
        return path

    def clean_staging(self):
        """Remove staging directories left by dead processes of this host; returns their number."""
        host, removed = socket.gethostname(), 0
        try:
            names = os.listdir(self.root / STAGING_DIR)
        except FileNotFoundError:
            return 0
        for name in names:
            parts = name.split(".")
            if len(parts) < 4 or parts[-3] != host or not parts[-2].isdigit():
                continue
            pid = int(parts[-2])
            if pid != os.getpid() and not _pid_alive(pid):
                shutil.rmtree(self.root / STAGING_DIR / name, ignore_errors=True)
                removed += 1
        return removed

    def discard(self, key):
        """Move a (damaged) entry out of ``entries/`` and delete it."""
        path = self.path(key)
        if not path.exists():
            return
        trash = self.root / STAGING_DIR / f"{key}.{socket.gethostname()}.{os.getpid()}.{secrets.token_hex(4)}.old"
        try:
            os.rename(path, trash)
        except FileNotFoundError:
            return
        shutil.rmtree(trash, ignore_errors=True)

    def write_entry(self, key, meta, writer):
        """Write an entry: ``writer(directory)`` writes the usual files into a staging directory;
        then ``entry.json`` (``meta`` + ``files``: the SHA-256 of every file) is written there and
        the directory is renamed onto ``entries/<key>``.

        If a valid entry with that key appeared meanwhile (another worker), the new files are
        dropped and the existing entry's meta returned.  Returns the entry meta.
        """

        staging = self.staging_dir(key)
        try:
            meta = dict(meta, **writer(staging))
            meta["files"] = {name: file_digest(staging / name) for name in sorted(os.listdir(staging))
                             if not name.startswith(".")}
            meta.update(format=ENTRY_FORMAT, key=key, written_utc=_now_utc())
            if entry_key(meta["inputs"]) != key:
                raise ParameterError(f"entry inputs do not hash to the key {key[:16]}")
            write_json(staging / ENTRY_NAME, meta)  # last: a staging directory without it is never renamed
            fsync_dir(staging)  # the files' names are durable before the directory is published
            final = self.path(key)
            final.parent.mkdir(parents=True, exist_ok=True)
            if final.exists() and self.check(key)[0] != "valid":
                self.discard(key)
            try:
                os.rename(staging, final)
            except OSError:  # a complete entry is there already (it was rendered twice)
                if self.check(key)[0] != "valid":
                    raise
                existing = self.read_meta(key)
                if existing["digests"] != meta["digests"]:
                    raise InputFileError(f"{final}: an entry with the same key but other bits exists; "
                                         "the output is not reproducible on this worker") from None
                return existing

            fsync_dir(final.parent)
            return meta
        finally:
            shutil.rmtree(staging, ignore_errors=True)


def index_record(meta):
    """The index line of an entry's meta (entry.json)."""
    return {"key": meta["key"], "method": meta["method"], "parameters": meta["parameters"],
            "digests": meta["digests"], "time_s": meta.get("time_s"), "worker": meta.get("worker"),
            "written_utc": meta.get("written_utc"), "output_format_version": meta["inputs"].get("output_format_version")}


def parse_entry_reference(text):
    """``(Store, key or None, query)`` of ``STORE#KEY`` or ``STORE#name=value,name=value``; None
    when ``text`` holds no ``#`` or the part before it is not a store directory."""
    text = os.fspath(text)
    root, sep, selector = text.rpartition("#")
    if not sep or not os.path.isfile(os.path.join(root, MARKER_NAME)):
        return None
    store = Store(root)
    if "=" not in selector:
        return store, selector, {}
    query = {}
    for part in selector.split(","):
        name, eq, value = part.partition("=")
        if not eq or not name.strip():
            raise ParameterError(f"store entry selector {selector!r}: expected name=value pairs separated by commas")
        query[name.strip()] = _coerce(value.strip())
    return store, None, query
