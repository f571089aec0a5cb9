"""The README's commands run as written, in order, on a fresh copy of data/ and examples/.

What runs, in the order it stands in README.md:

* every line of a fenced ```sh block that starts with ``hybridocc`` (a line ending in ``\\``
  continues on the next), and every ``hybridocc ...`` code span in a table row (the command
  line table's example column);
* ``make demo``: the Makefile's ``demo`` recipe, with ``$(BIN)`` the directory of this Python's
  executables (so the commands after it find what it wrote); other ``make`` lines and ``pip``
  and ``dask`` lines are skipped, and any other sh line fails the test;
* every fenced ```python block, as a script of its own.

Markers, in a comment (the text after `` # `` on a command line, or a python block's first
line):

* ``not run`` -- skip this command (one for a cluster, say) or this python block (one that
  calls code the reader writes, such as ``my_gpu_ssao``);
* ``exits N`` -- the command must exit with status N (a deliberately failing compare); every
  other command and block must exit 0.

Each runs with its working directory a temporary folder that holds copies of data/ and
examples/ and nothing else, through the ``hybridocc`` script beside ``sys.executable``.  Files
outside ``out/`` (which .gitignore ignores) must be the same, byte for byte, afterwards.

Also: docs/README.md has a line for every document in docs/.
"""
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SKIPPED = ("make", "pip", "dask")
FENCE = re.compile(r"^```(\w*)\s*$")
TABLE_COMMAND = re.compile(r"`(hybridocc [^`]*)`")
EXITS = re.compile(r"\bexits (\d+)\b")


def _comment(line):
    return line.split(" # ", 1)[1] if " # " in line else ""


def readme_steps(text):
    """``(kind, text, expected exit status)`` in README order; kind "command" (argv) or "python"."""
    steps, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        fence = FENCE.match(lines[i])
        if not fence:
            if lines[i].startswith("|"):
                steps += [("command", shlex.split(cmd), 0) for cmd in TABLE_COMMAND.findall(lines[i])]
            i += 1
            continue
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        body, i = lines[i + 1:end], end + 1
        if fence.group(1) == "python":
            if not body or "not run" not in body[0]:
                steps.append(("python", "\n".join(body) + "\n", 0))
        elif fence.group(1) == "sh":
            steps += _sh_steps(body)
    return steps


def _sh_steps(body):
    steps, k = [], 0
    while k < len(body):
        line = body[k]
        while line.endswith("\\") and k + 1 < len(body):
            k += 1
            line = line[:-1] + " " + body[k].strip()
        k += 1
        comment, words = _comment(line), shlex.split(line, comments=True)
        if not words or "not run" in comment:
            continue
        expected = int(EXITS.search(comment).group(1)) if EXITS.search(comment) else 0
        if words[:2] == ["make", "demo"]:
            steps += [("command", argv, expected) for argv in _make_recipe("demo")]
        elif words[0] == "hybridocc":
            steps.append(("command", words, expected))
        elif words[0] not in SKIPPED:
            raise AssertionError(f"README: a sh line this test neither runs nor skips: {line!r}")
    return steps


def _make_recipe(target):
    lines = (REPO / "Makefile").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"{target}:"))
    recipe = []
    for line in lines[start + 1:]:
        if not line.startswith("\t"):
            break
        recipe.append(shlex.split(line.strip().replace("$(BIN)", str(BIN))))
    assert recipe, f"Makefile: no recipe for {target}"
    return recipe


def _files(root):
    """Every file outside out/: its path and (size, bytes)."""
    found = {}
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if rel.parts[0] == "out" or path.is_dir():
            continue
        found[rel.as_posix()] = (path.stat().st_size, path.read_bytes())
    return found


def test_readme_steps_are_found():
    """The parser sees the commands the README shows (a guard against a parser that runs nothing)."""
    steps = readme_steps((REPO / "README.md").read_text())
    commands = [" ".join(argv) for kind, argv, _ in steps if kind == "command"]
    assert any(c.startswith(f"{BIN}/hybridocc render") for c in commands), "make demo's recipe"
    assert any(c.startswith("hybridocc sweep ") for c in commands)
    assert any(c.startswith("hybridocc compare ") for c in commands)
    assert [kind for kind, _, _ in steps].count("python") >= 1
    assert not any("my_gpu_ssao" in text for kind, text, _ in steps if kind == "python")
    assert "out/" in (REPO / ".gitignore").read_text().split()


@pytest.mark.slow
def test_readme_commands_run_in_order(tmp_path):
    pytest.importorskip("distributed", reason="the README's sweep needs the dist extra")
    pytest.importorskip("embreex", reason="the README's truth needs the truth extra")
    for folder in ("data", "examples"):
        shutil.copytree(REPO / folder, tmp_path / folder,
                        ignore=shutil.ignore_patterns("__pycache__", ".pytest_cache", "*.pyc"))
    before = _files(tmp_path)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    for kind, what, expected in readme_steps((REPO / "README.md").read_text()):
        if kind == "python":
            argv, shown = [sys.executable, "-c", what], what
        else:
            argv, shown = [str(BIN / what[0]) if what[0] == "hybridocc" else what[0], *what[1:]], shlex.join(what)
        result = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                                stdin=subprocess.DEVNULL, check=False)
        assert result.returncode == expected, (
            f"README: {shown!r} exited {result.returncode}, expected {expected}\n"
            f"{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    after = _files(tmp_path)
    assert sorted(after) == sorted(before), "README commands wrote (or removed) files outside out/"
    assert all(after[name] == before[name] for name in before), "README commands changed files outside out/"


def test_docs_index_lists_every_document():
    """docs/README.md has a line for every document in docs/ (and names none that is missing)."""
    index = (REPO / "docs" / "README.md").read_text()
    linked = set(re.findall(r"^\* \[[^]]+\]\(([\w.]+\.md)\)", index, re.MULTILINE))
    present = {path.name for path in (REPO / "docs").glob("*.md")} - {"README.md"}
    assert linked == present
