"""The exception family of docs/errors.md, checked once for the whole package.

Every exception class hybridocc defines -- in ``hybridocc.errors``, or anywhere else it can be
reached as a module attribute (``hybridocc.truth.TruthDependencyError``, a class some module
might define for itself) -- is a refusal of bad input: a :class:`HybridoccError` and so a
:class:`ValueError`, defined in ``hybridocc.errors`` and exported from ``hybridocc``.  The
exceptions are the warning (``HybridoccWarning``, a ``UserWarning``) and the classes listed in
NOT_REFUSALS with the document that makes them something else.  The table of docs/errors.md
and ``hybridocc.errors`` name the same classes with the same bases.
"""
import builtins
import importlib
import pkgutil
import re
import sys

import pytest

import hybridocc as ho
from hybridocc import errors

#: exception classes that are not input refusals: name -> (required base, where it is documented)
NOT_REFUSALS = {
    "ReferenceMismatch": (AssertionError, "docs/oracle.md: a candidate that fails a test, raised inside the test"),
}
#: modules the walk does not import: run as scripts, or loaded by pytest as a plugin (taken when loaded)
NOT_IMPORTED = ("__main__", "hybridocc.oracle.pytest_plugin")


def _modules():
    """hybridocc and every module below it, imported (the lazy names of the package resolved)."""
    yield ho
    for name in ho.__all__:
        getattr(ho, name)  # an exported name that does not resolve fails here, by name
    for info in pkgutil.walk_packages(ho.__path__, prefix="hybridocc."):
        if info.name in sys.modules:
            yield sys.modules[info.name]
        elif not any(info.name.endswith(skip) for skip in NOT_IMPORTED):
            yield importlib.import_module(info.name)


def hybridocc_exception_classes():
    """{class: [where it is reachable, ...]} for every exception or warning class defined in
    hybridocc that is an attribute of a hybridocc module."""
    found = {}
    for module in _modules():
        for attribute, value in list(vars(module).items()):
            if (isinstance(value, type) and issubclass(value, BaseException)
                    and value.__module__.split(".")[0] == "hybridocc"):
                found.setdefault(value, []).append(f"{module.__name__}.{attribute}")
    return found


def documented_classes(repo_root):
    """{class name: base name} from docs/errors.md: the table, and the warning's paragraph."""
    text = (repo_root / "docs" / "errors.md").read_text()
    table = dict(re.findall(r"^\| `(\w+)` \| `(\w+)` \|", text, re.MULTILINE))
    warning = dict(re.findall(r"^`(\w+Warning)` \(a `(\w+)`", text, re.MULTILINE))
    assert table and warning and not table.keys() & warning.keys()
    return {**table, **warning}


def test_every_exception_class_is_a_hybridocc_error_and_a_value_error():
    found = hybridocc_exception_classes()
    assert {errors.HybridoccError, errors.NonFiniteError, errors.HybridoccWarning} <= found.keys()
    assert "hybridocc.truth.TruthDependencyError" in found[errors.TruthDependencyError]  # the walk reaches subpackages
    problems = []
    for cls, where in sorted(found.items(), key=lambda item: item[0].__qualname__):
        name = cls.__name__
        if name in NOT_REFUSALS:
            base, reason = NOT_REFUSALS[name]
            if not issubclass(cls, base) or issubclass(cls, errors.HybridoccError):
                problems.append(f"{where[0]}: should be a {base.__name__} and no HybridoccError ({reason})")
            continue
        if issubclass(cls, Warning):
            if not issubclass(cls, errors.HybridoccWarning):
                problems.append(f"{where[0]}: a warning that is not a HybridoccWarning")
        elif not (issubclass(cls, errors.HybridoccError) and issubclass(cls, ValueError)):
            bases = " -> ".join(c.__name__ for c in cls.__mro__[1:])
            problems.append(f"{where[0]}: not a HybridoccError and ValueError (bases: {bases})")
        if getattr(errors, name, None) is not cls:
            problems.append(f"{where[0]}: defined in {cls.__module__}, not in hybridocc.errors")
        elif getattr(ho, name, None) is not cls or name not in ho.__all__:
            problems.append(f"{where[0]}: not exported as hybridocc.{name}")
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)


def test_docs_errors_md_names_every_class_of_hybridocc_errors_with_its_base(repo_root):
    documented = documented_classes(repo_root)
    defined = {name for name, value in vars(errors).items()
               if isinstance(value, type) and issubclass(value, BaseException) and value.__module__ == errors.__name__}
    only_code, only_docs = sorted(defined - documented.keys()), sorted(documented.keys() - defined)
    if only_code or only_docs:
        pytest.fail(f"in hybridocc.errors only: {only_code}; in docs/errors.md only: {only_docs}", pytrace=False)
    for name, base_name in documented.items():
        cls = getattr(errors, name)
        base = getattr(errors, base_name, None) or getattr(builtins, base_name)
        assert cls.__bases__ == (base,), f"{name}: documented base {base_name}, has {cls.__bases__}"
        assert getattr(ho, name) is cls and name in ho.__all__, f"{name} is not exported from hybridocc"
    assert issubclass(errors.HybridoccError, ValueError) and issubclass(errors.HybridoccWarning, Warning)
