"""Atomic files and output directories.

Every writer in hybridocc writes a temporary file in the destination directory, flushes and
fsyncs it, then ``os.replace``-s it onto the final name, so a file appears complete or not at
all; an existing target that is not a regular file (a device, a FIFO, a folder, a symbolic
link) is refused, never replaced (:func:`check_output_file`).

:func:`hybridocc.io.run_folder.atomic_run_dir` publishes a whole output folder (a render's, a truth's, an export's, an
animation's) with one rename: the files are written into a sibling staging folder, which is
then renamed onto the new folder's name or, for an existing folder, exchanged with it in one
``renameat2(RENAME_EXCHANGE)``; the old folder's entries that are not a run's outputs (a user's
files) are carried into the new one by hard links first.  :func:`atomic_output_dir` /
:func:`write_outputs` add a set of files to a folder others share (test artifacts): all
temporaries are written first and renamed only once every writer has succeeded
(docs/output_format.md, "Atomicity").
"""
import contextlib
import errno
import hashlib
import os
import re
import secrets
import shutil
import socket
import stat

from ..errors import InputFileError, ParameterError


#: a temporary of :func:`_temp_name`: ``.<name>.tmp-<pid>-<12 hex digits>``
_TEMP = re.compile(r"\.(?P<name>.+)\.tmp-(?P<pid>[0-9]+)-[0-9a-f]{12}")
#: a staging folder of :func:`~hybridocc.io.run_folder.atomic_run_dir`: ``.<name>.stage-<host>-<pid>-<12 hex digits>``, where
#: ``<host>`` is 8 hex digits of this machine's name, so that a folder shared by several machines
#: (a sweep store on a network file system) never loses a live writer's staging folder to another
#: machine's clean-up (process ids mean nothing across machines)
_STAGE = re.compile(r"\.(?P<name>.+)\.stage-(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)-[0-9a-f]{12}")
_HOST = hashlib.sha256(socket.gethostname().encode("utf-8", "surrogateescape")).hexdigest()[:8]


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


def stage_name(directory, name):
    """A new staging folder's path ``directory/.<name>.stage-<host>-<pid>-<random>``."""
    return os.path.join(directory, f".{name}.stage-{_HOST}-{os.getpid()}-{secrets.token_hex(6)}")


def is_temporary(name):
    """Whether ``name`` is a temporary file or a staging folder of this module (a writer's, live
    or dead): the names that only ever hold unfinished outputs."""
    return bool(_TEMP.fullmatch(name) or _STAGE.fullmatch(name))


def pid_alive(pid):
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists (another user's) or cannot tell: keep its files
    return True


def remove_stale_temporaries(directory, *, files=True):
    """Remove the temporaries (``.<name>.tmp-<pid>-<hex>``) and staging folders
    (``.<name>.stage-<host>-<pid>-<hex>``) that writers left in ``directory`` when they died
    (their process no longer exists on this machine); returns their names.

    Called before every write into a directory, so a killed writer's partial file does not stay
    forever.  Temporaries of live processes -- including other writers running now -- are kept,
    and so are the staging folders of other machines.  A staging folder holds only a writer's
    outputs and hard links to files that also live in the folder it was published to
    (:func:`~hybridocc.io.run_folder.atomic_run_dir`), so removing it never removes a user's file.  ``files=False``
    leaves the temporary files alone (in the folder above an output folder, which a writer on
    another machine may share).
    """
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        path = os.path.join(directory, name)
        match = _TEMP.fullmatch(name)
        stage = _STAGE.fullmatch(name)
        try:
            if match and files and not pid_alive(int(match["pid"])):
                os.unlink(path)
                removed.append(name)
            elif stage and stage["host"] == _HOST and not pid_alive(int(stage["pid"])):
                remove_tree(path)
                removed.append(name)
        except OSError:
            pass
    return removed


def remove_tree(path):
    """Remove a staging folder (or a file) at ``path``, never following a symbolic link."""
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    else:
        os.unlink(path)


def file_kind(mode):
    """What a non-regular file is, in words (``a FIFO``, ``a character device``, ...)."""
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a directory"))
    return next((name for test, name in kinds if test(mode)), "not a file")


def check_output_dir(out_dir):
    """Refuse, before any work, an output folder that cannot be written.

    ``out_dir`` must be a directory (or a symbolic link to one) or not exist yet; the empty
    path, a dangling symbolic link and a symbolic link loop are refused (:func:`check_out_path`).
    Its nearest existing ancestor must be a directory in which a file can be created (a probe
    file is created and removed, so a read-only or immutable folder, a read-only file system and
    a full one are caught here).  Returns ``out_dir`` as a str.
    """
    out_dir, probe_dir = check_out_path(out_dir)
    probe = os.path.join(probe_dir, f".hybridocc-write-check.tmp-{os.getpid()}-{secrets.token_hex(6)}")
    try:
        with open(probe, "xb") as handle:
            handle.write(b"\0" * 4096)
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise InputFileError(f"{out_dir}: cannot write into {probe_dir} ({exc.strerror or exc})") from None
    finally:
        try:
            os.unlink(probe)
        except OSError:  # never created (a read-only file system answers EROFS, not ENOENT)
            pass
    return out_dir


def check_out_path(out_dir):
    """``(out_dir as a str, its nearest existing ancestor)``, or InputFileError when ``out_dir``
    is empty, exists and is not a directory (through links that resolve), is a dangling
    symbolic link or a link loop, or lies below something that is not a directory."""
    out_dir = os.fspath(out_dir)
    if out_dir == "":
        raise InputFileError("output directory '': the path is empty; name a folder")
    _check_dir_entry(out_dir, out_dir)
    probe_dir = os.path.abspath(out_dir)
    while not os.path.lexists(probe_dir):
        probe_dir = os.path.dirname(probe_dir)
    if probe_dir != os.path.abspath(out_dir):
        _check_dir_entry(probe_dir, out_dir, ancestor=True)
    return out_dir, probe_dir


def _check_dir_entry(path, out_dir, *, ancestor=False):
    """Refuse ``path`` (``out_dir`` or its nearest existing ancestor) unless it is missing or a
    directory, through symbolic links that resolve."""
    if not os.path.lexists(path):
        return
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InputFileError(f"{out_dir}: {'cannot create the output directory, ' if ancestor else ''}"
                             f"{path} is a dangling symbolic link (to {os.readlink(path)})") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputFileError(f"{out_dir}: {'cannot create the output directory, ' if ancestor else ''}"
                                 f"{path} is a symbolic link loop") from None
        raise InputFileError(f"{out_dir}: cannot use the output directory ({exc.strerror or exc})") from None
    if not stat.S_ISDIR(mode):
        if ancestor:
            raise InputFileError(f"{out_dir}: cannot create the output directory, {path} is not a directory")
        raise InputFileError(f"{out_dir}: output directory path exists and is not a directory")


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


def fsync_file(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def check_output_file(path, what=None):
    """``path`` as a str, if a file may be written there: it does not exist yet, in an existing
    folder, or it is a regular file (not a symbolic link).  Else InputFileError, one line:
    ``"<what> <path>: is a directory, not a file"``, ``"... is not a regular file (a FIFO);
    hybridocc writes only regular files"`` (a device, a socket), ``"... is a symbolic link (to
    X); hybridocc does not write through links"``, ``"... cannot write, directory D does not
    exist"``.

    A file is written as a temporary renamed onto ``path``: the rename would *replace* a device
    node, a FIFO or a link rather than write into it (as root, ``/dev/full`` would become a
    regular file), so such a target is refused, never replaced.  ``what`` (e.g. ``"--json
    file"``) starts the message; without it the message starts with the path.
    """
    path = os.fspath(path)
    name = f"{what} {path}" if what else path
    if path == "":
        raise InputFileError(f"{what or 'output file'} '': the path is empty")
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:  # a name too long, no permission on a folder, a loop above it
        raise InputFileError(f"{name}: cannot write ({exc.strerror or exc})") from None
    if mode is not None and stat.S_ISLNK(mode):
        raise InputFileError(f"{name}: is a symbolic link (to {os.readlink(path)}); hybridocc does not write "
                             "through links")
    if mode is not None and stat.S_ISDIR(mode):
        raise InputFileError(f"{name}: is a directory, not a file")
    if mode is not None and not stat.S_ISREG(mode):
        raise InputFileError(f"{name}: is not a regular file ({file_kind(mode)}); hybridocc writes only regular files")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputFileError(f"{name}: cannot write, directory {parent} does not exist")
    return path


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
    check_output_file(path)
    remove_stale_temporaries(os.path.dirname(os.path.abspath(path)))
    tmp = _temp_name(path)
    try:
        yield tmp
        fsync_file(tmp)
        published = _publish(tmp, path, exclusive)
    except BaseException as exc:
        # OSError: a full disk (ENOSPC), a file over `ulimit -f` (EFBIG), a read-only file system;
        # OpenEXR reports the same failures as a plain RuntimeError ("Failed to write pixel data
        # ..."); its subclasses (RecursionError, NotImplementedError, a caller's own) are bugs
        if isinstance(exc, OSError) or type(exc) is RuntimeError:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).replace(tmp, path)
            raise InputFileError(f"{path}: cannot write ({reason})") from exc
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


PLAIN_NAME = re.compile(r"[^./\\\x00][^/\\\x00]*")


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
        if not isinstance(name, str) or not PLAIN_NAME.fullmatch(name):
            raise ParameterError(
                f"output file name must be a plain name not starting with '.', got {name!r}")
        if name in self._staged:
            raise ParameterError(f"output file {name!r} is staged twice")
        final = check_output_file(os.path.join(self.out_dir, name))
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
            fsync_file(tmp)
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
    """Write a set of files into ``out_dir`` so that they all appear, or none does (in a
    folder others share: a run's own folder is published whole by :func:`~hybridocc.io.run_folder.atomic_run_dir`).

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
        try:
            staging._commit()
        except OSError as exc:
            raise InputFileError(f"{staging.out_dir}: cannot write ({exc.strerror or exc})") from exc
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
