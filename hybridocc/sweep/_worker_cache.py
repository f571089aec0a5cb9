"""What a sweep worker keeps between entries: loaded scenes, probes and sampled light lists.

A worker process runs many entries one after another, and consecutive entries often share a
scene, a probe and a light list (an axis of lights or shadow resolutions over one scene).
:class:`WorkerCache` keeps them, least recently used out first, within a budget of bytes: the
bytes of the NumPy arrays the kept objects hold (:func:`held_bytes`).  The default budget
(:func:`default_budget`) is :data:`CACHE_SHARE` of the memory available when the worker's
cache is first used.  An object larger than the whole budget is used and not kept.

What is kept, and under which key:

* a **scene** -- the :class:`~hybridocc.model.scene.Scene` and the description
  :func:`hybridocc.inputs.resolve_scene` gives of it (what a manifest records) -- by its source
  (a built-in name, or the absolute path of a mesh file), its crease angle and, for a file, the
  SHA-256 of the file's bytes: a changed file is another key, so it is loaded again.  The files
  a mesh names (a material library, a texture) may change without the mesh file: a scene found
  in the cache is also checked against the geometry digest the entry was planned with, and
  loaded again where it differs (the entry is then refused if it still differs, as without the
  cache: :func:`hybridocc.sweep.entry.produce`);
* a **probe** -- the unturned :class:`~hybridocc.model.probe.Probe` -- by its source
  (``default``, ``uniform[:R]`` or an absolute path), its layout and, for a file, its SHA-256;
  a probe found is checked against the planned radiance digest in the same way;
* a **light list** -- the :class:`~hybridocc.model.lights.Lights` sampled from a probe and the
  probe's description, both from :func:`hybridocc.inputs.resolve_lights` -- by the probe's key
  and radiance digest, the probe rotation and the number of lights.

Scenes, probes and lights are immutable (read-only arrays), so an entry cannot change what the
next one finds.  Nothing here prints.
"""
import os
import threading
from collections import OrderedDict

import numpy as np

from ..inputs import available_memory, resolve_lights, resolve_scene
from ..io import file_digest
from .planning import resolve_probe_source

#: the default budget: this share of the memory available (MemAvailable) when a worker's cache is
#: first used.  An entry may plan to use 80 % of a worker's available memory
#: (:data:`hybridocc.sweep.run.MEMORY_SHARE`); an entry that the render refuses while the cache
#: holds memory is tried again with the cache emptied (:func:`hybridocc.sweep.entry.produce`).
CACHE_SHARE = 0.25


def default_budget():
    """Bytes a worker's cache may hold: :data:`CACHE_SHARE` of the memory available now."""
    return int(CACHE_SHARE * available_memory())


def held_bytes(obj):
    """Bytes of the NumPy arrays ``obj`` holds: an array itself, the arrays among a tuple's or
    list's items, and those among an object's attributes (a Scene's vertices, faces, normals,
    albedo, uv, face_texture and its textures' images; a Probe's radiance; a Lights' directions
    and irradiance), through containers and objects a few levels deep.  Each array counts once."""
    seen, total = set(), 0

    def arrays(value, depth):
        if isinstance(value, np.ndarray):
            yield value
        elif depth and isinstance(value, (tuple, list)):
            for item in value:
                yield from arrays(item, depth - 1)
        elif depth and hasattr(value, "__dict__") and not isinstance(value, type):
            for item in vars(value).values():
                yield from arrays(item, depth - 1)

    for array in arrays(obj, 5):
        if id(array) not in seen:
            seen.add(id(array))
            total += int(array.nbytes)
    return total


class WorkerCache:
    """A least-recently-used store of loaded inputs, bounded by :func:`held_bytes`.

    ``budget`` : bytes it may hold (None: :func:`default_budget` at the first lookup; 0 keeps
    nothing: every lookup loads).  ``bytes`` : the bytes held now; ``hits``, ``misses``,
    ``evictions`` : counts since it was made.  Thread-safe (a cluster of threads shares one).
    """

    def __init__(self, budget=None):
        self.budget = None if budget is None else max(0, int(budget))
        self.bytes = 0
        self.hits = self.misses = self.evictions = 0
        self._items = OrderedDict()  # key -> (value, bytes)
        self._lock = threading.RLock()

    def __len__(self):
        return len(self._items)

    def __contains__(self, key):
        return key in self._items

    def keys(self):
        """The keys held, least recently used first."""
        with self._lock:
            return list(self._items)

    def clear(self):
        """Drop everything held."""
        with self._lock:
            self._items.clear()
            self.bytes = 0

    def lookup(self, key, load, check=None):
        """``(value, hit)``: the value kept under ``key`` when ``check(value)`` holds for it (or
        no check is given), else ``load()``'s, kept (evicting the least recently used) if it fits
        in the budget."""
        with self._lock:
            if self.budget is None:
                self.budget = default_budget()
            held = self._items.get(key)
            if held is not None and (check is None or check(held[0])):
                self._items.move_to_end(key)
                self.hits += 1
                return held[0], True
            self._drop(key)
        value = load()  # outside the lock: another thread's lookups go on meanwhile
        size = held_bytes(value)
        with self._lock:
            self.misses += 1
            self._drop(key)
            if size <= self.budget:
                self._items[key] = (value, size)
                self.bytes += size
                while self.bytes > self.budget:
                    _, (_, freed) = self._items.popitem(last=False)
                    self.bytes -= freed
                    self.evictions += 1
        return value, False

    def _drop(self, key):
        held = self._items.pop(key, None)
        if held is not None:
            self.bytes -= held[1]

    # -- the three kinds of input --------------------------------------------------------------

    def scene(self, source, crease_angle, geometry_sha256=None):
        """``((Scene, description), hit)`` of a built-in scene name or a mesh file's absolute path,
        loaded by :func:`hybridocc.inputs.resolve_scene`; a kept scene whose digest is not
        ``geometry_sha256`` (when given) is loaded again."""
        key = ("scene", source, float(crease_angle), _content(source))
        return self.lookup(key, lambda: resolve_scene(source, crease_angle),
                           check=None if geometry_sha256 is None else lambda v: v[0].digest() == geometry_sha256)

    def probe(self, source, layout, radiance_sha256=None):
        """``(Probe, hit)``: the unturned probe of a sweep's probe source (``default``,
        ``uniform[:R]`` or an absolute path; :func:`hybridocc.sweep.planning.resolve_probe_source`);
        a kept probe whose radiance digest is not ``radiance_sha256`` (when given) is loaded again."""
        key = ("probe", source, layout, _content(source))
        return self.lookup(key, lambda: resolve_probe_source(source, layout)[0],
                           check=None if radiance_sha256 is None else lambda p: p.radiance_digest() == radiance_sha256)

    def lights(self, source, layout, probe, count, rotation):
        """``((Lights, description), hit)``: ``count`` lights sampled from ``probe`` (the one
        :meth:`probe` gave for ``source``, ``layout``) turned by ``rotation`` degrees, and the
        probe's description, as :func:`hybridocc.inputs.resolve_lights` makes them."""
        key = ("lights", source, layout, _content(source), probe.radiance_digest(), float(probe.rotation),
               float(rotation), int(count))

        def load():
            _, lights, info = resolve_lights(probe, None, count, layout, rotation=rotation)
            return lights, info

        return self.lookup(key, load)


def _content(source):
    """The SHA-256 of the file ``source`` names (an absolute path), or None for a built-in name."""
    return file_digest(source) if os.path.isabs(source) else None


_worker_cache = None
_worker_lock = threading.Lock()


def worker_cache():
    """This process's cache (made on first use, with the default budget)."""
    global _worker_cache
    with _worker_lock:
        if _worker_cache is None:
            _worker_cache = WorkerCache()
        return _worker_cache
