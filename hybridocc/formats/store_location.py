"""Where a store is: a directory (a path or ``file://`` URL) or an fsspec URL of an object store
(``s3://``, ``gs://``, ``memory://``), and the entry references ``STORE#KEY`` /
``STORE#name=value,...`` that name one of its entries (docs/sweep.md).
"""
import os

from ..errors import ParameterError
from .object_store import ObjectStore
from .store import MARKER_NAME, Store, local_root

__all__ = ["is_store_url", "open_store", "parse_entry_reference"]


def is_store_url(location):
    """Whether ``location`` is an fsspec URL of an object store (``s3://``, ``gs://``,
    ``memory://``, ...); a plain path and a ``file://`` URL are store directories."""
    if not isinstance(location, str):
        return False
    protocol, sep, _ = location.partition("://")
    return bool(sep) and protocol.replace("+", "").replace("-", "").isalnum() and protocol.lower() not in ("file", "local")


def open_store(location, *, create=False, cache_dir=None):
    """The store at ``location``: a :class:`Store` for a directory (a path or ``file://`` URL),
    an :class:`~hybridocc.formats.object_store.ObjectStore` for any other fsspec URL
    (``s3://bucket/refs``, ``gs://...``, ``memory://...``), whose entries are read through the
    local cache ``cache_dir`` (docs/sweep.md, "Stores on object storage")."""
    if isinstance(location, Store):
        return location
    if is_store_url(location):
        return ObjectStore(location, create=create, cache_dir=cache_dir)
    return Store(location, create=create)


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


def parse_entry_reference(text, *, cache_dir=None):
    """``(Store, key or None, query)`` of ``STORE#KEY`` or ``STORE#name=value,name=value``, STORE a
    directory or an object-store URL (:func:`open_store`; ``cache_dir`` its read-through cache);
    None when ``text`` holds no ``#`` or the part before it is neither a store directory nor a URL."""
    text = os.fspath(text)
    root, sep, selector = text.rpartition("#")
    if not sep:
        return None
    if is_store_url(root):
        store = ObjectStore(root, cache_dir=cache_dir)  # raises when the URL holds no store: a URL is no file name
    elif os.path.isfile(os.path.join(local_root(root), MARKER_NAME)):
        store = Store(root)
    else:
        return None
    if "=" not in selector:
        return store, selector, {}
    query = {}
    for part in selector.split(","):
        name, eq, value = part.partition("=")
        if not eq or not name.strip():
            raise ParameterError(f"store entry selector {selector!r}: expected name=value pairs separated by commas")
        query[name.strip()] = _coerce(value.strip())
    return store, None, query
