"""Input files: the one check that a path a caller names as a file to read is a regular file.

A FIFO, a device, a socket or a directory given where a file is read would hang (a FIFO with
no writer), read forever (``/dev/zero``) or fail deep in a parser with a message that names the
wrong problem; :func:`check_input_file` refuses them first, in one line that says what the path
is (docs/errors.md, "Files").
"""
import os
import stat

from ..errors import InputFileError

__all__ = ["check_input_file"]

_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def check_input_file(path, what="file"):
    """``path`` (str or os.PathLike) as a str, if it names a regular file (through symbolic
    links); else InputFileError: ``"<what> <path>: no such file"``, ``"... is a directory"``, or
    ``"... is not a regular file (a FIFO)"`` (device, socket)."""
    path = os.fspath(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise InputFileError(f"{what} {path}: no such file") from None
    except OSError as exc:  # a symlink loop, a name too long, no permission on a folder
        raise InputFileError(f"{what} {path}: cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise InputFileError(f"{what} {path}: is a directory, not a file")
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "not a file")
        raise InputFileError(f"{what} {path}: is not a regular file ({kind})")
    return path
