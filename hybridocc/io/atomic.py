"""Atomic files and output directories.

Every writer in hybridocc writes a temporary file in the destination directory, flushes and
fsyncs it, then ``os.replace``-s it onto the final name, so a file appears complete or not at
all.  :func:`atomic_output_dir` / :func:`write_outputs` extend this to a set of files: all
temporaries are written first and renamed only once every writer has succeeded; on any error
all temporaries are removed and no final file of the set appears (docs/output_format.md).
"""
import contextlib
import errno
import os
import re
import secrets

from ..errors import InputFileError, ParameterError


#: a temporary of :func:`_temp_name`: ``.<name>.tmp-<pid>-<12 hex digits>``
_TEMP = re.compile(r"\.(?P<name>.+)\.tmp-(?P<pid>[0-9]+)-[0-9a-f]{12}")


def _temp_name(final_path):
    """Temporary sibling ``.<name>.tmp-<pid>-<random>`` of ``final_path`` (same directory).

    A ``final_path`` that is itself such a temporary (a writer handed a staged path) keeps its
    final ``<name>``: names are never doubled.
    """
    directory, base = os.path.split(os.path.abspath(final_path))
    match = _TEMP.fullmatch(base)
    if match:
        base = match["name"]
    return os.path.join(directory, f".{base}.tmp-{os.getpid()}-{secrets.token_hex(6)}")


def _pid_alive(pid):
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists (another user's) or cannot tell: keep its files
    return True


def remove_stale_temporaries(directory):
    """Remove the temporaries (``.<name>.tmp-<pid>-<hex>``) that writers left in ``directory``
    when they died (their process no longer exists on this machine); returns their names.

    Called before every write into a directory, so a killed writer's partial file does not stay
    forever.  Temporaries of live processes -- including other writers running now -- are kept.
    """
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        match = _TEMP.fullmatch(name)
        if match and not _pid_alive(int(match["pid"])):
            try:
                os.unlink(os.path.join(directory, name))
                removed.append(name)
            except OSError:
                pass
    return removed


def check_output_dir(out_dir):
    """Refuse, before any work, an output folder that cannot be written.

    ``out_dir`` must be a directory or not exist yet; its nearest existing ancestor must be a
    directory in which a file can be created (a probe file is created and removed, so a
    read-only or immutable folder, a read-only file system and a full one are caught here).
    Returns ``out_dir`` as a str.
    """
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputFileError(f"{out_dir}: output directory path exists and is not a directory")
    probe_dir = os.path.abspath(out_dir)
    while not os.path.exists(probe_dir):
        probe_dir = os.path.dirname(probe_dir)
    if not os.path.isdir(probe_dir):
        raise InputFileError(f"{out_dir}: cannot create the output directory, {probe_dir} is not a directory")
    probe = os.path.join(probe_dir, f".hybridocc-write-check.tmp-{os.getpid()}-{secrets.token_hex(6)}")
    try:
        with open(probe, "xb") as handle:
            handle.write(b"\0" * 4096)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise InputFileError(f"{out_dir}: cannot write into {probe_dir} ({exc.strerror or exc})") from None
    finally:
        _remove_quietly(probe)
    return out_dir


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


def _publish(tmp, path, exclusive):
    """Put the finished temporary ``tmp`` at ``path``; whether it is this call's file there.

    ``os.replace`` (the last writer wins), or, exclusive, a hard link, which fails where
    ``path`` exists: of writers racing to create the same file exactly one succeeds, and every
    other sees the winner's complete file.  On a file system without hard links the exclusive
    write falls back to ``os.replace`` where ``path`` does not exist yet (writers racing in the
    moment between that check and the rename: the last one's file stays)."""
    if exclusive:
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.ENOSYS, errno.EMLINK):
                raise
            if os.path.lexists(path):
                return False
        else:
            return True
    os.replace(tmp, path)
    return True


@contextlib.contextmanager
def atomic_path(path, *, exclusive=False, outcome=None):
    """Yield a fresh temporary sibling path of ``path``; put it at ``path`` on success.

    The body must create and write the temporary file.  It is fsync'ed, then renamed onto
    ``path`` or, ``exclusive``, linked there only if ``path`` does not exist yet
    (:func:`_publish`; the temporary is removed either way).  ``outcome``, a list, receives
    whether this block's file is the one at ``path`` (False only when ``exclusive`` found a file
    there, which is left as it was).  If the body raises, the temporary is removed and ``path``
    is left as it was; OS errors become InputFileError naming ``path``.
    """
    path = os.fspath(path)
    check_destination(path)
    remove_stale_temporaries(os.path.dirname(os.path.abspath(path)))
    tmp = _temp_name(path)
    try:
        yield tmp
        _fsync_file(tmp)
        published = _publish(tmp, path, exclusive)
    except BaseException as exc:
        if isinstance(exc, OSError):
            raise InputFileError(f"{path}: cannot write ({exc})") from exc
        raise
    finally:
        _remove_quietly(tmp)  # already gone after a rename; a link leaves it behind
    fsync_dir(os.path.dirname(os.path.abspath(path)))
    if outcome is not None:
        outcome.append(published)


def write_bytes_atomic(path, data, *, exclusive=False):
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); whether they are there
    (False only when ``exclusive`` and ``path`` existed: the file there is left as it was)."""
    outcome = []
    with atomic_path(path, exclusive=exclusive, outcome=outcome) as tmp:
        with open(tmp, "xb") as handle:
            handle.write(data)
    return outcome[0]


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
    remove_stale_temporaries(out_dir)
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
