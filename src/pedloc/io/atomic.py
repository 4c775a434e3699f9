"""Output folders: written whole or not at all, and never over what pedloc did not write.

Every folder pedloc writes (``evaluate --out``, ``demo --out``, ``simulate --out``) is
written into a hidden sibling ``.NAME.tmp-*`` and renamed into place only once complete,
with a manifest, :data:`MANIFEST_NAME`, listing each file it wrote (path, size, sha256)
and pedloc's version. An existing folder is replaced only if it is empty or holds
nothing but files its manifest lists, unchanged (:func:`check_output_folder`); anything
else is refused with one line naming the folder and the first file in the way.

SIGINT and SIGTERM (:func:`handle_interrupts`) abort the write: the hidden sibling is
removed and an earlier folder is left as it was. The swap and the clean-up themselves
run with interrupts deferred, so a signal never leaves a ``.NAME.old-*`` or half a
``.NAME.tmp-*`` behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import ConfigError

__all__ = [
    "MANIFEST_NAME",
    "Terminated",
    "atomic_folder",
    "check_interrupted",
    "check_output_folder",
    "handle_interrupts",
    "interrupt_signal",
    "write_manifest",
]

#: The manifest pedloc writes into every output folder.
MANIFEST_NAME = ".pedloc-manifest.json"
#: Files by which an output of a pedloc that wrote no manifest is recognised.
_LEGACY_MARKERS = ("summary.json", "estimates.csv", "simulation.toml")
_CHUNK = 1 << 20


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (a ``KeyboardInterrupt``, so every clean-up runs)."""


_state: dict[str, Any] = {"signal": None, "defer": 0}


def interrupt_signal() -> int | None:
    """The signal (``SIGINT``/``SIGTERM``) received under :func:`handle_interrupts`, if any."""
    return _state["signal"]


def _raise_for(signum: int) -> None:
    if signum == signal.SIGTERM:
        raise Terminated("terminated (SIGTERM)")
    raise KeyboardInterrupt


def check_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` (:class:`Terminated` for SIGTERM) if a signal came.

    A signal is remembered even where its exception was swallowed (an exception raised
    in a finalizer or a library's ``except BaseException``), so that a run that was
    asked to stop never goes on to replace its output.
    """
    signum = _state["signal"]
    if signum is not None:
        _raise_for(signum)


def _on_signal(signum: int, frame: Any) -> None:
    _state["signal"] = signum
    if not _state["defer"]:
        _raise_for(signum)


@contextmanager
def handle_interrupts() -> Iterator[None]:
    """Treat SIGTERM as Ctrl-C while the block runs (in the main thread; else a no-op).

    A signal the process was started ignoring (``nohup``, a background job's SIGINT)
    stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["signal"] = None
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(s) is not signal.SIG_IGN}  # nohup & co. stay ignored
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _state["signal"] = None


@contextmanager
def _deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM's exception until the block is done, then raise it."""
    _state["defer"] += 1
    try:
        yield
    finally:
        _state["defer"] -= 1
    if not _state["defer"]:
        check_interrupted()


def _sibling(parent: Path, name: str, tag: str) -> Path:
    """Create a fresh hidden sibling folder (mode from the umask, unlike mkdtemp's 0700)."""
    while True:
        path = parent / f".{name}.{tag}-{secrets.token_hex(6)}"
        try:
            path.mkdir()
        except FileExistsError:  # pragma: no cover - astronomically unlikely
            continue
        return path


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        while chunk := fh.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _entries(folder: Path) -> list[tuple[str, Path]]:
    """Every file, link and folder under `folder` (relative POSIX path, path), sorted."""
    found: list[tuple[str, Path]] = []
    for dirpath, dirnames, filenames in os.walk(folder):
        here = Path(dirpath)
        for name in dirnames + filenames:
            path = here / name
            found.append((path.relative_to(folder).as_posix(), path))
    return sorted(found)


def write_manifest(folder: str | Path) -> Path:
    """Write :data:`MANIFEST_NAME` into `folder`, listing every file under it.

    Returns
    -------
    Path
        The manifest's path.
    """
    folder = Path(folder)
    files = {rel: {"size": path.stat().st_size, "sha256": _sha256(path)}
             for rel, path in _entries(folder)
             if rel != MANIFEST_NAME and path.is_file() and not path.is_symlink()}
    manifest = {"written_by": "pedloc", "pedloc_version": __version__, "files": files}
    path = folder / MANIFEST_NAME
    path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return path


def _read_manifest(out: Path, option: str) -> dict[str, Any]:
    where = f"{option} {out}"
    try:
        data = json.loads((out / MANIFEST_NAME).read_text(encoding="utf-8"))
        files = data["files"]
        if data.get("written_by") != "pedloc" or not isinstance(files, dict):
            raise ValueError
        return {str(k): v for k, v in files.items()}
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise ConfigError(f"{where}: {MANIFEST_NAME} is unreadable, so pedloc cannot prove "
                          f"it wrote this folder; refusing to replace it") from None


def _first_foreign(out: Path, option: str) -> str | None:
    """The first entry of `out` that its manifest does not vouch for (None: all are)."""
    listed = _read_manifest(out, option)
    folders = {p for rel in listed for p in Path(rel).parents if str(p) != "."}
    for rel, path in _entries(out):
        if rel == MANIFEST_NAME:
            continue
        if path.is_dir() and not path.is_symlink():
            if Path(rel) not in folders:
                return f"{rel}/"
            continue
        entry = listed.get(rel)
        if entry is None or path.is_symlink() or not path.is_file():
            return rel
        try:
            same = (path.stat().st_size == entry["size"] and _sha256(path) == entry["sha256"])
        except (OSError, KeyError, TypeError):
            same = False
        if not same:
            return f"{rel} (changed since pedloc wrote it)"
    return None


def _nearest_existing(path: Path) -> Path:
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def _check_writable(out: Path, option: str) -> None:
    """Refuse early when the folder could not be created (read-only, a file in the way)."""
    parent = out.absolute().parent
    base = _nearest_existing(parent)
    if not base.is_dir():
        raise ConfigError(f"{option} {out}: cannot write there: {base} is not a folder")
    try:
        with _deferred():
            _sibling(base, out.name, "probe").rmdir()
    except OSError as exc:
        raise ConfigError(f"{option} {out}: cannot write in {base}: "
                          f"{exc.strerror or exc}") from None


def check_output_folder(out_dir: str | Path, *, protect: Sequence[str | Path] = (),
                        option: str = "--out", replace_dataset: bool = False) -> Path:
    """Check that `out_dir` may be written: created, or replaced as pedloc's own output.

    `out_dir` may be missing (it is created, and its parents), an empty folder, or a
    folder holding nothing but what its manifest lists, unchanged (files listed but
    gone are fine). It may not be, hold or lie inside a `protect`ed path (the dataset),
    be the working folder or one of its ancestors, or be a symbolic link or a file; a
    folder pedloc wrote before it kept manifests is refused too (pedloc cannot tell it
    from the user's own). Nothing is changed.

    Parameters
    ----------
    out_dir : path
    protect : sequence of paths
        Folders the output must neither replace nor be written into.
    option : str
        The option named in messages.
    replace_dataset : bool
        Whether a dataset pedloc wrote (``pedloc simulate``: its ``dataset.toml`` at the
        top) may be replaced; only ``simulate --overwrite`` may, so that a slip of
        ``evaluate --out`` or ``replay --out`` cannot delete a dataset.

    Returns
    -------
    Path
        `out_dir` as a Path.

    Raises
    ------
    ConfigError
        One line naming the folder and the reason (the first file in the way).
    """
    out = Path(out_dir)
    where = f"{option} {out}"
    target = out.resolve()
    cwd = Path.cwd().resolve()
    if target == cwd or target in cwd.parents:
        raise ConfigError(f"{where}: is the working folder or holds it; name a new folder "
                          f"for the output")
    for kept_path in protect:
        kept = Path(kept_path).resolve()
        if target == kept or target in kept.parents:
            raise ConfigError(f"{where}: would replace {kept}, which it contains")
        if kept in target.parents:
            raise ConfigError(f"{where}: lies inside {kept}; write the output elsewhere")
    if out.is_symlink():
        raise ConfigError(f"{where}: is a symbolic link; name the folder itself")
    if out.exists():
        if not out.is_dir():
            raise ConfigError(f"{where}: exists and is not a folder; refusing to replace it")
        entries = _entries(out)
        if entries:
            if not (out / MANIFEST_NAME).is_file():
                files = [rel for rel, path in entries if not path.is_dir()] or [
                    f"{entries[0][0]}/"]
                legacy = [m for m in _LEGACY_MARKERS if (out / m).is_file()]
                if legacy:
                    raise ConfigError(
                        f"{where}: holds {legacy[0]} but no {MANIFEST_NAME} (an output of an "
                        f"older pedloc, or not pedloc's; first file: {files[0]}); refusing to "
                        f"replace it: move or delete it yourself, or choose another {option}")
                raise ConfigError(f"{where}: is not empty and is not a pedloc output "
                                  f"(first: {files[0]}); refusing to replace it")
            foreign = _first_foreign(out, option)
            if foreign is not None:
                raise ConfigError(f"{where}: holds {foreign}, which pedloc did not write; "
                                  f"refusing to replace it")
            if not replace_dataset and (out / "dataset.toml").is_file():
                raise ConfigError(f"{where}: is a dataset (pedloc simulate wrote it); refusing "
                                  f"to replace it: choose another {option}")
    _check_writable(out, option)
    return out


@contextmanager
def atomic_folder(out_dir: str | Path, *, protect: Sequence[str | Path] = (),
                  option: str = "--out", replace_dataset: bool = False) -> Iterator[Path]:
    """Write a folder atomically: yield a temporary sibling that replaces `out_dir` on exit.

    `out_dir` is checked first (:func:`check_output_folder`: it must be missing, empty
    or pedloc's own output, a dataset only with `replace_dataset`) and again just before
    the swap. Everything is written into
    a hidden sibling; when the ``with`` block ends normally a manifest of its files is
    added and it is renamed into place (an existing `out_dir` is swapped out only then,
    and restored if the swap fails). On any exception, ``KeyboardInterrupt`` and
    :class:`Terminated` included, or when a signal was received meanwhile, the sibling
    is removed and an existing `out_dir` is left as it was.

    Yields
    ------
    Path
        The temporary folder to write into.

    Raises
    ------
    ConfigError
        If `out_dir` may not be written or replaced.
    """
    out = check_output_folder(out_dir, protect=protect, option=option,
                              replace_dataset=replace_dataset)
    parent = out.absolute().parent
    _state["defer"] += 1  # no signal between creating the sibling and owning it
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = _sibling(parent, out.name, "tmp")
    finally:
        _state["defer"] -= 1
    try:
        check_interrupted()
        yield tmp
        check_interrupted()
        write_manifest(tmp)
        check_output_folder(out, protect=protect, option=option,
                            replace_dataset=replace_dataset)
        _state["defer"] += 1  # the swap and the clean-up run to the end
        try:
            _swap(tmp, out, parent)
        finally:
            _state["defer"] -= 1
    except BaseException:
        _state["defer"] += 1
        try:
            shutil.rmtree(tmp, ignore_errors=True)
        finally:
            _state["defer"] -= 1
        raise
    check_interrupted()


def _swap(tmp: Path, out: Path, parent: Path) -> None:
    """Rename `tmp` to `out`; an existing `out` is moved aside first and restored on failure."""
    if not (out.exists() or out.is_symlink()):
        os.replace(tmp, out)
        return
    old = _sibling(parent, out.name, "old")
    try:
        os.replace(out, old / out.name)
    except BaseException:
        old.rmdir()
        raise
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old / out.name, out)
        old.rmdir()
        raise
    shutil.rmtree(old, ignore_errors=True)
