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
                "trimesh", "scipy", "fsspec"}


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


#: the one-concept-a-file bound (issue 31): a module over it holds more than one topic
MAX_MODULE_LINES = 700


def test_no_module_is_over_the_line_bound():
    long = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them by concept): {long}"


def test_no_private_name_is_imported_across_modules():
    """What two modules share is public in the one that owns it (docs/architecture.md); the
    private kernel modules are imported as modules, by their own stage."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("hybridocc")):
                found += [f"{path.relative_to(ROOT)}:{node.lineno} {alias.name}" for alias in node.names
                          if alias.name.startswith("_") and not alias.name.endswith("_kernels")
                          and alias.name not in ("__version__", "_setup_math")]
    assert not found, "private names imported from another module: " + ", ".join(found)


def test_numba_flags_are_set_in_jit_only():
    """Every Numba decorator outside _jit.py is one of _jit's or takes its JIT_OPTIONS."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "_jit.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                    "njit", "jit", "vectorize", "guvectorize", "stencil"):
                if not any(k.arg is None and getattr(k.value, "id", "") == "JIT_OPTIONS" for k in node.keywords):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found, "Numba decorators with flags of their own: " + ", ".join(found)
