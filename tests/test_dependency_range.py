"""The floor of the supported range (docs/reproducibility.md, "The tested range").

``.ci/oldest-constraints.txt`` pins every dependency that can change an output bit or a file's
bytes to the lower bound that pyproject.toml states, and ``make test-oldest`` installs exactly
those pins into ``.venv-oldest`` before it runs the bit-pinning tests.  The first test keeps the
pins and the bounds together (a bound raised without its pin, or a new dependency without one,
fails); the second, run only by ``make test-oldest``, checks that the venv holds the pins, so
the golden digests there really were computed at the floor.
"""
import os
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]
CONSTRAINTS = REPO / ".ci" / "oldest-constraints.txt"

#: runtime dependencies that cannot change a bit, so need not be tested at their floor
NOT_BIT_RELEVANT = {"tqdm": "progress bars only; writes nothing into an output"}
#: pins of packages that pyproject.toml does not name, each with the dependency that needs it
INDIRECT = {"llvmlite": "numba (each numba release works with one llvmlite minor release)"}

OLDEST_ENV = "HYBRIDOCC_TEST_OLDEST"


def pins():
    """{canonical name: Version} from the constraints file; every line must be ``NAME==VERSION``."""
    out = {}
    for number, line in enumerate(CONSTRAINTS.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        req = Requirement(line)
        specs = list(req.specifier)
        assert len(specs) == 1 and specs[0].operator == "==" and "*" not in specs[0].version, \
            f"{CONSTRAINTS.name}:{number}: {line!r} is not an exact pin NAME==VERSION"
        name = canonicalize_name(req.name)
        assert name not in out, f"{CONSTRAINTS.name}:{number}: {req.name} is pinned twice"
        out[name] = Version(specs[0].version)
    return out


def lower_bounds():
    """{canonical name: Version or None} of pyproject.toml's [project] dependencies (None: no >=)."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    out = {}
    for line in project["dependencies"]:
        req = Requirement(line)
        bounds = [Version(s.version) for s in req.specifier if s.operator == ">="]
        out[canonicalize_name(req.name)] = max(bounds) if bounds else None
    return out


def test_every_bit_relevant_dependency_is_pinned_at_its_lower_bound():
    pinned, bounds = pins(), lower_bounds()
    relevant = {name: bound for name, bound in bounds.items() if name not in NOT_BIT_RELEVANT}
    unbounded = sorted(name for name, bound in relevant.items() if bound is None)
    assert not unbounded, f"pyproject.toml gives {unbounded} no lower bound, so there is no floor to test"
    missing = sorted(set(relevant) - set(pinned))
    assert not missing, f"{missing} can change output bits but {CONSTRAINTS.name} does not pin them"
    off = {name: f"pinned {pinned[name]}, pyproject.toml says >={bound}" for name, bound in relevant.items()
           if pinned[name] != bound}
    assert not off, f"pin and lower bound differ (raise both together): {off}"
    stray = sorted(set(pinned) - set(relevant) - set(INDIRECT))
    assert not stray, f"{CONSTRAINTS.name} pins {stray}, which pyproject.toml does not depend on"


def test_the_installed_versions_are_the_pins():
    if not os.environ.get(OLDEST_ENV):
        pytest.skip(f"checks the oldest venv: runs only under `make test-oldest` ({OLDEST_ENV}=1)")
    installed = {}
    for name in pins():
        try:
            installed[name] = Version(metadata.version(name))
        except metadata.PackageNotFoundError:
            installed[name] = None
    wrong = {name: f"{installed[name] or 'not installed'}, pinned {pin}" for name, pin in pins().items()
             if installed[name] != pin}
    assert not wrong, f"this environment is not the floor of the range: {wrong}"
