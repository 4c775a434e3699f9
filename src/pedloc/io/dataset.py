"""A dataset on disk (SPEC.md): ``dataset.toml``, ``trials.csv`` and the picks."""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..config import Config, read_config
from ..errors import DataError, UsageError, check_path, describe_os_error
from ..limits import check_in_range
from .csv_pick import not_text_error

__all__ = ["OUTCOMES", "Dataset", "Trial", "read_dataset", "read_trials"]

Outcome = Literal["success", "failed"]
OUTCOMES: tuple[str, ...] = ("success", "failed")
TRIAL_COLUMNS = ("trial", "file", "outcome", "probe_x", "probe_y", "probe_z")


@dataclass(frozen=True)
class Trial:
    """One row of ``trials.csv``.

    Attributes
    ----------
    name : str
        The trial's name.
    file : str
        The pick's path as written, relative to the dataset folder.
    outcome : {"success", "failed"}
        Whether the grasp held.
    probe_w : ndarray, shape (3,), or None
        The measured tree-side attachment point in {W}, m (None when unknown).
    pull_start_s : float or None
        When the pull began, in the pick's time base, if the user knows it.
    stiffness : float or None
        k for this pick, N/m, overriding ``dataset.toml``.
    rest_length : float or None
        l for this pick, m, overriding ``dataset.toml``.
    row : int
        The line of ``trials.csv`` it came from (header = 1).
    problem : str or None
        Why the row is unusable (read with ``strict=False``): its pick gets the status
        ``invalid_trial`` and this one-line message; ``outcome`` then holds the label as
        written.
    """

    name: str
    file: str
    outcome: Outcome
    probe_w: NDArray[np.float64] | None
    pull_start_s: float | None = None
    stiffness: float | None = None
    rest_length: float | None = None
    row: int = 0
    problem: str | None = None


@dataclass(frozen=True)
class Dataset:
    """A dataset folder.

    Attributes
    ----------
    root : Path
        The folder.
    config : Config
        Its ``dataset.toml``.
    trials : tuple of Trial
        ``trials.csv`` in file order.
    """

    root: Path
    config: Config
    trials: tuple[Trial, ...]

    def pick_path(self, trial: Trial) -> Path:
        """The pick's path, checked to lie inside the dataset folder.

        Raises
        ------
        DataError
            ``outside_dataset`` if the path leaves the folder; ``unreadable`` if it does
            not exist.
        UsageError
            If `trial` is not a :class:`Trial` (a trial's name: :meth:`trial` finds it).
        """
        if not isinstance(trial, Trial):
            hint = f": dataset.trial({trial!r}) finds a trial by name" if isinstance(trial, str) else ""
            raise UsageError(f"trial: expected a pedloc Trial (one of dataset.trials), found "
                             f"{'None' if trial is None else 'a ' + type(trial).__name__}{hint}")
        return resolve_pick_path(self.root, trial)

    def trial(self, name: str) -> Trial:
        """The trial called `name` (``KeyError`` if absent)."""
        for t in self.trials:
            if t.name == name:
                return t
        raise KeyError(name)


def resolve_pick_path(root: Path, trial: Trial) -> Path:
    """Resolve ``trial.file`` against `root`, refusing anything outside it.

    The path as written must stay inside the folder (no absolute path, no ``..`` that
    leaves it); a symbolic link the user put inside the folder (``picks/`` on a data disk,
    a link to a recording kept elsewhere) is followed.
    """
    if trial.problem is not None:
        raise DataError(trial.problem, status="invalid_trial")
    where = f"{root / 'trials.csv'}: row {trial.row}: file"
    rel = Path(trial.file)
    absolute = rel.is_absolute()
    if os.sep == "/" and "\\" in trial.file and not os.path.lexists(root / rel):
        windows = PureWindowsPath(trial.file)  # written on Windows: picks\pick_001.csv
        absolute = bool(windows.drive or windows.root)
        rel = Path(windows.as_posix())
    if absolute:
        raise DataError(f"{where}: {trial.file!r} is an absolute path; it must be relative to "
                        f"the dataset folder", status="outside_dataset")
    base = Path(os.path.abspath(root))
    path = Path(os.path.normpath(base / rel))
    if not _inside(path, base) or (".." in rel.parts and not _inside_resolved(base / rel, base)):
        raise DataError(f"{where}: {trial.file!r} points outside the dataset folder",
                        status="outside_dataset")
    try:
        (base / rel).stat()
    except FileNotFoundError:
        raise DataError(f"{where}: {trial.file!r} does not exist", status="unreadable") from None
    except OSError as exc:
        raise DataError(f"{where}: {trial.file!r} cannot be read ({describe_os_error(exc)})",
                        status="unreadable") from None
    return root / rel


def _inside(path: Path, base: Path) -> bool:
    return path == base or base in path.parents


def _inside_resolved(path: Path, base: Path) -> bool:
    """Whether `path` stays inside `base` once symbolic links are followed: a ``..`` after
    a link goes up from where the link points, not from where it sits."""
    try:
        return _inside(path.resolve(), base.resolve())
    except (RuntimeError, OSError):  # a loop of links: stat() names it
        return True


def _optional_float(src: Path, row: int, name: str, text: str, *,
                    checked: bool = False) -> float | None:
    """A cell as a finite float (None when empty); `checked` cells (a physical parameter
    overriding ``dataset.toml``) must also lie in :mod:`pedloc.limits`' range."""
    text = text.strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{src}: row {row}: column {name}: expected a number, found {text!r}") from None
    if checked:
        return check_in_range(f"{src}: row {row}: column {name}", name, value, error=DataError)
    if not math.isfinite(value):
        raise DataError(f"{src}: row {row}: column {name}: expected a finite number, "
                        f"found {text!r}")
    return value


def _read_table(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and non-blank rows of a CSV file, each row with its file line (header = its own).

    Raises
    ------
    DataError
        ``unreadable`` for a missing, unreadable, binary, empty or malformed file, and for
        a header that names a column twice.
    """
    try:
        if path.exists() and not path.is_file() and not path.is_dir():
            raise DataError(f"{path}: not a regular file, expected a CSV file",
                            status="unreadable")
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DataError(f"{path}: no such file", status="unreadable") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a directory, expected a CSV file", status="unreadable") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot be read ({describe_os_error(exc)})",
                        status="unreadable") from None
    if b"\x00" in raw:
        raise not_text_error(path, raw[:2])
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: byte {exc.start}: not UTF-8 text, expected a CSV file",
                        status="unreadable") from None
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(io.StringIO(text))
    try:
        while True:
            first_line = reader.line_num + 1
            try:
                record = next(reader)
            except StopIteration:
                break
            if record and any(c.strip() for c in record):
                rows.append((first_line, record))
    except csv.Error as exc:
        raise DataError(f"{path}: line {reader.line_num}: not valid CSV ({exc})",
                        status="unreadable") from None
    if not rows:
        raise DataError(f"{path}: empty file", status="unreadable")
    header_line, header_cells = rows[0]
    header = [h.strip() for h in header_cells]
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise DataError(f"{path}: row {header_line}: column {name!r} appears twice in the "
                            f"header", status="unreadable")
        seen.add(name)
    return header, rows[1:]


def _trial_row(path: Path, header: list[str], index: dict[str, int], raw: list[str], line: int,
               seen: dict[str, int]) -> Trial:
    """One row of ``trials.csv`` (`seen` maps names to their rows, to catch repeats)."""
    if len(raw) != len(header):
        raise DataError(f"{path}: row {line}: {len(raw)} fields, expected {len(header)}")
    row = {name: raw[j] for name, j in index.items()}
    name = row["trial"].strip()
    if not name:
        raise DataError(f"{path}: row {line}: column trial: empty")
    if name in seen:
        raise DataError(f"{path}: row {line}: column trial: {name!r} repeats row {seen[name]}")
    seen[name] = line
    file = row["file"].strip()
    if not file:
        raise DataError(f"{path}: row {line}: column file: empty")
    outcome = row["outcome"].strip().lower()
    if outcome not in OUTCOMES:
        raise DataError(f"{path}: row {line}: column outcome: unknown label "
                        f"{row['outcome'].strip()!r}, expected success or failed")
    probe_txt = [row[c].strip() for c in ("probe_x", "probe_y", "probe_z")]
    probe: NDArray[np.float64] | None
    if not any(probe_txt):
        probe = None
    else:
        vals = []
        for col, txt in zip(("probe_x", "probe_y", "probe_z"), probe_txt, strict=True):
            v = _optional_float(path, line, col, txt)
            if v is None:
                raise DataError(f"{path}: row {line}: column {col}: empty while the other "
                                f"probe columns are given")
            vals.append(v)
        probe = np.array(vals)
    return Trial(
        name=name,
        file=file,
        outcome=outcome,  # type: ignore[arg-type]
        probe_w=probe,
        pull_start_s=_optional_float(path, line, "pull_start", row.get("pull_start", "")),
        stiffness=_optional_float(path, line, "stiffness", row.get("stiffness", ""),
                                  checked=True),
        rest_length=_optional_float(path, line, "rest_length", row.get("rest_length", ""),
                                    checked=True),
        row=line,
    )


def read_trials(path: str | Path, *, strict: bool = True) -> tuple[Trial, ...]:
    """Read ``trials.csv``.

    Parameters
    ----------
    path : path
    strict : bool
        Raise on the first bad row (default); otherwise keep bad rows as trials whose
        ``problem`` says what is wrong, so a batch can report them and run the rest.

    Raises
    ------
    DataError
        With the file, the row and the column: a missing column, an empty or duplicated
        trial name, an unknown outcome, a probe that is not a number (rows: only when
        `strict`).
    """
    path = Path(path)
    header, rows = _read_table(path)
    index = {name: i for i, name in enumerate(header)}
    missing = [c for c in TRIAL_COLUMNS if c not in index]
    if missing:
        raise DataError(f"{path}: missing column{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(missing)} (found: {', '.join(header)})",
                        status="missing_stream")
    trials = []
    seen: dict[str, int] = {}
    for line, raw in rows:
        try:
            trials.append(_trial_row(path, header, index, raw, line, seen))
        except DataError as exc:
            if strict:
                raise
            cells = dict(zip(header, raw, strict=False))
            trials.append(Trial(
                name=cells.get("trial", "").strip() or f"row {line}",
                file=cells.get("file", "").strip(),
                outcome=cells.get("outcome", "").strip(),  # type: ignore[arg-type]
                probe_w=None, row=line, problem=str(exc)))
    return tuple(trials)


def read_dataset(path: str | Path, *, strict: bool = True) -> Dataset:
    """Read a dataset folder's ``dataset.toml`` and ``trials.csv``.

    The picks themselves are read one at a time (:meth:`Dataset.pick_path`, then
    :func:`pedloc.io.read_pick`), so that one bad pick does not stop the others; with
    ``strict=False`` a bad row of ``trials.csv`` does not either (see :func:`read_trials`).

    Raises
    ------
    DataError, ConfigError
        If the folder, ``dataset.toml`` or ``trials.csv`` is missing or malformed.
    UsageError
        If `path` is not a path (None, bytes, an empty string).
    """
    root = Path(check_path(path, "path", "a dataset folder"))
    if not root.is_dir():
        raise DataError(f"{root}: not a dataset folder (expected dataset.toml and trials.csv)")
    config = read_config(root / "dataset.toml")
    trials_path = root / "trials.csv"
    if not trials_path.exists():
        raise DataError(f"{trials_path}: no such file")
    if not trials_path.is_file():
        raise DataError(f"{trials_path}: not a regular file, expected trials.csv")
    return Dataset(root=root, config=config, trials=read_trials(trials_path, strict=strict))
