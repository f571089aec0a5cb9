"""A store at an fsspec URL (``s3://``, ``gs://``, ``memory://``, ...): the same entries, checks
and lookups as a store directory (:mod:`hybridocc.formats.store`), on storage without renames.

Layout under the URL ``ROOT`` (docs/sweep.md, "Stores on object storage")::

    ROOT/store.json                      the marker, created by an exclusive put
    ROOT/index/<utc>-<token>.jsonl       index shards: each written whole, once (no appends)
    ROOT/entries/<key>/entry.json        published last, by an exclusive put
    ROOT/entries/<key>/<token>/<file>    the entry's files, under its writer's token

* **Whole or not at all** -- a writer uploads an entry's files under its own token
  (``host.pid.random``), then puts ``entry.json`` (which names the token and every file's
  SHA-256) *only if none is there* (S3 ``If-None-Match: *``; fsspec mode ``"xb"``).  Without
  ``entry.json`` an entry is missing, whatever objects lie under its key; writers never share
  a token, so two sweeps never mix files in one entry.
* **The index** -- shards of :meth:`append_index`, read in name order (their names start with
  the UTC time), the last line of a key winning, as in ``index.jsonl``.
* **Reading** -- :meth:`check` gets the current ``entry.json`` and lists the token's objects,
  and brings every file into the local read-through cache ``CACHE/<store id>/entries/<key>/``
  (``cache_dir``, else ``$HYBRIDOCC_STORE_CACHE``, else ``$XDG_CACHE_HOME/hybridocc/stores`` or
  ``~/.cache/hybridocc/stores``): a cached file is used again only while the object's size and
  ETag are those it was fetched with and its bytes still have the SHA-256 ``entry.json``
  records; anything else is fetched again and checked.  :func:`~hybridocc.formats.store.entry_problem`
  then runs on the cached copy.  A :class:`~hybridocc.formats.store.StoreEntry`'s ``path`` is
  that local directory.

Credentials and endpoints come from each backend's usual environment (for S3:
``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``, ``AWS_DEFAULT_REGION``, ``AWS_ENDPOINT_URL``)
or fsspec's ``FSSPEC_<PROTOCOL>_<OPTION>`` variables, so that every Dask worker opens the same
URL alike.  Backend errors (a missing bucket, no permission, no network) become InputFileError.
"""
import calendar
import json
import os
import re
import secrets
import shutil
import socket
import stat
import tempfile
import threading
import time
from pathlib import Path

from ..errors import InputFileError, ParameterError, StoreAccessError, StoreDependencyError
from ..io import file_digest
from ..io.atomic import pid_alive, write_bytes_atomic
from .store import Store
from .store_entry import (ENTRIES_DIR, ENTRY_FORMAT, ENTRY_NAME, MARKER_NAME, STORE_FORMAT, STORE_FORMAT_VERSION,
                          canonical_json, check_store_marker, entry_key, entry_problem, index_record, is_key, now_utc,
                          parse_index_lines)

__all__ = ["ObjectStore", "INDEX_DIR", "default_cache_dir", "split_url", "store_exists"]

INDEX_DIR = "index"
#: protocols whose fsspec file systems cache listings by default (a stale listing would hide an entry)
_LISTING_CACHES = ("s3", "s3a", "gs", "gcs")
#: the extra that brings each protocol's fsspec backend
_EXTRAS = {"s3": "s3", "s3a": "s3", "gs": "gcs", "gcs": "gcs"}


def default_cache_dir():
    """Where read-through copies of object-store entries go when no ``cache_dir`` is given."""
    explicit = os.environ.get("HYBRIDOCC_STORE_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hybridocc" / "stores"


def split_url(url):
    """``(protocol, path)`` of an fsspec URL; ``("", url)`` for a plain path."""
    protocol, sep, rest = str(url).partition("://")
    if not sep or not protocol.replace("+", "").replace("-", "").isalnum():
        return "", str(url)
    return protocol.lower(), rest


def _file_system(url):
    """``(fs, root path)`` of ``url`` through fsspec; StoreDependencyError when the backend is missing."""
    protocol, _ = split_url(url)
    try:
        import fsspec
    except ImportError as exc:
        raise StoreDependencyError(f"a store at {url} needs fsspec: pip install 'hybridocc[s3]' ({exc})") from None
    if not rest_of(url) or any(c in rest_of(url) for c in "*?[]"):
        raise ParameterError(f"store URL {url!r}: needs a bucket or folder after {protocol}://, without the "
                             "wildcards * ? [ ] (fsspec would expand them to other objects)")
    options = {"use_listings_cache": False} if protocol in _LISTING_CACHES else {}
    try:
        fs, root = fsspec.url_to_fs(url, **options)
    except ImportError as exc:
        extra = _EXTRAS.get(protocol)
        hint = f"pip install 'hybridocc[{extra}]'" if extra else f"install the fsspec backend of {protocol}://"
        raise StoreDependencyError(f"a store at {url} needs {hint} ({exc})") from None
    except (ValueError, TypeError) as exc:
        raise ParameterError(f"store URL {url!r}: {exc}") from None
    return fs, root.rstrip("/")


def rest_of(url):
    """What follows ``protocol://`` in ``url``, without trailing slashes."""
    return split_url(url)[1].rstrip("/")


#: exclusive puts on memory:// (one process's memory): its "xb" shows an empty object while open
_MEMORY_LOCK = threading.Lock()


def _plain_name(name):
    """Whether ``name`` is a file name an entry may list (no folder, no dot file, no '..')."""
    return (isinstance(name, str) and name != "" and os.path.basename(name) == name and not name.startswith(".")
            and "\\" not in name and "\x00" not in name and len(name.encode("utf-8", "replace")) <= 255)


#: a writer token: host name (letters, digits, '-', '_', dots between), pid, 8 hex digits
_TOKEN = re.compile(r"([A-Za-z0-9_-]+(?:\.[A-Za-z0-9_-]+)*)\.([0-9]{1,10})\.([0-9a-f]{8})")


def _token():
    host = re.sub(r"\.+", ".", re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname())).strip(".") or "host"
    return f"{host}.{os.getpid()}.{secrets.token_hex(4)}"


#: an index shard's name: UTC time to the microsecond, then the writer's token
_SHARD = re.compile(r"([0-9]{8}T[0-9]{12})Z-[A-Za-z0-9_.-]+\.jsonl")


def _stamp_us(name):
    """Microseconds since the epoch of a shard name's stamp."""
    stamp = _SHARD.fullmatch(name).group(1)
    return calendar.timegm(time.strptime(stamp[:15], "%Y%m%dT%H%M%S")) * 1000000 + int(stamp[15:])


def _format_stamp(us):
    seconds, micro = divmod(int(us), 1000000)
    return time.strftime("%Y%m%dT%H%M%S", time.gmtime(seconds)) + f"{micro:06d}Z"


def _token_owner(token):
    """``(host, pid)`` of a writer token ``host.pid.random``, or None when it is not one (so a
    token read from the store never names a path outside its entry)."""
    match = _TOKEN.fullmatch(token) if isinstance(token, str) else None
    return (match.group(1), int(match.group(2))) if match else None


def store_exists(url):
    """Whether the URL holds a store marker (``store.json``)."""
    fs, base = _file_system(url)
    try:
        return bool(fs.exists(f"{base}/{MARKER_NAME}"))
    except Exception as exc:  # noqa: BLE001 - each backend has its own errors
        raise InputFileError(f"{url}: cannot look up {MARKER_NAME} ({' '.join(str(exc).split())})") from None


class ObjectStore(Store):
    """A store at an fsspec URL (module docstring).  ``ObjectStore(url)`` opens an existing store;
    ``create=True`` creates it if missing; ``cache_dir`` is the read-through cache's root."""

    def __init__(self, root, *, create=False, cache_dir=None):
        self.url = str(root).rstrip("/")
        self.root = self.url
        self.created = False  # whether this call created the store (put its marker)
        self.fs, self._base = _file_system(self.url)
        marker = self._key_path(MARKER_NAME)
        if not self._exists(marker):
            if not create:
                raise InputFileError(f"{self.url}: not a hybridocc store (no {MARKER_NAME})")
            meta = {"format": STORE_FORMAT, "version": STORE_FORMAT_VERSION, "id": secrets.token_hex(16),
                    "created_utc": now_utc()}
            self.created = self._put(marker, (json.dumps(meta, sort_keys=True, indent=2) + "\n").encode("utf-8"),
                                     exclusive=True)
        self.id = check_store_marker(self._read_json(marker), f"{self.url}/{MARKER_NAME}")
        self.cache_root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self._validated = {}

    def __repr__(self):
        return f"ObjectStore({self.url!r})"

    # ------------------------------------------------------------ the backend, errors made ours

    def _key_path(self, *parts):
        return "/".join((self._base, *parts))

    def _call(self, what, path, function, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except (FileExistsError, FileNotFoundError):
            raise
        except Exception as exc:  # noqa: BLE001 - botocore, aiohttp, gcsfs: each backend has its own
            raise self._error(what, path, exc) from None

    def _error(self, what, path, exc):
        """A backend failure as ours: InputFileError where access is refused (no retry helps),
        else StoreAccessError (an InputFileError that a sweep tries again)."""
        text = f"{self._url_of(path)}: cannot {what} ({' '.join(str(exc).split())})"
        return InputFileError(text) if isinstance(exc, PermissionError) else StoreAccessError(text)

    def _url_of(self, path):
        return self.url + path[len(self._base):] if path.startswith(self._base) else path

    def _exists(self, path):
        self.fs.invalidate_cache(path)
        return self._call("look up", path, self.fs.exists, path)

    def _read(self, path):
        return self._call("read", path, self.fs.cat_file, path)

    def _read_json(self, path):
        try:
            data = self._read(path)
        except FileNotFoundError:
            raise InputFileError(f"{self._url_of(path)}: missing") from None
        try:
            return json.loads(data.decode("utf-8"))
        except ValueError as exc:
            raise InputFileError(f"{self._url_of(path)}: invalid JSON ({exc})") from None

    def _put(self, path, data, *, exclusive=False):
        """Upload ``data`` to ``path``; ``exclusive``: only if no object is there.  Returns whether
        the object there is this call's (False: ``exclusive`` found one, left as it was).  A
        backend without an exclusive create (fsspec mode ``"xb"``) gets look-then-put."""
        if exclusive and self.fs.protocol in ("memory", ("memory",)):
            with _MEMORY_LOCK:  # one process's memory: a lock makes look-then-put atomic
                if self.fs.exists(path):
                    return False
                self.fs.pipe_file(path, data)
                return True
        if exclusive:
            try:
                with self.fs.open(path, "xb") as handle:
                    handle.write(data)
                return True
            except FileExistsError:
                return False
            except (NotImplementedError, ValueError, TypeError):
                if self._exists(path):  # no "xb" here: not atomic against a writer racing in between
                    return False
            except Exception as exc:  # noqa: BLE001 - a 409 (a conflicting conditional put) or the backend's own
                if self._exists(path):
                    return False  # another writer's put won
                raise self._error("write", path, exc) from None
        self._call("write", path, self.fs.pipe_file, path, data)
        return True

    def _list(self, path, *, detail=False):
        """The objects directly under ``path`` (names, or ``{name: info}`` with ``detail``)."""
        self.fs.invalidate_cache(path)
        try:
            found = self._call("list", path, self.fs.ls, path, detail=True)
        except FileNotFoundError:
            return {} if detail else []
        items = {os.path.basename(item["name"].rstrip("/")): item for item in found}
        return items if detail else sorted(items)

    def _remove(self, paths):
        paths = [p for p in paths if p]
        if paths:
            try:
                self._call("delete", paths[0], self.fs.rm, paths)
            except FileNotFoundError:
                pass

    def entry_count(self):
        """How many entries and index shards the store holds (0: only its marker)."""
        return len(self.keys()) + len(self._shards())

    def remove_marker(self):
        """Delete ``store.json`` (what creating the store wrote)."""
        self._remove([self._key_path(MARKER_NAME)])

    # ------------------------------------------------------------ entries

    def where(self, key):
        return f"{self.url}/{ENTRIES_DIR}/{key}"

    def path(self, key):
        """The local directory of ``key``'s read-through copy (whether or not it exists)."""
        return self.cache_root / self.id / ENTRIES_DIR / key

    def keys(self):
        """Keys of every entry that has an ``entry.json`` (valid or not), sorted; objects under a
        key without one are an unpublished write, not an entry."""
        self.fs.invalidate_cache(self._key_path(ENTRIES_DIR))
        try:
            found = self._call("list", self._key_path(ENTRIES_DIR), self.fs.find, self._key_path(ENTRIES_DIR))
        except FileNotFoundError:
            return []
        prefix = self._key_path(ENTRIES_DIR) + "/"
        keys = set()
        for name in found:
            rest = name[len(prefix):].split("/") if name.startswith(prefix) else []
            if len(rest) == 2 and rest[1] == ENTRY_NAME and is_key(rest[0]):
                keys.add(rest[0])
        return sorted(keys)

    def _entry_meta(self, key):
        try:
            meta = json.loads(self._read(self._key_path(ENTRIES_DIR, key, ENTRY_NAME)).decode("utf-8"))
        except (FileNotFoundError, ValueError, InputFileError):
            return None
        return meta if isinstance(meta, dict) else None

    def _entry_metas(self, keys):
        """``{key: parsed entry.json or None}``, fetched together (one round of requests)."""
        paths = {self._key_path(ENTRIES_DIR, k, ENTRY_NAME): k for k in keys}
        if not paths:
            return {}
        data = self._call("read", next(iter(paths)), self.fs.cat, list(paths), on_error="return")
        metas = {}
        for path, key in paths.items():
            blob = data.get(path)
            if isinstance(blob, Exception) and not isinstance(blob, FileNotFoundError):
                raise self._error("read", path, blob)
            try:
                meta = json.loads(blob.decode("utf-8")) if isinstance(blob, bytes) else None
            except ValueError:
                meta = None
            metas[key] = meta if isinstance(meta, dict) else None
        return metas

    def read_meta(self, key):
        """``key``'s ``entry.json``: the one :meth:`check` last found valid, else the store's."""
        if key in self._validated:
            return self._validated[key]
        return self._read_json(self._key_path(ENTRIES_DIR, key, ENTRY_NAME))

    def check(self, key):
        """``(status, reason)`` as :meth:`Store.check`; brings the entry's files into the cache."""
        self._validated.pop(key, None)
        try:
            blob = self._read(self._key_path(ENTRIES_DIR, key, ENTRY_NAME))
        except FileNotFoundError:
            return "missing", f"no {ENTRY_NAME}"
        try:
            meta = json.loads(blob.decode("utf-8"))
            if meta.get("format") != ENTRY_FORMAT or meta.get("key") != key:
                return "damaged", f"{ENTRY_NAME} is not this entry's"
            if entry_key(meta["inputs"]) != key:
                return "damaged", "the recorded inputs do not hash to the key"
            files, token = dict(meta["files"]), meta["objects"]
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            return "damaged", f"unreadable {ENTRY_NAME} ({exc})"
        if not isinstance(token, str) or _token_owner(token) is None:
            return "damaged", f"{ENTRY_NAME} names no valid objects folder"
        bad = [name for name in files if not _plain_name(name)]
        if bad:
            return "damaged", f"{ENTRY_NAME} lists a file name that is not a plain name: {bad[0]!r}"
        objects = self._list(self._key_path(ENTRIES_DIR, key, token), detail=True)
        local = self._cache_folder(key)
        fetched = self._fetched(local)
        for name, digest in sorted(files.items()):
            info = objects.get(name)
            if info is None or info.get("type", "file") != "file":
                return "damaged", f"{name} is missing"
            identity = [token, info.get("size"), info.get("ETag") or info.get("etag") or info.get("md5Hash")]
            cached = local / name
            if fetched.get(name) != identity or identity[2] is None or not self._digest_is(cached, digest):
                problem = self._fetch(self._key_path(ENTRIES_DIR, key, token, name), cached, digest)
                if problem:
                    return "damaged", f"{name} {problem}"
                fetched[name] = identity
        for stale in set(os.listdir(local)) - set(files):
            if not stale.startswith(".") and stat.S_ISREG(os.lstat(local / stale).st_mode):
                (local / stale).unlink(missing_ok=True)  # a file of an earlier version of the entry
        write_bytes_atomic(local / ".fetched.json", canonical_json(fetched).encode("ascii"))
        problem = entry_problem(local, meta)
        if problem:
            return "damaged", problem
        self._validated[key] = meta
        return "valid", ""

    def _cache_folder(self, key):
        """``key``'s folder in the read-through cache, created where missing; every folder below
        the cache root must be a real folder (a symlink there could make the cache write or delete
        files elsewhere): else InputFileError."""
        folder = self.cache_root
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for part in (self.id, ENTRIES_DIR, key):
                folder = folder / part
                try:
                    os.mkdir(folder, 0o700)
                except FileExistsError:
                    pass
                if not stat.S_ISDIR(os.lstat(folder).st_mode):
                    raise InputFileError(f"{folder}: the store's read-through cache holds something that is not a "
                                         "folder here (a symlink?); remove it")
        except OSError as exc:
            raise InputFileError(f"{folder}: cannot create the read-through cache ({exc.strerror or exc})") from None
        return folder

    def _fetch(self, path, cached, digest):
        """Download the object ``path`` into the cached file ``cached`` (streamed into a temporary
        beside it, hashed, then renamed); "" when its SHA-256 is ``digest``, else why not."""
        if os.path.lexists(cached) and not stat.S_ISREG(os.lstat(cached).st_mode):
            raise InputFileError(f"{cached}: the store's read-through cache holds something that is not a regular "
                                 "file here; remove it")
        part = cached.with_name(f".{cached.name}.{secrets.token_hex(4)}.part")
        try:
            try:
                self._call("read", path, self.fs.get_file, path, os.fspath(part))
            except FileNotFoundError:
                return "is missing"
            if file_digest(part) != digest:
                return "does not match its recorded SHA-256"
            os.replace(part, cached)
            return ""
        except OSError as exc:
            raise InputFileError(f"{cached}: cannot write the read-through cache ({exc.strerror or exc})") from None
        finally:
            if os.path.lexists(part):
                os.unlink(part)

    @staticmethod
    def _fetched(local):
        try:
            with open(local / ".fetched.json", "rb") as handle:
                fetched = json.loads(handle.read().decode("ascii"))
            return fetched if isinstance(fetched, dict) else {}
        except (OSError, ValueError):
            return {}

    @staticmethod
    def _digest_is(path, digest):
        try:
            return path.is_file() and not path.is_symlink() and file_digest(path) == digest
        except OSError:
            return False

    # ------------------------------------------------------------ the index (shards)

    def _shards(self):
        """The names of the index shards, in the order written (objects of other names under
        ``index/`` are not this store's: neither read nor removed)."""
        return [name for name in self._list(self._key_path(INDEX_DIR)) if _SHARD.fullmatch(name)]

    def _parsed_lines(self):
        lines, _ = self._read_shards()
        return lines

    def _read_shards(self):
        """``((kept lines, unparsed count), shard names read)``.  A listed shard gone before it
        is read (a compaction replaced it meanwhile) means the listing is out of date: list and
        read again, so that no reader sees an index without the compacted shard's lines."""
        for _ in range(5):
            names = self._shards()
            paths = [self._key_path(INDEX_DIR, n) for n in names]
            data = self._call("read", self._key_path(INDEX_DIR), self.fs.cat, paths, on_error="return") if paths else {}
            blobs = [data.get(path) for path in paths]
            for path, blob in zip(paths, blobs):
                if isinstance(blob, Exception) and not isinstance(blob, FileNotFoundError):
                    raise self._error("read", path, blob)
            if all(isinstance(blob, bytes) for blob in blobs):
                break
        else:
            raise StoreAccessError(f"{self.url}/{INDEX_DIR}: the index shards keep changing while read")
        lines = [line for blob in blobs for line in blob.decode("utf-8", errors="replace").splitlines()]
        return parse_index_lines(lines), names

    def _write_shard(self, text, *, after=(), stamp=None):
        """Put a new shard.  Its name starts with a UTC time to the microsecond: now, or the
        microsecond after the newest of the shards ``after`` (those just listed) where that is
        later -- a clock behind, or a shard stamped ahead, cannot make a new shard sort before an
        older one.  A compaction passes ``stamp``, the newest replaced shard's own, so that
        shards written after its listing still sort after it."""
        if stamp is None:
            newest = max((_stamp_us(n) for n in after), default=0)
            stamp = _format_stamp(max(int(time.time() * 1e6), newest + 1))
        name = f"{stamp}-{_token()}.jsonl"
        self._put(self._key_path(INDEX_DIR, name), text.encode("utf-8"), exclusive=True)
        return name

    def _replace_shards(self, names, text):
        """One shard holding ``text`` instead of the shards ``names`` (all read)."""
        self._write_shard(text, stamp=_format_stamp(max(_stamp_us(n) for n in names)) if names else None)
        self._remove([self._key_path(INDEX_DIR, n) for n in names])

    def append_index(self, records):
        """Add index lines (dicts) as one new shard (one listing and one put: no shard is read,
        so a sweep's appends stay linear in its entries).  Lines that do not parse are dropped
        by the next :meth:`compact_index`, which a sweep runs at its end."""
        if not records:
            return
        self._write_shard("".join(canonical_json(r) + "\n" for r in records), after=self._shards())

    def compact_index(self):
        """Replace the shards read by one shard of their lines that parse (readers meanwhile see
        every line at least once; shards written meanwhile stay).  Returns the number of shards
        replaced (0 where one shard of lines that all parse is there)."""
        (kept, unparsed), names = self._read_shards()
        if len(names) <= 1 and not unparsed:
            return 0
        self._replace_shards(names, "".join(line + "\n" for line in kept))
        return len(names)

    def rebuild_index(self):
        """One shard of the valid entries' records replacing every shard; returns their number."""
        names = self._shards()
        lines = [canonical_json(index_record(self.read_meta(k))) + "\n" for k in self.keys() if self.check(k)[0] == "valid"]
        self._write_shard("".join(lines), after=names)  # newer than every shard it replaces
        self._remove([self._key_path(INDEX_DIR, n) for n in names])
        return len(lines)

    # ------------------------------------------------------------ writing entries

    def staging_dir(self, key):
        """A new, empty local directory the entry's files are written into before the upload."""
        return Path(tempfile.mkdtemp(prefix=f"hybridocc-entry-{key[:16]}-"))

    def clean_staging(self):
        """Remove objects folders of unpublished writes left by dead processes of this host (not
        named by their key's ``entry.json``); returns their number."""
        host_token, removed = (_token_owner(_token()) or ("",))[0], 0
        self.fs.invalidate_cache(self._key_path(ENTRIES_DIR))
        try:
            found = self._call("list", self._key_path(ENTRIES_DIR), self.fs.find, self._key_path(ENTRIES_DIR))
        except FileNotFoundError:
            return 0
        prefix = self._key_path(ENTRIES_DIR) + "/"
        candidates = {}
        for name in found:
            rest = name[len(prefix):].split("/") if name.startswith(prefix) else []
            if len(rest) == 3 and is_key(rest[0]):
                owner = _token_owner(rest[1])
                if owner and host_token and owner[0] == host_token and owner[1] != os.getpid() and not pid_alive(owner[1]):
                    candidates.setdefault(rest[0], set()).add(rest[1])
        metas = self._entry_metas(list(candidates))
        for key, tokens in candidates.items():
            named = (metas.get(key) or {}).get("objects")
            for token in tokens - {named}:
                self._remove_objects(key, token)
                removed += 1
        return removed

    def _remove_objects(self, key, token):
        folder = self._key_path(ENTRIES_DIR, key, token)
        try:
            paths = self._call("list", folder, self.fs.find, folder)
        except FileNotFoundError:
            return
        self._remove(list(paths))

    def discard(self, key, *, only_if=None):
        """Delete ``key``'s ``entry.json`` and its objects; with ``only_if`` (entry.json bytes),
        only while the entry.json there is still that one."""
        path = self._key_path(ENTRIES_DIR, key, ENTRY_NAME)
        try:
            current = self._read(path)
        except FileNotFoundError:
            return
        if only_if is not None and current != only_if:
            return
        try:
            token = json.loads(current.decode("utf-8")).get("objects")
        except (ValueError, AttributeError):
            token = None
        self._remove([path])
        self._validated.pop(key, None)
        if isinstance(token, str) and _token_owner(token):
            self._remove_objects(key, token)

    def write_entry(self, key, meta, writer):
        """As :meth:`Store.write_entry`: ``writer(directory)`` writes the files into a local
        staging directory; they are uploaded under a new token, then ``entry.json`` is put where
        none is.  A valid entry found there is kept (and its meta returned) when its digests are
        these; a damaged one is discarded and the put tried again."""
        staging, token = self.staging_dir(key), _token()
        uploaded = False
        try:
            meta = dict(meta, **writer(staging))
            names = sorted(n for n in os.listdir(staging) if not n.startswith("."))
            meta["files"] = {name: file_digest(staging / name) for name in names}
            meta.update(format=ENTRY_FORMAT, key=key, written_utc=now_utc(), objects=token)
            if entry_key(meta["inputs"]) != key:
                raise ParameterError(f"entry inputs do not hash to the key {key[:16]}")
            uploaded = True
            for name in names:
                target = self._key_path(ENTRIES_DIR, key, token, name)
                self._call("write", target, self.fs.put_file, os.fspath(staging / name), target)
            data = (json.dumps(meta, sort_keys=True, indent=2, allow_nan=False) + "\n").encode("utf-8")
            for _ in range(3):
                if self._put(self._key_path(ENTRIES_DIR, key, ENTRY_NAME), data, exclusive=True):
                    return meta
                status, _ = self.check(key)
                if status == "valid":
                    existing = self.read_meta(key)
                    if existing["digests"] != meta["digests"]:
                        raise InputFileError(f"{self.url}/{ENTRIES_DIR}/{key}: an entry with the same key but other "
                                             "bits exists; the output is not reproducible on this worker")
                    self._remove_objects(key, token)
                    return existing
                try:
                    seen = self._read(self._key_path(ENTRIES_DIR, key, ENTRY_NAME))
                except FileNotFoundError:
                    continue
                self.discard(key, only_if=seen)  # damaged: replace it, unless another writer did meanwhile
            raise InputFileError(f"{self.url}/{ENTRIES_DIR}/{key}: entry.json could not be published")
        except BaseException:
            if uploaded:
                try:
                    self._remove_objects(key, token)
                except Exception:  # noqa: BLE001 - the original error matters; the orphan is cleaned later
                    pass
            raise
        finally:
            shutil.rmtree(staging, ignore_errors=True)


