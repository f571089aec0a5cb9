"""The layering of docs/architecture.md is a contract: import-linter checks it, and no module
imports hybridocc code inside a function body (lazy imports are for optional dependencies only)."""
import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hybridocc

ROOT = Path(hybridocc.__file__).resolve().parent
# trimesh and scipy too: required, but a render of a cached built-in scene needs neither trimesh nor scipy.sparse
# (about 0.9 s of start-up; Numba itself imports scipy.linalg)
LAZY_ALLOWED = {"embreex", "skimage", "matplotlib", "tqdm", "OpenEXR", "importlib", "dask", "distributed", "cv2",
                "trimesh", "scipy"}


def test_import_linter_contracts_are_kept():
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("lint-imports is missing: install the test extra (pip install -e '.[test]')")
    run = subprocess.run([exe, "--config", str(ROOT.parent / "pyproject.toml")], capture_output=True, text=True,
                         cwd=ROOT.parent)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "0 broken" in run.stdout


def _function_imports(path):
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for inner in ast.walk(node):
                if isinstance(inner, ast.ImportFrom):
                    module = "." * inner.level + (inner.module or "")
                    if inner.level or module.startswith("hybridocc"):
                        found.append((inner.lineno, module))
                    elif module.split(".")[0] not in LAZY_ALLOWED:
                        found.append((inner.lineno, module))
                elif isinstance(inner, ast.Import):
                    for alias in inner.names:
                        if alias.name.split(".")[0] not in LAZY_ALLOWED:
                            found.append((inner.lineno, alias.name))
    return found


def test_no_import_inside_a_function_except_optional_dependencies():
    offenders = {str(p.relative_to(ROOT)): _function_imports(p) for p in ROOT.rglob("*.py")}
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, offenders


def test_nothing_below_the_command_line_imports_it():
    for path in ROOT.rglob("*.py"):
        if path.relative_to(ROOT).parts[0] == "cli":
            continue
        text = path.read_text()
        assert "from ..cli" not in text and "from .cli" not in text and "hybridocc.cli" not in text, path


def test_every_module_imports():
    import importlib
    import pkgutil

    optional = {"hybridocc.oracle.pytest_plugin"}  # imported by pytest itself
    for info in pkgutil.walk_packages([str(ROOT)], prefix="hybridocc."):
        if info.name not in optional and not info.name.endswith("__main__"):
            importlib.import_module(info.name)
