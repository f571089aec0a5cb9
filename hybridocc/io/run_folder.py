"""Whole output folders, published with one rename: :func:`atomic_run_dir`.

The files of a run (a render's, a truth's, an export's, an animation's) are written into a
sibling staging folder (:func:`hybridocc.io.atomic.stage_name`), which is then renamed onto the
new folder's name or, for an existing folder, exchanged with it in one
``renameat2(RENAME_EXCHANGE)`` (:func:`exchange_paths`); the old folder's entries that are not
a run's outputs (a user's files) are carried into the new one by hard links first.  Where no
exchange can be made (a mount point, no support, an entry that cannot be linked) the run is
published in place, its index files removed first and written last, so that no index ever sits
beside another run's files (docs/output_format.md, "Atomicity").
"""
import contextlib
import ctypes
import errno
import os
import shutil
import stat
import sys

from ..errors import InputFileError, ParameterError
from .atomic import (PLAIN_NAME, check_out_path, file_kind, fsync_dir, fsync_file, is_temporary, remove_stale_temporaries,
                     remove_tree, stage_name)

_RENAME_EXCHANGE = 2  # <linux/fs.h> RENAME_EXCHANGE; macOS's RENAME_SWAP of renamex_np is 2 too
_AT_FDCWD = -100
#: errors of an exchange (or of staging beside the folder) that mean "not here": no system call
#: (ENOSYS), a file system without it (EINVAL: NFS, some FUSE), a mount point (EBUSY, EXDEV),
#: a parent folder this process may not write (EACCES, EPERM)
_CANNOT_SWAP = {errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV, errno.EBUSY,
                errno.EACCES, errno.EPERM}


def _libc_function(name, argtypes):
    try:
        function = getattr(ctypes.CDLL(None, use_errno=True), name)
    except (OSError, AttributeError, TypeError):
        return None
    function.argtypes, function.restype = argtypes, ctypes.c_int
    return function


_renameat2 = (_libc_function("renameat2", [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                           ctypes.c_uint]) if sys.platform.startswith("linux") else None)
_renamex_np = (_libc_function("renamex_np", [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint])
               if sys.platform == "darwin" else None)


def exchange_paths(a, b):
    """Swap the two existing paths ``a`` and ``b`` in one atomic step: Linux's
    ``renameat2(RENAME_EXCHANGE)`` (glibc 2.28), macOS's ``renamex_np(RENAME_SWAP)``.

    Raises OSError: ENOSYS where neither exists, EINVAL where the file system cannot (NFS, some
    FUSE file systems), or the call's own error.
    """
    a, b = os.fsencode(a), os.fsencode(b)
    if _renameat2 is not None:
        result = _renameat2(_AT_FDCWD, a, _AT_FDCWD, b, _RENAME_EXCHANGE)
    elif _renamex_np is not None:
        result = _renamex_np(a, b, _RENAME_EXCHANGE)
    else:
        raise OSError(errno.ENOSYS, "no atomic exchange of two paths on this system", os.fsdecode(a))
    if result != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), os.fsdecode(a), None, os.fsdecode(b))


class RunStaging:
    """An output folder being written by :func:`atomic_run_dir`.

    ``out_dir`` is the folder's final path (as the caller named it: what manifests describe);
    ``directory`` the staging folder the files go into.  :meth:`path` gives the path to write
    the file ``name`` to (write it there, by any writer: the folder is private until it is
    published); :meth:`subdir` a sub-folder written and published with this one.
    """

    def __init__(self, out_dir, directory):
        self.out_dir = out_dir
        self.directory = directory

    def path(self, name):
        """The path (str) to write the output file ``name`` to: a plain name, no separator, not
        starting with ``.`` (reserved for temporaries), not used before in this folder."""
        return os.path.join(self.directory, self._new(name))

    def subdir(self, name):
        """A :class:`RunStaging` of the new sub-folder ``name`` (a plain name, as :meth:`path`)."""
        name = self._new(name)
        os.mkdir(os.path.join(self.directory, name))
        return RunStaging(os.path.join(self.out_dir, name), os.path.join(self.directory, name))

    def _new(self, name):
        if not isinstance(name, str) or not PLAIN_NAME.fullmatch(name):
            raise ParameterError(f"output file name must be a plain name not starting with '.', got {name!r}")
        if os.path.lexists(os.path.join(self.directory, name)):
            raise ParameterError(f"output file {name!r} is staged twice")
        return name


def _no_owned(directory, top):
    return set()


@contextlib.contextmanager
def atomic_run_dir(out_dir, *, owned=_no_owned, indexes=()):
    """Write one run's output folder ``out_dir`` so that a reader -- and a kill -9 at any moment
    -- finds the old folder or the new one, whole, never a mixture.

    Inside the block, write each file to ``staging.path(name)`` (sub-folders:
    ``staging.subdir(name)``); they go into a staging folder
    ``.<name>.stage-<host>-<pid>-<random>`` beside ``out_dir``.  When the block exits normally
    every file is fsync'ed and the folder published with one rename:

    * a new ``out_dir`` (its missing parents are created, and removed again on failure): the
      staging folder is renamed onto the name;
    * an existing one: the entries of the old folder that are not a run's outputs (``owned``
      says which are) -- a user's notes, folders, links -- are hard-linked into the staging
      folder (so they stay, the same files), then the two are exchanged in one
      :func:`exchange_paths`, and the old contents are removed.  A name the new run writes
      replaces the old entry only where both are regular files (or both folders, merged the
      same way); anything else there is refused before anything changes.
    * where an existing folder cannot be exchanged -- a mount point, the current directory
      (or a folder above it), a folder whose parent this process may not write, a file system
      without the exchange (NFS), an entry that cannot be hard-linked -- the files are staged
      inside ``out_dir`` and moved in one by one, the ``indexes`` (e.g. ``manifest.json``)
      published last and the old run's indexes removed first: until the last step the folder
      holds no index, so a reader that needs one (``--verify``, ``load_export``) finds no run
      rather than a wrong one (docs/output_format.md, "Atomicity").

    When the block raises, the staging folder is removed: nothing of the run appears and the old
    folder is untouched.  OS errors -- a full disk, a file over ``ulimit -f``, a read-only file
    system -- become one-line InputFileError naming ``out_dir``.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder (a symbolic link to a folder is followed: the folder it names is replaced).
        The empty path, a dangling link, a link loop and a non-directory raise InputFileError.
    owned : callable(directory, top) -> set of str, keyword-only
        The names in the existing ``directory`` that are a run's outputs (``top``: the output
        folder itself, else a sub-folder both runs wrote): dropped, or replaced by the new run's.
        Default: none (every old entry is kept).
    indexes : sequence of str, keyword-only
        The names a reader needs to accept the folder, in publishing order (only the fallback
        above uses them).

    Yields
    ------
    RunStaging
    """
    out_dir, _ = check_out_path(out_dir)
    target = os.path.realpath(out_dir)
    created = _make_parents(os.path.dirname(target), out_dir)
    exists = os.path.isdir(target)
    remove_stale_temporaries(os.path.dirname(target), files=False)
    if exists:
        remove_stale_temporaries(target)
    stage, done = None, False
    try:
        try:
            stage, in_place = _make_stage(target, exists)
        except OSError as exc:
            raise InputFileError(f"{out_dir}: cannot write the output folder ({exc.strerror or exc})") from exc
        try:
            yield RunStaging(out_dir, stage)
            _fsync_tree(stage)
            if in_place:
                _publish_in_place(stage, target, owned, tuple(indexes))
            elif not exists:
                os.rename(stage, target)  # the new folder appears whole
            elif not _publish_swap(stage, target, owned):
                _publish_in_place(_restage_inside(stage, target), target, owned, tuple(indexes))
            fsync_dir(os.path.dirname(target))
            done = True
        except OSError as exc:
            raise InputFileError(f"{out_dir}: cannot write the output folder ({exc.strerror or exc})") from exc
        except InputFileError as exc:  # a writer's message names the staging folder: name the folder
            exc.args = tuple(a.replace(stage, out_dir) if isinstance(a, str) else a for a in exc.args)
            raise
    finally:
        for path in (stage, _STAGED_INSIDE.pop(stage, None)):
            if path and os.path.lexists(path):
                try:
                    remove_tree(path)
                except OSError:
                    pass  # a stale staging folder: the next write here removes it
        if not done:
            for folder in created:  # the parents this call made, deepest first, while empty
                try:
                    os.rmdir(folder)
                except OSError:
                    break


def _make_parents(parent, out_dir):
    """Create ``parent`` and its missing ancestors; the folders created, deepest first."""
    missing = []
    while not os.path.lexists(parent):
        missing.append(parent)
        parent = os.path.dirname(parent)
    for folder in reversed(missing):
        try:
            os.mkdir(folder)
        except FileExistsError:
            pass
        except OSError as exc:
            raise InputFileError(f"{out_dir}: cannot create output directory ({exc.strerror or exc})") from exc
    return missing


def _cannot_swap(target):
    """Whether the existing folder ``target`` must be written in place: a mount point cannot be
    renamed, and the current directory (or one above it) would leave this process -- and the
    shell that started it -- in the removed old folder."""
    cwd = os.path.realpath(os.getcwd())
    return os.path.ismount(target) or os.path.commonpath([cwd, target]) == target


def _make_stage(target, exists):
    """``(staging folder, in place)``: beside ``target``, or inside it (in place)."""
    if not (exists and _cannot_swap(target)):
        stage = stage_name(os.path.dirname(target), os.path.basename(target))
        try:
            os.mkdir(stage)
            return stage, False
        except OSError as exc:
            if not exists or exc.errno not in _CANNOT_SWAP:
                raise
    stage = stage_name(target, os.path.basename(target))
    os.mkdir(stage)
    return stage, True


#: staging folder beside a folder -> the one inside it that replaced it (:func:`_restage_inside`)
_STAGED_INSIDE = {}


def _restage_inside(stage, target):
    """Move the staged files from ``stage`` (beside ``target``) into a staging folder inside
    ``target``, for the in-place fallback (one rename where the file system allows, else a copy)."""
    inside = stage_name(target, os.path.basename(target))
    _STAGED_INSIDE[stage] = inside
    try:
        os.rename(stage, inside)
    except OSError:
        shutil.copytree(stage, inside, symlinks=True)
        _fsync_tree(inside)
    return inside


def _fsync_tree(folder):
    """fsync every regular file and folder below ``folder`` (links are not followed)."""
    for root, dirs, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            if os.path.isfile(path) and not os.path.islink(path):
                fsync_file(path)
        fsync_dir(root)


def _copy_owner_and_mode(source, destination):
    """Give the folder ``destination`` the permissions (and, where allowed, owner) of ``source``."""
    info = os.lstat(source)
    try:
        os.chown(destination, info.st_uid, info.st_gid)
    except OSError:
        pass  # not ours to give away: it stays this process's
    os.chmod(destination, stat.S_IMODE(info.st_mode))


def _publish_swap(stage, target, owned):
    """Publish ``stage`` over the existing folder ``target`` by carrying the old folder's own
    entries in and exchanging the two; False (and ``stage`` as it was) where this cannot be done
    here, so the caller publishes in place."""
    made = []
    try:
        carried = _carry(target, stage, owned, True, made)
    except OSError:  # an entry of the old folder cannot be hard-linked into the new one (EPERM, EXDEV, ...)
        _undo(made)
        return False
    _copy_owner_and_mode(target, stage)
    fsync_dir(stage)
    try:
        exchange_paths(stage, target)
    except OSError as exc:
        if exc.errno not in _CANNOT_SWAP:
            raise
        _undo(made)
        return False
    # the old folder is now at `stage`: keep what appeared in it after it was carried
    for name in os.listdir(stage):
        if name not in carried and not os.path.lexists(os.path.join(target, name)) and not is_temporary(name) \
                and name not in owned(stage, True):
            try:
                os.rename(os.path.join(stage, name), os.path.join(target, name))
            except OSError:
                pass
    fsync_dir(target)
    remove_tree(stage)
    return True


def _undo(made):
    """Remove the hard links and folders :func:`_carry` made, last first."""
    for path in reversed(made):
        try:
            os.rmdir(path) if os.path.isdir(path) and not os.path.islink(path) else os.unlink(path)
        except OSError:
            pass


def _conflict(old, new, old_mode, new_mode):
    return InputFileError(f"{old}: is {file_kind(old_mode)} where this run writes "
                          f"{'a file' if stat.S_ISREG(new_mode) else file_kind(new_mode)}; hybridocc replaces "
                          "only regular files it wrote")


def _carry(old, new, owned, top, made):
    """Hard-link into folder ``new`` every entry of folder ``old`` that is not a run's output
    (``owned``); the names carried.  A name both hold: two regular files, the new one stays; two
    folders, merged the same way; else InputFileError.  ``made`` collects what was created."""
    mine = owned(old, top)
    carried = []
    for name in sorted(os.listdir(old)):
        if name in mine or is_temporary(name):
            continue
        source, destination = os.path.join(old, name), os.path.join(new, name)
        mode = os.lstat(source).st_mode
        if os.path.lexists(destination):
            new_mode = os.lstat(destination).st_mode
            if stat.S_ISDIR(mode) and stat.S_ISDIR(new_mode):
                _carry(source, destination, owned, False, made)
            elif not (stat.S_ISREG(mode) and stat.S_ISREG(new_mode)):
                raise _conflict(source, destination, mode, new_mode)
            continue
        _link_tree(source, destination, made)
        carried.append(name)
    return carried


def _link_tree(source, destination, made):
    """``destination`` as a copy of ``source`` made of hard links (folders recreated)."""
    if stat.S_ISDIR(os.lstat(source).st_mode):
        os.mkdir(destination)
        made.append(destination)
        _copy_owner_and_mode(source, destination)
        for name in os.listdir(source):
            _link_tree(os.path.join(source, name), os.path.join(destination, name), made)
        return
    os.link(source, destination, follow_symlinks=False)  # a symbolic link itself, not its target
    made.append(destination)


def _check_in_place(stage, target):
    """Refuse, before anything changes, a staged name whose old entry is neither a regular file
    (under a file) nor a folder (under a folder)."""
    for name in os.listdir(stage):
        old = os.path.join(target, name)
        if not os.path.lexists(old):
            continue
        mode, new_mode = os.lstat(old).st_mode, os.lstat(os.path.join(stage, name)).st_mode
        if stat.S_ISDIR(mode) and stat.S_ISDIR(new_mode):
            _check_in_place(os.path.join(stage, name), old)
        elif not (stat.S_ISREG(mode) and stat.S_ISREG(new_mode)):
            raise _conflict(old, os.path.join(stage, name), mode, new_mode)


def _publish_in_place(stage, target, owned, indexes, top=True):
    """Move the staged entries into ``target`` one by one: the old run's indexes removed first,
    then the data, then the old run's other outputs, then the new indexes in order."""
    if top:
        _check_in_place(stage, target)
    names = set(os.listdir(stage))
    mine = owned(target, top)
    for name in indexes:
        if name in mine:
            os.unlink(os.path.join(target, name))
    fsync_dir(target)
    for name in sorted(names - set(indexes)):
        source, destination = os.path.join(stage, name), os.path.join(target, name)
        if os.path.isdir(source) and os.path.isdir(destination):
            _publish_in_place(source, destination, owned, indexes, top=False)
        else:
            os.replace(source, destination)
    for name in sorted(mine - names - set(indexes)):
        remove_tree(os.path.join(target, name))
    fsync_dir(target)
    for name in indexes:
        if name in names:
            os.replace(os.path.join(stage, name), os.path.join(target, name))
    fsync_dir(target)
