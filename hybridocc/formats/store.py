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
import json
import os
import secrets
import shutil
import socket
from pathlib import Path

from ..errors import InputFileError, ParameterError
from ..io import check_input_file, file_digest, read_json, write_json
from ..io.atomic import fsync_dir, pid_alive, write_bytes_atomic
from .store_entry import (ENTRIES_DIR, ENTRY_FORMAT, ENTRY_NAME, INDEX_FIELDS, MARKER_NAME, PARAMETER_ALIASES,
                          POINT_PARAMETERS, REQUIRED_FILES, STORE_FORMAT, STORE_FORMAT_VERSION, StoreEntry,
                          canonical_json, check_store_marker, entry_key, entry_problem, index_record, is_key, now_utc,
                          parse_index_lines)

__all__ = ["STORE_FORMAT", "STORE_FORMAT_VERSION", "ENTRY_NAME", "ENTRY_FORMAT", "MARKER_NAME", "ENTRIES_DIR",
           "REQUIRED_FILES", "POINT_PARAMETERS", "INDEX_FIELDS", "PARAMETER_ALIASES", "INDEX_NAME", "STAGING_DIR",
           "Store", "StoreEntry", "entry_key", "canonical_json", "entry_problem", "index_record", "local_root",
           "describe_matches", "how_to_produce"]

INDEX_NAME = "index.jsonl"
STAGING_DIR = "staging"
MIN_PREFIX = 8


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


def local_root(location):
    """The directory of a plain path or ``file://`` URL."""
    text = os.fspath(location)
    if isinstance(text, str) and text.lower().startswith("file://"):
        text = text[len("file://"):]
    return Path(text).absolute()


class Store:
    """A store directory (module docstring).  ``Store(root)`` opens an existing store;
    ``Store(root, create=True)`` creates it (with its parents) if missing; ``root`` may be a
    ``file://`` URL.  ``cache_dir`` is for the signature that :class:`~hybridocc.formats.
    object_store.ObjectStore` shares: a directory store reads its entries in place.  Any
    location, URL or path: :func:`hybridocc.formats.store_location.open_store`."""

    def __init__(self, root, *, create=False, cache_dir=None):
        self.root = local_root(root)
        self.url = str(self.root)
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
                                "id": secrets.token_hex(16), "created_utc": now_utc()}, exclusive=True)

        self.id = check_store_marker(read_json(marker), marker)

    def __repr__(self):
        return f"Store({str(self.root)!r})"

    # ---------------------------------------------------------------- entries on disk

    def where(self, key):
        """Where the entry ``key`` is, as messages name it (its directory)."""
        return self.path(key)

    def path(self, key):
        """Directory of the entry ``key`` (whether or not it exists)."""
        return self.root / ENTRIES_DIR / key

    def keys(self):
        """Keys of every entry directory (valid or not), sorted."""
        try:
            return sorted(name for name in os.listdir(self.root / ENTRIES_DIR) if is_key(name))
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
        if is_key(text):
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
            raise InputFileError(f"{self.where(key)}: store entry is {status} ({reason}); run the sweep again")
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
        return parse_index_lines(lines)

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

    def _entry_metas(self, keys):
        """``{key: parsed entry.json or None}`` of ``keys`` (:meth:`_entry_meta` of each)."""
        return {key: self._entry_meta(key) for key in keys}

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
        metas = self._entry_metas(list(lines))
        for key, record in lines.items():
            meta = metas[key]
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
            raise ParameterError(f"{self.url}: no store entry matches {described}{note}; {how_to_produce(self.url, query)}")
        if len(found) > 1:
            raise ParameterError(f"{self.url}: {len(found)} store entries match {described}; "
                                 + describe_matches(self.url, query, found))
        entry = self.entry(found[0]["key"])
        if not _matches(entry.parameters, query):  # the entry changed since the index was read
            raise InputFileError(f"{self.where(entry.key)}: the store entry's {ENTRY_NAME} does not match {described}; "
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
            if pid != os.getpid() and not pid_alive(pid):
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
            meta.update(format=ENTRY_FORMAT, key=key, written_utc=now_utc())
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


def _selector_text(query):
    return ",".join(f"{name}={_text_of(value)}" for name, value in query.items())


def _text_of(value):
    """A parameter value as a selector writes it (what :func:`_coerce` reads back)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value), separators=(",", ":"))
    return str(value)


#: matches listed by an ambiguous lookup (the rest are counted)
LISTED_MATCHES = 12


def describe_matches(url, query, found):
    """What tells the index records ``found`` (all matching ``query``) apart, one line each with
    the selector that names it, and how to name one."""
    names = sorted({n for r in found for n, v in r["parameters"].items()
                    if any(o["parameters"].get(n) != v for o in found)})
    lines = [f"they differ in {', '.join(names) or 'nothing but their inputs (scene or probe files)'}:"]
    for record in found[:LISTED_MATCHES]:
        extra = {n: record["parameters"].get(n) for n in names if n not in query}
        nameable = names and not any(isinstance(v, (list, tuple, dict)) for v in {**query, **extra}.values())
        # a selector splits on commas: a list value (shadow_maps=[0,1]) can only be named by key
        selector = _selector_text(dict(query, **extra)) if nameable else record["key"][:16]
        lines.append(f"  {record['key'][:16]}  {url}#{selector}")
    if len(found) > LISTED_MATCHES:
        lines.append(f"  ... and {len(found) - LISTED_MATCHES} more")
    lines.append(f"name one by its key prefix ({url}#{found[0]['key'][:16]}) or add the parameters that tell it apart")
    return "\n".join(lines)


def how_to_produce(url, query):
    """How to put the entry ``query`` describes into the store at ``url``: the sweep command and
    a spec of one ``[[entries]]`` table holding the query's values (TOML; a value TOML cannot
    write, such as None, is left to the spec's author)."""
    lines = ["  [[entries]]"]
    for name, value in query.items():
        if value is not None and not isinstance(value, dict):
            lines.append(f"  {name} = {json.dumps(list(value) if isinstance(value, tuple) else value)}")
    return (f"produce it with `hybridocc sweep SPEC --out {url}` (docs/sweep.md), SPEC a TOML file holding:\n"
            + "\n".join(lines))
