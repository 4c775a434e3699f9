"""pedloc's exception types.

Every error a user can cause with a file or an option is one of these, with a one-line
message that names the file, the row or topic, and the field.
"""

from __future__ import annotations

import errno
import os

__all__ = ["ConfigError", "DataError", "FitError", "PedlocError", "UsageError", "check_path",
           "describe_os_error"]


class PedlocError(Exception):
    """Base class of pedloc's errors.

    Attributes
    ----------
    status : str
        The ``estimates.csv`` status a pick gets when this error stops it
        (e.g. ``"unreadable"``, ``"missing_stream"``).
    """

    status: str = "error"

    def __init__(self, message: str, *, status: str | None = None) -> None:
        super().__init__(message)
        if status is not None:
            self.status = status


class DataError(PedlocError, ValueError):
    """A file, a column, a topic or a value in a recording is missing or malformed."""

    status = "unreadable"


class ConfigError(PedlocError, ValueError):
    """``dataset.toml`` or a command-line option is missing, malformed or out of range."""

    status = "bad_config"


class FitError(PedlocError, RuntimeError):
    """A pick was read but cannot be localised (e.g. the tension threshold is never reached)."""

    status = "fit_failed"


class UsageError(PedlocError, TypeError, ValueError):
    """The Python API was called wrongly: a wrong type, ``None``, or sequences of different
    lengths (a ``TypeError`` and a ``ValueError``, so either ``except`` catches it)."""

    status = "bad_input"


def check_path(value: object, name: str, what: str) -> str | os.PathLike[str]:
    """`value` if it is a path (a non-empty ``str`` or an ``os.PathLike``).

    Raises
    ------
    UsageError
        ``"{name}: expected the path of {what}, found ..."`` for None, bytes, a number or
        an empty string (which ``Path`` would read as the working folder).
    """
    if isinstance(value, os.PathLike) or (isinstance(value, str) and value):
        return value  # type: ignore[return-value]
    found = "None" if value is None else ("an empty str" if value == "" else
                                          f"a {type(value).__name__}")
    raise UsageError(f"{name}: expected the path of {what}, found {found}")


def describe_os_error(exc: OSError) -> str:
    """An operating-system error in words, without Python's ``[Errno N]`` or the path.

    ``PermissionError(13, ...)`` becomes ``"permission denied"``; a symlink loop
    ``"a loop of symbolic links"``; anything else the system's own text, lower-cased.
    """
    code = exc.errno
    if isinstance(exc, PermissionError) or code in (errno.EACCES, errno.EPERM):
        return "permission denied"
    if code == errno.ELOOP or "symlink loop" in str(exc).lower():
        return "a loop of symbolic links"
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a directory"
    if isinstance(exc, NotADirectoryError):
        return "a part of the path is not a directory"
    if code is not None:
        return os.strerror(code).lower()
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
