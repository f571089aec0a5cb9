"""Atomic files and output directories.

Every writer in hybridocc writes a temporary file in the destination directory, flushes and
fsyncs it, then ``os.replace``-s it onto the final name, so a file appears complete or not at
all.  :func:`atomic_output_dir` / :func:`write_outputs` extend this to a set of files: all
temporaries are written first and renamed only once every writer has succeeded; on any error
all temporaries are removed and no final file of the set appears (docs/output_format.md).
"""
import contextlib
import os
import re
import secrets

from ..errors import InputFileError, ParameterError


def _temp_name(final_path):
    """Temporary sibling ``.<name>.tmp-<pid>-<random>`` of ``final_path`` (same directory)."""
    directory, base = os.path.split(os.path.abspath(final_path))
    return os.path.join(directory, f".{base}.tmp-{os.getpid()}-{secrets.token_hex(6)}")


def _remove_quietly(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def fsync_dir(directory):
    """Make a rename in ``directory`` durable where the platform allows it."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def check_destination(path):
    if os.path.isdir(path):
        raise InputFileError(f"{path}: cannot write a file, the path is a directory")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputFileError(f"{path}: cannot write, directory {parent} does not exist")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a fresh temporary sibling path of ``path``; rename it onto ``path`` on success.

    The body must create and write the temporary file.  It is fsync'ed before the rename.  If
    the body raises, the temporary is removed and ``path`` is left as it was; OS errors become
    InputFileError naming ``path``.
    """
    path = os.fspath(path)
    check_destination(path)
    tmp = _temp_name(path)
    try:
        yield tmp
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        _remove_quietly(tmp)
        if isinstance(exc, OSError):
            raise InputFileError(f"{path}: cannot write ({exc})") from exc
        raise
    fsync_dir(os.path.dirname(os.path.abspath(path)))


def write_bytes_atomic(path, data):
    with atomic_path(path) as tmp:
        with open(tmp, "xb") as handle:
            handle.write(data)


_PLAIN_NAME = re.compile(r"[^./\\\x00][^/\\\x00]*")


class OutputStaging:
    """The set of files being written by one :func:`atomic_output_dir` block.

    Use :meth:`path` to get the temporary path to which a file must be written; the files are
    renamed onto their final names when the block exits without an exception.
    """

    def __init__(self, out_dir):
        self.out_dir = out_dir
        self._staged = {}  # final name -> temporary path

    def path(self, name):
        """Temporary path (str) to write the output file ``name`` to.

        Parameters
        ----------
        name : str
            A plain file name inside the output directory: no path separator, not starting
            with ``.`` (names starting with a dot are reserved for temporaries), unique
            within the block.
        """
        if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name):
            raise ParameterError(
                f"output file name must be a plain name not starting with '.', got {name!r}")
        if name in self._staged:
            raise ParameterError(f"output file {name!r} is staged twice")
        final = os.path.join(self.out_dir, name)
        if os.path.isdir(final):
            raise InputFileError(f"{final}: cannot write a file, the path is a directory")
        tmp = _temp_name(final)
        self._staged[name] = tmp
        return tmp

    def _discard(self):
        for tmp in self._staged.values():
            _remove_quietly(tmp)

    def _commit(self):
        for name, tmp in self._staged.items():
            if not os.path.isfile(tmp):
                raise InputFileError(
                    f"{os.path.join(self.out_dir, name)}: the writer did not create the file")
            _fsync_file(tmp)
        for name, tmp in self._staged.items():
            os.replace(tmp, os.path.join(self.out_dir, name))
        fsync_dir(self.out_dir)
        return {name: os.path.join(self.out_dir, name) for name in self._staged}


def _make_out_dir(out_dir):
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputFileError(f"{out_dir}: output directory path exists and is not a directory")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"{out_dir}: cannot create output directory ({exc})") from exc
    return out_dir


@contextlib.contextmanager
def atomic_output_dir(out_dir):
    """Write a set of files into ``out_dir`` so that they all appear, or none does.

    ``out_dir`` (and its parents) is created if missing.  Inside the block, write each file to
    ``staging.path(name)``; each such path is a temporary ``.<name>.tmp-<pid>-<random>`` in
    ``out_dir``.  When the block exits normally every temporary is fsync'ed and then
    ``os.replace``-d onto its final name.  When the block raises, every temporary is removed
    and no final file of the block appears (files already in ``out_dir`` are untouched).

    Only the final rename phase can fail half-way (an OS error while renaming, which the
    checks made beforehand render unlikely); each single rename is still atomic.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Output directory.  An existing non-directory there raises InputFileError.

    Yields
    ------
    OutputStaging

    Examples
    --------
    >>> with atomic_output_dir("out") as staging:                       # doctest: +SKIP
    ...     write_exr(staging.path("render.exr"), layers)
    ...     write_json(staging.path("manifest.json"), manifest)
    """
    staging = OutputStaging(_make_out_dir(out_dir))
    try:
        yield staging
        staging._commit()
    finally:
        staging._discard()


def write_outputs(out_dir, files):
    """Write several files into ``out_dir`` atomically as a set (see :func:`atomic_output_dir`).

    Parameters
    ----------
    out_dir : str or os.PathLike
        Output directory, created with its parents if missing.
    files : mapping of str to callable
        ``{name: writer}``; each ``writer(tmp_path)`` must write the complete file to the
        temporary path it is given, e.g. ``lambda p: write_exr(p, layers)``.  Writers run in
        the mapping's order.  If any raises, nothing of this call appears and the exception
        propagates.

    Returns
    -------
    dict of str to str
        ``{name: final path}``.
    """
    with atomic_output_dir(out_dir) as staging:
        for name, writer in files.items():
            if not callable(writer):
                raise ParameterError(f"writer for output file {name!r} is not callable")
            writer(staging.path(name))
    return {name: os.path.join(os.fspath(out_dir), name) for name in files}
