"""The sweep spec: a TOML file's tables (sweep, fixed, axes, entries) parsed into points, one
dict of values per entry asked for (docs/sweep.md, "The spec").
"""
import itertools
import math
import os
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from .._validate import check_optional_int, check_text
from ..errors import HybridoccError, InputFileError, ParameterError
from ..formats.store import PARAMETER_ALIASES
from ..io import check_input_file
from ..pipeline import RenderSettings
from ..truth.render import TruthSettings


METHODS = ("render", "truth", "export")


AXES = ("scene", "probe", "lights", "shadow_res", "ssao_samples", "seed", "width", "height", "size", "frame",
        "method")


_SPEC_TABLES = ("sweep", "fixed", "axes", "entries")


#: the most points a spec may ask for unless the caller raises it (``max_entries=``, ``--max-entries``):
#: planning takes about 1.3 ms and 9 KB per point (10,000 points: 13 s, 90 MB on a 2-core VM), so a
#: product of long axes written by mistake (10^6 points: some 20 minutes and 9 GB) is refused at once
MAX_ENTRIES = 10_000


_SPECIAL = ("method", "scene", "probe", "probe_layout", "frame", "size", "shadow_maps")


def render_fields():
    return {f.name for f in fields(RenderSettings)}


def truth_fields():
    return {f.name for f in fields(TruthSettings)}


def known_names():
    """Every name a spec may give a value for (axes, fixed values, listed entries)."""
    return set(_SPECIAL) | set(PARAMETER_ALIASES) | render_fields() | truth_fields()


@dataclass(frozen=True)
class Spec:
    """A parsed spec: ``points`` (one dict of values per entry asked for, in order), ``name``
    and ``base_dir`` (relative scene and probe paths are resolved against it)."""

    points: tuple
    name: str = "sweep"
    base_dir: str = "."


def load_spec(path, *, max_entries=MAX_ENTRIES):
    """Read a TOML spec file; relative paths in it are relative to the file's directory.
    ``max_entries``: as :func:`parse_spec`."""
    path = Path(os.fspath(path))
    if path.suffix.lower() in (".yaml", ".yml"):
        raise ParameterError(f"{path}: sweep specs are TOML (docs/sweep.md), not YAML")
    check_input_file(path, "sweep spec")  # a FIFO would block open() forever, a folder fail oddly
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except OSError as exc:
        raise InputFileError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{path}: invalid TOML ({' '.join(str(exc).split())})") from None
    try:
        return parse_spec(data, base_dir=path.parent.absolute(), max_entries=max_entries)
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


def check_entry_count(count, max_entries, how=""):
    """Refuse ``count`` points over ``max_entries`` (None: no limit), before they are expanded."""
    if max_entries is not None and count > max_entries:
        raise ParameterError(f"this spec asks for {count:,} entries{how}; the limit is {max_entries:,} "
                             "(raise it with --max-entries N, or max_entries=N in Python)")


def parse_spec(data, *, base_dir=".", max_entries=MAX_ENTRIES):
    """A :class:`Spec` from the parsed TOML (a dict): tables ``[sweep]`` (``name``), ``[fixed]``
    (one value per name, for every entry), ``[axes]`` (a list per name: the cartesian product) and
    ``[[entries]]`` (a listed subset: one value per name and entry; with ``[axes]``, each entry
    must be a point of the product).

    A spec with neither ``[axes]`` nor ``[[entries]]`` is refused (it names no entry), and so is
    one of more than ``max_entries`` points (default :data:`MAX_ENTRIES`; None: no limit): the
    count is the product of the axes' lengths, computed before anything is expanded."""
    max_entries = check_optional_int("max_entries", max_entries, 1)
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
    check_text("[sweep] name", name)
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
    if entries is None and not axes:  # the product of no axes would be one point of defaults
        raise ParameterError("the spec names no entries: give [axes] or [[entries]]")
    if entries is None:
        lengths = [len(values) for values in axes.values()]
        check_entry_count(math.prod(lengths), max_entries,
                          f" (the product of its [axes]: {' x '.join(map(str, lengths))})" if len(lengths) > 1 else "")
        names = list(axes)
        points = [dict(fixed, **dict(zip(names, combo))) for combo in itertools.product(*(axes[n] for n in names))]
    else:
        if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
            raise ParameterError("[[entries]] must be a non-empty array of tables")
        check_entry_count(len(entries), max_entries, " (its [[entries]])")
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
    return Spec(tuple(points), name, os.fspath(base_dir))
