"""One front door for reading a pick, whatever its recording form.

A reader is a function ``(path, config) -> Pick``; :func:`read_pick` chooses it from the
path: ``*.csv`` (pose or joint form), a ROS 2 bag directory (``metadata.yaml`` with
``.db3`` or ``.mcap``) or a ROS 1 ``*.bag``.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

from ..config import Config
from ..errors import DataError, PedlocError, UsageError, check_path, describe_os_error
from ..pick import Pick
from .csv_pick import read_csv_pick

__all__ = ["Reader", "read_pick", "reader_for"]

Reader = Callable[[Path, Config], Pick]


def _read_bag(path: Path, config: Config) -> Pick:
    from .bag import read_bag_pick

    return read_bag_pick(path, config)


def reader_for(path: str | Path) -> tuple[str, Reader]:
    """The recording form of `path` and the reader for it.

    Raises
    ------
    DataError
        ``unreadable`` when the path is none of the known forms.
    """
    p = Path(path)
    kind = _kind(p)
    if kind == "other":
        raise DataError(f"{p}: not a regular file or a ROS 2 bag folder (a FIFO, socket or "
                        f"device is not read)", status="unreadable")
    if kind == "dir":
        if not os.access(p, os.R_OK | os.X_OK):
            raise DataError(f"{p}: cannot be read (permission denied)", status="unreadable")
        if (p / "metadata.yaml").exists():
            return "ros2 bag", _read_bag
        # a recorder that was killed writes no metadata.yaml: its storage file still reads
        storage = sorted(f.name for f in p.iterdir() if f.suffix.lower() in (".db3", ".mcap"))
        hint = (f" (name its {storage[0]} itself, or restore metadata.yaml with `ros2 bag "
                f"reindex`)" if len(storage) == 1 else
                " (restore metadata.yaml with `ros2 bag reindex`)" if storage else "")
        raise DataError(f"{p}: a directory without metadata.yaml is not a ROS 2 bag{hint}",
                        status="unreadable")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return "csv", read_csv_pick
    if suffix == ".bag":
        return "ros1 bag", _read_bag
    if suffix in (".db3", ".mcap"):
        return "ros2 bag", _read_bag
    if not p.exists():
        raise DataError(f"{p}: no such file", status="unreadable")
    if p.name.lower().endswith(".bag.active"):
        raise DataError(f"{p}: a ROS 1 recording cut short (`rosbag record` names its bag "
                        f".bag.active until it stops): `rosbag reindex` it and name it .bag",
                        status="unreadable")
    raise DataError(f"{p}: unknown recording form (expected .csv, .bag or a ROS 2 bag folder)",
                    status="unreadable")


def read_pick(path: str | Path, config: Config) -> Pick:
    """Read one pick in any recording form SPEC.md allows.

    Parameters
    ----------
    path : str or Path
        A pick CSV, a ROS 2 bag directory or file, or a ROS 1 bag.
    config : Config
        The dataset's configuration (force sign, robot, topics).

    Raises
    ------
    DataError
        A one-line message naming the file, row or topic, and field; its ``status`` is the
        ``estimates.csv`` status (``unreadable``, ``missing_stream``).
    UsageError
        If `path` is not a path or `config` not a :class:`Config`.
    """
    p = Path(check_path(path, "path", "a recording"))
    if not isinstance(config, Config):
        raise UsageError(f"config: expected a pedloc Config (pedloc.read_config(path)), found "
                         f"{'None' if config is None else 'a ' + type(config).__name__}")
    if _kind(p) == "missing":
        raise DataError(f"{p}: no such file", status="unreadable")
    _, reader = reader_for(p)
    try:
        return reader(p, config)
    except PedlocError:
        raise
    except OSError as exc:  # permission denied, a symlink loop, an I/O error
        raise DataError(f"{p}: cannot be read ({describe_os_error(exc)})",
                        status="unreadable") from None


def _kind(path: Path) -> str:
    """``file``, ``dir``, ``missing`` or ``other`` (FIFO, socket, device), without opening it."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        raise DataError(f"{path}: cannot be read ({describe_os_error(exc)})",
                        status="unreadable") from None
    if stat.S_ISDIR(mode):
        return "dir"
    if stat.S_ISREG(mode):
        return "file"
    return "other"
