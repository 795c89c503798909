"""User-facing errors.

Anything a researcher can cause — a malformed file, an unknown character, an unreadable
image, impossible parameters — is raised as a :class:`TBError` with a message that fits on
one line and says what to do. The CLI prints it as ``error: <message>`` and exits non-zero
without a traceback; library callers (notebooks) can catch it like any exception.
"""

from __future__ import annotations


class TBError(Exception):
    """An error caused by input the user can fix; its message is one line."""

    exit_code = 2

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class ConfigError(TBError):
    """A protocol, participant or population file is malformed or out of range."""


class DataError(TBError):
    """Character data, an image or a recording cannot be read or is not what it should be."""


class RobotFault(TBError):
    """The robot (simulated or real) reported a fault or could not be reached."""

    exit_code = 3


class StorageError(TBError):
    """A file could not be written or read because of the file system (read-only, permission,
    disk full, file too large): the message names the path and what to do."""

    exit_code = 5


#: What to do about an operating-system error, by errno name.
_OS_ADVICE = {
    "EROFS": ("the file system is read-only", "choose a folder on a writable disk"),
    "EACCES": ("permission denied", "check the folder's owner and permissions, or choose "
               "another folder"),
    "EPERM": ("operation not permitted", "check the folder's owner and permissions, or "
              "choose another folder"),
    "ENOSPC": ("no space left on the disk", "free some space (or choose another disk)"),
    "EDQUOT": ("the disk quota is used up", "free some space or ask for a larger quota"),
    "EFBIG": ("the file is too large for this file system or for the file-size limit "
              "(ulimit -f)", "raise the limit or choose another disk"),
    "ENAMETOOLONG": ("the path is too long", "choose a shorter folder path"),
    "EMFILE": ("too many open files", "raise the open-file limit (ulimit -n)"),
    "EIO": ("input/output error", "check the disk (it may be failing or disconnected)"),
}


def describe_os_error(err: OSError, path: object = None, then: str = "") -> str:
    """``<path>: <what went wrong> — <what to do>`` for an operating-system error; ``path`` is
    used when the error carries none (a failed write or fsync names no file)."""
    import errno as errno_mod

    where = err.filename if err.filename is not None else path
    name = errno_mod.errorcode.get(err.errno or -1, "")
    what, remedy = _OS_ADVICE.get(name, ((err.strerror or str(err)).rstrip(".").lower(), ""))
    text = f"{where}: {what}" if where is not None else what
    if err.filename2 is not None:
        text += f" (→ {err.filename2})"
    if remedy:
        text += f"; {remedy}"
    if then:
        text += f"; {then}"
    return text


def naming_path(path: object):
    """A context in which an OSError that names no file (a failed write, flush or fsync) is
    given ``path``, so that whoever reports it can say where it happened."""
    from contextlib import contextmanager

    @contextmanager
    def _naming():
        try:
            yield
        except OSError as e:
            if e.filename is None:
                e.filename = str(path)
            raise

    return _naming()
