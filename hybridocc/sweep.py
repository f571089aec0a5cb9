"""Sweeps: many renders, truths and exports into one content-addressed store, run on Dask.

A *spec* (TOML, docs/sweep.md) names values; :func:`plan` turns it into entries, each with the
key of :mod:`hybridocc.formats.store`; :func:`run_sweep` renders the entries the store lacks (or holds
damaged) on a ``dask.distributed`` cluster -- by default a local one sized to the machine --,
retries a failing entry once and reports it in the summary without stopping the others.
:func:`verify_store` renders a sample of a store's entries again and compares their bits.

Dask (``dask``, ``distributed``) is the optional extra ``dist``: it is imported only when a
sweep runs.  The library prints nothing; ``progress=True`` shows a tqdm bar over entries on
stderr.
"""
import itertools
import json
import logging
import math
import os
import shutil
import socket
import sys
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numba

from ._version import __version__
from .animation.builtin import BUILTIN_ANIMATIONS
from .animation.render import get_animation, iter_render_animation
from .errors import DistDependencyError, HybridoccError, InputFileError, ParameterError
from .formats.oracle import export, parse_shadow_maps
from .formats.render import write_render
from .formats.store import PARAMETER_ALIASES, Store, entry_key, index_record
from .formats.truth import write_truth
from .io import read_json
from .io.digest import json_default
from .model.camera import Camera, frame_bounds
from .model.probe import uniform_probe
from .pipeline import OUTPUT_FORMAT_VERSION, RenderSettings, render, resolve_probe
from .scenes import BUILTIN_SCENES, get_scene
from .truth.render import TruthSettings, render_truth

__all__ = ["METHODS", "AXES", "Spec", "load_spec", "parse_spec", "plan", "run_sweep", "verify_store",
           "SweepSummary", "StoreVerifyReport", "DistDependencyError", "execute_entry", "DEFAULT_PROCESSES"]

METHODS = ("render", "truth", "export")
#: the local cluster's default: worker processes with one Numba thread each (True) or one
#: process with worker threads (False); chosen by the benchmark in docs/sweep.md
DEFAULT_PROCESSES = True
#: probe width of the named probe ``uniform`` (``uniform:R`` = radiance R)
UNIFORM_PROBE_WIDTH = 256
_SPEC_TABLES = ("sweep", "fixed", "axes", "entries")
_SPECIAL = ("method", "scene", "probe", "probe_layout", "frame", "size", "shadow_maps")
#: settings that change no output bit: left out of keys and parameters
_PERFORMANCE_ONLY = ("shadow_batch_size", "ray_batch")
#: TruthSettings fields that a truth level does not read (left at their defaults)
_TRUTH_UNUSED = {"probe": ("lights",), "lights": ("samples", "repeats", "tolerance", "max_samples", "seed")}


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise DistDependencyError("sweeps run on Dask: pip install 'hybridocc[dist]' "
                                  f"(dask and distributed; import failed: {exc})") from None
    return distributed


def _render_fields():
    return {f.name for f in fields(RenderSettings)}


def _truth_fields():
    return {f.name for f in fields(TruthSettings)}


def known_names():
    """Every name a spec may give a value for (axes, fixed values, listed entries)."""
    return set(_SPECIAL) | set(PARAMETER_ALIASES) | _render_fields() | _truth_fields()


AXES = ("scene", "probe", "lights", "shadow_res", "ssao_samples", "seed", "width", "height", "size", "frame",
        "method")


# ---------------------------------------------------------------------------------------------
# the spec


@dataclass(frozen=True)
class Spec:
    """A parsed spec: ``points`` (one dict of values per entry asked for, in order), ``name``
    and ``base_dir`` (relative scene and probe paths are resolved against it)."""

    points: tuple
    name: str = "sweep"
    base_dir: str = "."


def load_spec(path):
    """Read a TOML spec file; relative paths in it are relative to the file's directory."""
    path = Path(os.fspath(path))
    if path.suffix.lower() in (".yaml", ".yml"):
        raise ParameterError(f"{path}: sweep specs are TOML (docs/sweep.md), not YAML")
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: invalid TOML ({' '.join(str(exc).split())})") from None
    try:
        return parse_spec(data, base_dir=path.parent.absolute())
    except HybridoccError as exc:
        raise type(exc)(f"{path}: {exc}") from None


def _check_names(values, where):
    unknown = sorted(set(values) - known_names())
    if unknown:
        raise ParameterError(f"{where}: unknown name {unknown[0]!r}; known: "
                             f"{', '.join(sorted(set(AXES) | {'method'}))} and the RenderSettings / TruthSettings fields")


def _scalar(value, name, where):
    if isinstance(value, dict):
        raise ParameterError(f"{where}: {name} must be a value, got a table")
    if isinstance(value, list) and name not in ("size", "shadow_maps"):
        raise ParameterError(f"{where}: {name} must be one value, got a list (lists belong in [axes])")
    return value


def parse_spec(data, *, base_dir="."):
    """A :class:`Spec` from the parsed TOML (a dict): tables ``[sweep]`` (``name``), ``[fixed]``
    (one value per name, for every entry), ``[axes]`` (a list per name: the cartesian product) and
    ``[[entries]]`` (a listed subset: one value per name and entry; with ``[axes]``, each entry
    must be a point of the product)."""
    if not isinstance(data, dict):
        raise ParameterError("a sweep spec must be a table")
    unknown = sorted(set(data) - set(_SPEC_TABLES))
    if unknown:
        raise ParameterError(f"unknown table {unknown[0]!r} in the spec; known: {', '.join(_SPEC_TABLES)}")
    head = data.get("sweep", {})
    fixed = data.get("fixed", {})
    axes = data.get("axes", {})
    entries = data.get("entries")
    for table, value in (("sweep", head), ("fixed", fixed), ("axes", axes)):
        if not isinstance(value, dict):
            raise ParameterError(f"[{table}] must be a table")
    if set(head) - {"name"}:
        raise ParameterError(f"[sweep]: unknown key {sorted(set(head) - {'name'})[0]!r}; known: name")
    name = head.get("name", "sweep")
    if not isinstance(name, str) or not name:
        raise ParameterError("[sweep] name must be a non-empty string")
    _check_names(fixed, "[fixed]")
    _check_names(axes, "[axes]")
    for key, value in fixed.items():
        _scalar(value, key, "[fixed]")
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise ParameterError(f"[axes] {key} must be a non-empty list of values")
        for value in values:
            _scalar(value, key, "[axes]")
    both = sorted(set(fixed) & set(axes))
    if both:
        raise ParameterError(f"{both[0]!r} is both in [fixed] and in [axes]")
    if entries is None:
        names = list(axes)
        points = [dict(fixed, **dict(zip(names, combo))) for combo in itertools.product(*(axes[n] for n in names))]
    else:
        if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
            raise ParameterError("[[entries]] must be a non-empty array of tables")
        points = []
        for number, entry in enumerate(entries, 1):
            where = f"entry {number}"
            _check_names(entry, where)
            point = dict(fixed)
            for key, value in entry.items():
                point[key] = _scalar(value, key, where)
            for key, values in axes.items():
                if key not in entry:
                    if len(values) != 1:
                        raise ParameterError(f"{where} does not give {key!r}, which has {len(values)} values in [axes]")
                    point[key] = values[0]
                elif entry[key] not in values:
                    raise ParameterError(f"{where}: {key} = {entry[key]!r} is not one of the [axes] values {values}")
            points.append(point)
    if not points:
        raise ParameterError("the spec names no entry")
    return Spec(tuple(points), name, os.fspath(base_dir))


# ---------------------------------------------------------------------------------------------
# planning: values -> entries with keys


@dataclass(frozen=True)
class Plan:
    """``tasks`` (one per unique key, in spec order) and ``keys`` (the key of each spec point)."""

    tasks: tuple
    keys: tuple


class _Resolver:
    """Loads each scene, animation and probe once while planning."""

    def __init__(self, base_dir):
        self.base_dir = base_dir
        self._scenes, self._animations, self._probes = {}, {}, {}

    def source(self, text):
        """A built-in name as is; a path made absolute against the spec's directory."""

        if text in BUILTIN_SCENES or text in BUILTIN_ANIMATIONS:
            return text
        path = Path(self.base_dir, text)
        if not path.is_file():
            raise ParameterError(f"scene {text!r} is neither a built-in scene ({', '.join(BUILTIN_SCENES)}), a built-in "
                                 f"animation ({', '.join(BUILTIN_ANIMATIONS)}) nor a mesh file")
        return os.fspath(path.absolute())

    def scene(self, source, crease_angle):
        if (source, crease_angle) not in self._scenes:
            self._scenes[source, crease_angle] = get_scene(source, crease_angle=crease_angle)
        return self._scenes[source, crease_angle]

    def animation(self, name):
        if name not in self._animations:
            self._animations[name] = get_animation(name)
        return self._animations[name]

    def probe_source(self, text, layout):
        if text == "default" or text == "uniform" or text.startswith("uniform:"):
            return text
        path = Path(self.base_dir, text)
        if not path.is_file():
            raise ParameterError(f"probe {text!r} is neither 'default', 'uniform[:RADIANCE]' nor an EXR file")
        return os.fspath(path.absolute())

    def probe(self, source, layout):
        if (source, layout) not in self._probes:
            self._probes[(source, layout)] = resolve_probe_source(source, layout)
        return self._probes[(source, layout)]


def resolve_probe_source(source, layout="auto"):
    """``(Probe or None, description)`` of a probe source: ``default``, ``uniform[:R]`` or a path."""

    if source == "default":
        return resolve_probe(None)
    if source == "uniform" or source.startswith("uniform:"):
        text = source.partition(":")[2] or "1.0"
        try:
            radiance = float(text)
        except ValueError:
            raise ParameterError(f"probe {source!r}: the radiance after 'uniform:' must be a number") from None
        return resolve_probe(uniform_probe(radiance, width=UNIFORM_PROBE_WIDTH))
    return resolve_probe(source, layout)


def _text(point, name, default):
    value = point.get(name, default)
    if not isinstance(value, str) or not value:
        raise ParameterError(f"{name} must be a non-empty string, got {value!r}")
    return value


def _settings_values(point, names):
    values = {}
    for name, value in point.items():
        name = PARAMETER_ALIASES.get(name, name)
        if name in names:
            values[name] = value
    if "size" in point:
        size = point["size"]
        if not (isinstance(size, list) and len(size) == 2):
            raise ParameterError(f"size must be [width, height], got {size!r}")
        if "width" in point or "height" in point:
            raise ParameterError("give size or width/height, not both")
        values["width"], values["height"] = size
    return values


_SHOWN = ("scene", "probe", "frame", "level", "lights", "shadow_res", "shadow_resolution", "ssao_samples", "seed",
          "width", "height", "size", "samples")


def _describe(point):
    """A short description of a point or of an entry's parameters (the usual axes, then the rest of a point)."""
    shown = [k for k in _SHOWN if point.get(k) is not None]
    if "shadow_resolution" not in point:  # a spec point, not an entry's full parameters: show all it gives
        shown += [k for k in point if k not in _SHOWN and k != "method"]
    return ", ".join(f"{k}={point[k]}" for k in shown)


def plan(spec):
    """The entries of ``spec``: validates every point (settings, scenes, probes, frames) and
    computes its key.  Points with the same key (e.g. truths that differ only in a setting the
    truth does not read) become one entry.  Raises a HybridoccError naming the first bad point."""

    resolver = _Resolver(spec.base_dir)
    tasks, keys, seen = [], [], set()
    for number, point in enumerate(spec.points, 1):
        where = f"entry {number} ({_describe(point)})"
        try:
            method = _text(point, "method", "render")
            if method not in METHODS:
                raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
            scene_text = _text(point, "scene", "default")
            probe_text = _text(point, "probe", "default")
            layout = _text(point, "probe_layout", "auto")
            scene_source = resolver.source(scene_text)
            probe_source = resolver.probe_source(probe_text, layout)
            if method == "truth":
                values = _settings_values(point, _truth_fields())
                level = values.get("level", TruthSettings.level)
                for name in _TRUTH_UNUSED.get(level, ()):
                    values.pop(name, None)
                settings = TruthSettings(**values)
            else:
                settings = RenderSettings(**_settings_values(point, _render_fields()))
            frame = point.get("frame")
            if scene_source in BUILTIN_ANIMATIONS:
                if frame is None:
                    raise ParameterError(f"scene {scene_source!r} is an animation: give the frame")
                animation = resolver.animation(scene_source)
                (frame,) = animation.frame_indices([frame])
                scene = animation.frame(frame)
                union = animation.bounds(None)
                camera = frame_bounds(union, settings.width, settings.height)
                if method != "truth" and settings.ssao_radius is None:
                    d = union[1] - union[0]

                    settings = replace(settings, ssao_radius=float(0.03 * math.sqrt(float(d @ d))))
            elif frame is not None:
                raise ParameterError(f"scene {scene_text!r} is not an animation: it has no frame")
            else:
                scene = resolver.scene(scene_source, settings.crease_angle)
                camera = frame_bounds(scene.bounds, settings.width, settings.height)
            _, probe_info = resolver.probe(probe_source, layout)
            shadow_maps = point.get("shadow_maps")
            if method == "export":
                shadow_maps = parse_shadow_maps(shadow_maps, settings.lights)
            elif shadow_maps is not None:
                raise ParameterError("shadow_maps applies to method export only")
        except HybridoccError as exc:
            raise type(exc)(f"{where}: {exc}") from None
        except TypeError as exc:  # a value of the wrong type for a settings field
            raise ParameterError(f"{where}: {exc}") from None
        settings_dict = {k: v for k, v in asdict(settings).items() if k not in _PERFORMANCE_ONLY}
        if method == "truth":
            for name in _TRUTH_UNUSED.get(settings.level, ()):
                settings_dict.pop(name)
        inputs = {"method": method, "output_format_version": OUTPUT_FORMAT_VERSION, "settings": settings_dict,
                  "scene": {"geometry_sha256": scene.digest()},
                  "probe": {"radiance_sha256": probe_info["radiance_sha256"], "layout": probe_info["layout"]},
                  "camera": camera.to_dict()}
        if method == "export":
            inputs["shadow_maps"] = shadow_maps
        inputs = _json_round_trip(inputs)
        key = entry_key(inputs)
        keys.append(key)
        if key in seen:
            continue
        seen.add(key)
        parameters = {"method": method, "scene": scene_text, "probe": probe_text, "probe_layout": layout,
                      "frame": frame, **settings_dict}
        if method == "export":
            parameters["shadow_maps"] = shadow_maps
        task = {"method": method, "scene": scene_source, "frame": frame, "probe": probe_source,
                "probe_layout": layout, "settings": asdict(settings), "shadow_maps": shadow_maps}
        tasks.append(_json_round_trip({"key": key, "inputs": inputs, "parameters": parameters, "task": task}))
    return Plan(tuple(tasks), tuple(keys))


def _json_round_trip(obj):
    """``obj`` as it reads back from JSON (numpy scalars become Python numbers, tuples lists)."""
    return json.loads(json.dumps(obj, default=json_default, allow_nan=False))


# ---------------------------------------------------------------------------------------------
# one entry, on a worker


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
        oracle = export(directory, scene, probe, settings=RenderSettings(**task["settings"]), camera=camera,
                        probe_layout=task["probe_layout"], shadow_maps=task["shadow_maps"])
        _check_inputs(oracle["inputs"], inputs)
        manifest = read_json(Path(directory) / "manifest.json")
        digests = {name: e["sha256"] for name, e in manifest["buffers"].items()}
        digests.update({f"array:{name}": e["sha256"] for name, e in oracle["arrays"].items()})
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


def recompute_digests(entry, numba_threads=None):
    """Run on a worker: produce the entry again in a temporary directory; returns its digests."""
    _set_numba_threads(numba_threads)
    directory = tempfile.mkdtemp(prefix="hybridocc-verify-")
    try:
        return produce(entry, directory)
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def _store_visible(root, store_id):
    """Run on each worker: whether it sees the store ``root`` with this id."""
    try:
        return Store(root).id == store_id
    except HybridoccError:
        return False


# ---------------------------------------------------------------------------------------------
# the cluster


class _Cluster:
    """A dask.distributed client: of an existing scheduler, of a given Client, or of a new
    LocalCluster (closed on exit)."""

    def __init__(self, *, scheduler=None, client=None, workers=None, processes=None, numba_threads=None):
        self.scheduler, self.client, self.workers = scheduler, client, workers
        self.processes = DEFAULT_PROCESSES if processes is None else bool(processes)
        self.numba_threads = numba_threads
        self._own = []
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
        if workers is not None and (scheduler is not None or client is not None):
            raise ParameterError("workers sizes the local cluster; an existing cluster has its own workers")
        if numba_threads is not None and (isinstance(numba_threads, bool) or not isinstance(numba_threads, int)
                                          or numba_threads < 1):
            raise ParameterError(f"numba_threads must be an integer >= 1, got {numba_threads!r}")

    def __enter__(self):
        distributed = _distributed()
        if self.client is not None:
            self.description = f"client {self.client}"
            return self
        if self.scheduler is not None:
            try:
                self.client = distributed.Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ParameterError(f"cannot connect to the Dask scheduler at {self.scheduler} ({exc})") from None
            self._own.append(self.client)
            self.description = f"scheduler {self.scheduler}"
            return self
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        count = self.workers or cores
        if self.processes:
            cluster = distributed.LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
            self.description = f"local cluster: {count} worker process{'es' if count > 1 else ''}, 1 thread each"
        else:
            cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=count, processes=False,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
            self.description = f"local cluster: 1 worker, {count} thread{'s' if count > 1 else ''}"
        if self.numba_threads is None:
            self.numba_threads = 1
        self.client = distributed.Client(cluster)
        self._own += [self.client, cluster]
        self.description += f", {self.numba_threads} Numba thread{'s' if self.numba_threads > 1 else ''} per entry"
        return self

    def __exit__(self, *exc):
        for thing in self._own:
            try:
                thing.close()
            except Exception:  # noqa: BLE001 - closing a cluster that lost workers may complain
                pass
        return False

    def check_store(self, store):
        """Every worker sees the store (the same store.json id): else ParameterError."""
        seen = self.client.run(_store_visible, os.fspath(store.root), store.id)
        blind = sorted(worker for worker, ok in seen.items() if not ok)
        if not seen:
            raise ParameterError("the Dask cluster has no workers")
        if blind:
            raise ParameterError(f"worker {blind[0]} cannot see the store {store.root}: the store must be on storage "
                                 "every worker shares, under the same path")

    def map_entries(self, function, entries, args, *, retries, on_done):
        """Run ``function(entry, *args)`` for each entry; retry a failure ``retries`` times.

        ``on_done(entry, value, attempts)`` is called for each success; returns the failures as
        ``(entry, one-line error, attempts)``.
        """
        from distributed import as_completed

        def submit(entry, attempt):
            name = f"hybridocc-{function.__name__}-{entry['key'][:16]}-{attempt}-{os.urandom(4).hex()}"
            return self.client.submit(function, entry, *args, key=name, pure=False)

        pending = {}
        for entry in entries:
            pending[submit(entry, 1)] = (entry, 1)
        failures = []
        queue = as_completed(list(pending))
        for future in queue:
            entry, attempt = pending.pop(future)
            if future.status == "finished":
                on_done(entry, future.result(), attempt)
                continue
            try:
                error = future.exception()
            except Exception as exc:  # noqa: BLE001 - a cancelled future
                error = exc
            if attempt <= retries:
                try:
                    again = submit(entry, attempt + 1)
                except Exception as exc:  # noqa: BLE001 - e.g. the cluster is gone: report, go on
                    error = exc
                else:
                    pending[again] = (entry, attempt + 1)
                    queue.add(again)
                    continue
            failures.append((entry, " ".join(f"{type(error).__name__}: {error}".split()), attempt))
        return failures


def _bar(progress, total, unit):
    if not progress or not total:
        return None

    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc="sweep", file=sys.stderr, leave=False)


# ---------------------------------------------------------------------------------------------
# running a sweep


@dataclass
class SweepSummary:
    """What a sweep did: ``points`` asked for, ``entries`` (unique keys), ``skipped`` (present
    and valid), ``rendered`` (keys written now), ``redone`` (of those, damaged before),
    ``retried`` (keys that needed a second attempt), ``failures`` ((key, parameters, error,
    attempts)), ``wall_s``, ``cluster`` (a description) and ``keys`` (of every point)."""

    points: int
    entries: int
    skipped: list = field(default_factory=list)
    rendered: list = field(default_factory=list)
    redone: list = field(default_factory=list)
    retried: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    wall_s: float = 0.0
    cluster: str = ""
    keys: tuple = ()

    @property
    def ok(self):
        return not self.failures

    def format(self):
        lines = [f"{self.points} points, {self.entries} entries: {len(self.skipped)} present and valid, "
                 f"{len(self.rendered)} rendered ({len(self.redone)} of them damaged before, "
                 f"{len(self.retried)} on a second attempt), {len(self.failures)} failed; {self.wall_s:.1f} s"
                 + (f" on {self.cluster}" if self.cluster else "")]
        for key, parameters, error, attempts in self.failures:
            lines.append(f"FAILED {key[:16]} ({_describe(parameters)}) after {attempts} attempts: {error}")
        return "\n".join(lines)


def run_sweep(spec, store, *, scheduler=None, client=None, workers=None, processes=None, numba_threads=None,
              retries=1, progress=False):
    """Render every entry of ``spec`` that ``store`` lacks or holds damaged.

    Parameters
    ----------
    spec : Spec, dict (parsed TOML) or path of a TOML file
    store : Store or path (created if missing)
    scheduler : str, optional
        Address of an existing dask.distributed scheduler (``tcp://host:8786``); its workers must
        see the store under the same path.  Default: a LocalCluster sized to the machine.
    client : distributed.Client, optional; used instead of a new cluster (not closed).
    workers : int, optional; the local cluster's worker processes (or threads).
    processes : bool, optional; local cluster of processes (default :data:`DEFAULT_PROCESSES`)
        or of threads in this process.
    numba_threads : int, optional; Numba threads per entry (local cluster default 1).
    retries : int; times a failing entry is tried again (default 1).
    progress : bool; a tqdm bar over entries on stderr.

    Returns
    -------
    SweepSummary
        Failures are reported there; they do not stop the other entries.
    """
    started = time.perf_counter()
    origin = None if isinstance(spec, (Spec, dict)) else os.fspath(spec)
    if not isinstance(spec, Spec):
        spec = parse_spec(spec) if isinstance(spec, dict) else load_spec(spec)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ParameterError(f"retries must be an integer >= 0, got {retries!r}")
    cluster = _Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    _distributed()
    try:
        planned = plan(spec)
    except HybridoccError as exc:
        raise type(exc)(f"{origin}: {exc}" if origin else str(exc)) from None
    store = store if isinstance(store, Store) else Store(store, create=True)
    store.clean_staging()
    records = store.records()
    summary = SweepSummary(len(spec.points), len(planned.tasks), keys=planned.keys)
    todo, missing_index = [], []
    for entry in planned.tasks:
        status, _ = store.check(entry["key"])
        if status == "valid":
            summary.skipped.append(entry["key"])
            if entry["key"] not in records:
                missing_index.append(index_record(store._read_meta(entry["key"])))
            continue
        if status == "damaged":
            summary.redone.append(entry["key"])
        todo.append(entry)
    store.append_index(missing_index)
    if todo:
        bar = _bar(progress, len(todo), "entry")

        def done(entry, record, attempts):
            store.append_index([record])
            summary.rendered.append(entry["key"])
            if attempts > 1:
                summary.retried.append(entry["key"])
            if bar is not None:
                bar.update(1)

        try:
            with cluster:
                cluster.check_store(store)
                summary.cluster = cluster.description
                failures = cluster.map_entries(execute_entry, todo, (os.fspath(store.root), cluster.numba_threads),
                                               retries=retries, on_done=done)
        finally:
            if bar is not None:
                bar.close()
        summary.failures = [(e["key"], e["parameters"], error, attempts) for e, error, attempts in failures]
        failed = {e["key"] for e, _, _ in failures}
        summary.redone = [k for k in summary.redone if k not in failed]
    summary.wall_s = time.perf_counter() - started
    return summary


# ---------------------------------------------------------------------------------------------
# verifying a store


@dataclass
class StoreVerifyReport:
    """Rows of (key, method, parameters, status, detail); status ``match``, ``MISMATCH``,
    ``damaged`` or ``error``."""

    rows: list

    @property
    def ok(self):
        return all(status == "match" for _, _, _, status, _ in self.rows)

    def format(self):
        lines = [f"{'key':<16} {'method':<7} {'result':<9} parameters / detail"]
        for key, method, parameters, status, detail in self.rows:
            lines.append(f"{key[:16]:<16} {method:<7} {status:<9} {_describe(parameters)}" + (f": {detail}" if detail else ""))
        good = sum(row[3] == "match" for row in self.rows)
        lines.append(f"{good} of {len(self.rows)} entries match bit for bit")
        return "\n".join(lines)


def sample_keys(keys, sample):
    """``sample`` keys spread evenly over the sorted ``keys`` (all of them when None or larger)."""
    keys = sorted(keys)
    if sample is None or sample >= len(keys):
        return keys
    if isinstance(sample, bool) or not isinstance(sample, int) or sample < 1:
        raise ParameterError(f"sample must be an integer >= 1, got {sample!r}")
    return [keys[(i * len(keys)) // sample] for i in range(sample)]


def verify_store(store, *, sample=None, scheduler=None, client=None, workers=None, processes=None,
                 numba_threads=None, progress=False):
    """Render ``sample`` entries of ``store`` (evenly spread over the sorted keys; all when None)
    again and compare every digest with the recorded one; damaged entries are reported as such."""
    store = store if isinstance(store, Store) else Store(store)
    keys = sample_keys(store.keys(), sample)
    cluster = _Cluster(scheduler=scheduler, client=client, workers=workers, processes=processes,
                       numba_threads=numba_threads)
    rows, entries = {}, []
    for key in keys:
        status, reason = store.check(key)
        if status != "valid":
            rows[key] = (key, "?", {}, "damaged", reason)
            continue
        meta = store._read_meta(key)
        entries.append({"key": key, "inputs": meta["inputs"], "task": meta["task"], "parameters": meta["parameters"],
                        "digests": meta["digests"]})
    if entries:
        bar = _bar(progress, len(entries), "entry")

        def done(entry, digests, attempts):
            recorded = entry["digests"]
            differ = sorted(n for n in set(recorded) | set(digests) if recorded.get(n) != digests.get(n))
            status = "MISMATCH" if differ else "match"
            detail = f"{len(differ)} of {len(recorded)} buffers differ ({', '.join(differ[:4])})" if differ else ""
            rows[entry["key"]] = (entry["key"], entry["task"]["method"], entry["parameters"], status, detail)
            if bar is not None:
                bar.update(1)

        try:
            with cluster:
                failures = cluster.map_entries(recompute_digests, entries, (cluster.numba_threads,), retries=0,
                                               on_done=done)
        finally:
            if bar is not None:
                bar.close()
        for entry, error, _ in failures:
            rows[entry["key"]] = (entry["key"], entry["task"]["method"], entry["parameters"], "error", error)
    return StoreVerifyReport([rows[k] for k in keys])
