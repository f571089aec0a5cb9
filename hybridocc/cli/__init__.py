"""The ``hybridocc`` command line: the top layer, which nothing in the library imports.

* ``hybridocc render [SCENE] [options]`` renders a scene (a built-in name or a mesh file) lit by
  a light probe and writes ``buffers.exr``, ``final.png`` and ``manifest.json`` into ``--out``;
  ``--verify MANIFEST`` re-renders a manifest and compares every buffer's bits.
* ``hybridocc export`` writes everything a GPU implementation needs (docs/oracle.md).
* ``hybridocc compare REF CANDIDATE`` compares two renders (exit 0 pass, 1 fail, 2 bad input).
* ``hybridocc animate [SCENE ...] --frames N`` renders an animation (docs/animation.md).
* ``hybridocc truth [SCENE]`` renders the ray-cast ground truth (docs/truth.md).
* ``hybridocc sweep SPEC --out STORE`` renders a sweep into a store, on Dask (docs/sweep.md).

One module per subcommand, each with ``add_parser(subparsers)`` and ``run(args)``; the shared
options live in :mod:`._options`, the progress bars in :mod:`._progress`.  Bad input prints
one line, ``hybridocc: error: ...``, and exits with status 2; nothing is written.
"""
import argparse
import importlib
import sys
import warnings

from .._version import __version__
from ..errors import HybridoccError

from ._commands import COMMANDS

__all__ = ["COMMANDS", "build_parser", "main"]


def _command_module(name):
    return importlib.import_module(f".{name}", __name__)


def build_parser(command=None):
    """The argument parser: every subcommand in full (``command=None``), or only ``command`` in
    full and the others as one-line entries -- so ``hybridocc --help`` and a subcommand import
    only what they need."""
    parser = argparse.ArgumentParser(prog="hybridocc", description="Reference renderer for hybrid self shadowing.")
    parser.add_argument("--version", action="version", version=f"hybridocc {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    for name, help in COMMANDS.items():
        if command is None or name == command:
            _command_module(name).add_parser(commands)
        else:
            commands.add_parser(name, help=help, add_help=False)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings (e.g. what a scene file asks for that cannot be honoured) as one line on stderr."""
    print(f"hybridocc: warning: {message}", file=sys.stderr if file is None else file)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")  # the subcommand is the first positional
    args = build_parser(command if command in COMMANDS else "").parse_args(argv)
    try:
        with warnings.catch_warnings():  # restores showwarning afterwards
            warnings.showwarning = _one_line_warning
            return _command_module(args.command).run(args)
    except HybridoccError as exc:
        print(f"hybridocc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybridocc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
