"""The process-wide trust in mesh files' references outside their folder (docs/spec.md, "Textures").

By default :func:`hybridocc.model.scene.load_scene` refuses a texture, material library or buffer
that a mesh file names outside its own folder (:mod:`hybridocc.model.texture_files`).  A
program that trusts its files enters :func:`trusted_assets`; the command line does so around the
whole command for ``--allow-outside-assets``, so that no entry point has to pass the choice on.
This module imports nothing heavy, so the command line can import it before it knows the
subcommand.
"""
import contextlib

__all__ = ["trusted_assets", "outside_assets_allowed"]

_trusted = [0]  # how many trusted_assets(True) blocks are open now, in any thread


@contextlib.contextmanager
def trusted_assets(enabled=True):
    """While entered (with ``enabled`` true), every ``load_scene`` in this process accepts files
    that a mesh file names outside its folder, as ``allow_outside_assets=True`` does for one call.
    Process-wide (every thread), not inherited by other processes (Dask workers).  Only for
    trusted files: a hostile mesh file could then name any file this process can read, and its
    pixels would end up in the render and the export."""
    _trusted[0] += bool(enabled)
    try:
        yield
    finally:
        _trusted[0] -= bool(enabled)


def outside_assets_allowed():
    """Whether a :func:`trusted_assets` block is entered now (``load_scene``'s default)."""
    return _trusted[0] > 0
