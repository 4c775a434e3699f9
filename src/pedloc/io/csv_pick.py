"""Picks recorded as CSV (SPEC.md): pose form and joint form.

A pick CSV can be long (hours at 1 kHz), so it is never held whole: pyarrow parses the
columns the form needs, a block of the file at a time, and each block goes straight into
the pick's arrays. A file pyarrow refuses, or whose values fail a check, is read again
with Python's csv module, line by line, so that the error names its file line and field
(and so that what pedloc always accepted, such as lines of blank fields, still reads).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..config import Config
from ..errors import ConfigError, DataError
from ..frames import QuaternionError, normalize_quaternions, quat_to_matrix
from ..pick import Pick, make_pick, stream_info

if TYPE_CHECKING:
    from ..kinematics import URModel

__all__ = ["JOINT_COLUMNS", "POSE_COLUMNS", "not_text_error", "read_csv_pick"]

WRENCH_COLUMNS = ("t", "fx", "fy", "fz", "tx", "ty", "tz")
POSE_COLUMNS = (*WRENCH_COLUMNS, "px", "py", "pz", "qx", "qy", "qz", "qw")
JOINT_COLUMNS = (*WRENCH_COLUMNS, "q1", "q2", "q3", "q4", "q5", "q6")

#: Bytes of the file checked at a time for NUL bytes and UTF-8.
_SCAN_BYTES = 16 << 20
#: Bytes pyarrow parses at a time (a line must fit in one).
_ARROW_BLOCK_BYTES = 4 << 20
#: Rows the line-by-line reader gathers before turning them into arrays.
_CSV_BLOCK_ROWS = 65536


#: The note on a pick CSV whose last line has no line end: a writer ends every line, so
#: the file was likely cut while written, and a number in its last field may be cut short
#: yet still parse (0.4994 read as 0.49); its other fields are checked as every line's.
UNENDED_NOTE = ("last row has no line end (the file may have been cut while written): a "
                "number in its last field may be cut short")


def _unreadable(path: Path, exc: OSError) -> DataError:
    """The one-line ``unreadable`` error for a CSV file that cannot be opened."""
    if isinstance(exc, FileNotFoundError):
        return DataError(f"{path}: no such file", status="unreadable")
    if isinstance(exc, IsADirectoryError):
        return DataError(f"{path}: is a directory, expected a CSV file", status="unreadable")
    return DataError(f"{path}: cannot be read ({exc.strerror})", status="unreadable")


def not_text_error(path: Path, head: bytes) -> DataError:
    """The ``unreadable`` error for a CSV file holding NUL bytes, whose first bytes are
    `head`: UTF-16 text (as Windows PowerShell writes it) said so, anything else binary."""
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        return DataError(f"{path}: UTF-16 text, expected a UTF-8 CSV file (save it as UTF-8)",
                         status="unreadable")
    return DataError(f"{path}: binary data, expected a CSV text file", status="unreadable")


def _check_text(path: Path) -> bool:
    """Refuse what is not a readable UTF-8 text file, in blocks (the file is never held whole);
    returns whether its last byte ends a line (a file cut while written ends mid-line).

    Raises
    ------
    DataError
        ``unreadable``: missing, a directory, unreadable, binary (a NUL byte anywhere wins over
        bad UTF-8, as when the file was checked whole), or not UTF-8.
    """
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise _unreadable(path, exc) from None
    bad_byte: int | None = None
    carry = b""  # a UTF-8 sequence cut by the block's end
    offset = 0  # of the block's first byte in the file
    last = b"\n"
    with stream:
        while True:
            try:
                block = stream.read(_SCAN_BYTES)
            except OSError as exc:
                raise DataError(f"{path}: cannot be read ({exc.strerror})", status="unreadable") from None
            if not block:
                break
            if b"\x00" in block:
                raise not_text_error(path, block[:2] if offset == 0 else b"")
            last = block[-1:]
            if bad_byte is None and not (block.isascii() and not carry):
                text = carry + block
                try:
                    text.decode("utf-8")
                    carry = b""
                except UnicodeDecodeError as exc:
                    if exc.reason == "unexpected end of data" and exc.end == len(text):
                        carry = text[exc.start:]
                    else:
                        bad_byte = offset - len(carry) + exc.start
                        carry = b""
            offset += len(block)
    if bad_byte is None and carry:
        bad_byte = offset - len(carry)
    if bad_byte is not None:
        raise DataError(f"{path}: byte {bad_byte}: not UTF-8 text, expected a CSV file",
                        status="unreadable")
    return last in (b"\n", b"\r")


def _read_header(path: Path) -> tuple[list[str], int]:
    """The header (the first line that is not blank) and the byte where the data begin.

    Returns
    -------
    names, byte_offset
        ``byte_offset`` is -1 when only the csv module can read on (lines that end in a
        lone CR).
    """
    with path.open("rb") as stream:
        for line, raw in enumerate(stream, start=1):
            text = raw.decode("utf-8-sig" if line == 1 else "utf-8")
            try:
                row = next(csv.reader(io.StringIO(text, newline="")), [])
            except csv.Error as exc:
                raise DataError(f"{path}: not a valid CSV file ({exc})", status="unreadable") from None
            if row and any(c.strip() for c in row):
                lone_cr = b"\r" in raw.rstrip(b"\r\n")
                return [h.strip() for h in row], -1 if lone_cr else stream.tell()
    raise DataError(f"{path}: empty file", status="unreadable")


class _Retry(Exception):
    """The fast reader met a problem it cannot name the file line of."""


#: A block of rows: the needed columns' values, shape (m, k); their file lines (``None``
#: when not known); an estimate of the rows in the whole file (0 when there is none).
Block = tuple[np.ndarray, np.ndarray | None, int]


def _arrow_blocks(path: Path, byte_offset: int, width: int, cols: list[int]) -> Iterator[Block]:
    """The `cols` of the data as float64 blocks, parsed by pyarrow from `byte_offset` on.

    Raises :class:`_Retry` for anything pyarrow refuses (a field count, a cell that is not a
    number, a line of blanks); blank lines are skipped, so no file line is known.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    names = [f"c{i}" for i in range(width)]
    wanted = [names[c] for c in cols]
    read = pacsv.ReadOptions(column_names=names, block_size=_ARROW_BLOCK_BYTES, use_threads=False)
    convert = pacsv.ConvertOptions(
        column_types={n: pa.float64() for n in wanted}, include_columns=wanted,
        null_values=[], strings_can_be_null=False, quoted_strings_can_be_null=False)
    data_bytes = path.stat().st_size - byte_offset
    try:
        with pa.OSFile(str(path)) as source:
            source.seek(byte_offset)
            for batch in pacsv.open_csv(source, read_options=read, convert_options=convert):
                m = batch.num_rows
                # a block is close to block_size bytes: guess the rows high, as a buffer's
                # untouched tail costs no memory
                rows = m if data_bytes <= _ARROW_BLOCK_BYTES else int(1.2 * m * data_bytes
                                                                       / _ARROW_BLOCK_BYTES)
                yield (np.column_stack([batch.column(i).to_numpy() for i in range(len(wanted))]),
                       None, rows)
    except (pa.ArrowInvalid, OSError):
        raise _Retry from None


def _csv_blocks(path: Path, width: int, cols: list[int], names: tuple[str, ...]) -> Iterator[Block]:
    """The `cols` of the data as float64 blocks with their file lines, by Python's csv module.

    Lines of blanks are skipped. The first line with the wrong field count, else the first
    cell that is not a number, else the first that is not finite, is raised once the whole
    file has been read (so the error named is the one a whole-file check names); no block
    is yielded from that line on.
    """
    wrong_width: tuple[int, int] | None = None
    not_number: tuple[int, str, str] | None = None
    not_finite: tuple[int, str, str] | None = None
    values: list[list[float]] = []
    lines: list[int] = []
    with path.open("r", encoding="utf-8-sig", newline="") as stream:
        reader = csv.reader(stream)
        header_seen = False
        try:
            for row in reader:
                if not row or not any(c.strip() for c in row):
                    continue
                if not header_seen:
                    header_seen = True
                    continue
                if len(row) != width:
                    if wrong_width is None:
                        wrong_width = (reader.line_num, len(row))
                    continue
                if wrong_width or not_number:
                    continue
                try:
                    vals = [float(row[c]) for c in cols]
                except ValueError:
                    name, cell = next((n, row[c]) for n, c in zip(names, cols, strict=True)
                                      if not _is_float(row[c]))
                    not_number = (reader.line_num, name, cell)
                    continue
                if not_finite:
                    continue
                if not all(map(math.isfinite, vals)):
                    name, cell = next((n, row[c]) for n, c, v in zip(names, cols, vals, strict=True)
                                      if not math.isfinite(v))
                    not_finite = (reader.line_num, name, cell.strip())
                    continue
                values.append(vals)
                lines.append(reader.line_num)
                if len(values) == _CSV_BLOCK_ROWS:
                    yield np.array(values, dtype=float), np.array(lines), 0
                    values, lines = [], []
        except csv.Error as exc:
            raise DataError(f"{path}: not a valid CSV file ({exc})", status="unreadable") from None
    if values:
        yield np.array(values, dtype=float), np.array(lines), 0
    if wrong_width:
        raise DataError(f"{path}: row {wrong_width[0]}: {wrong_width[1]} fields, expected {width} "
                        f"(truncated or malformed line)", status="unreadable")
    if not_number:
        line, name, cell = not_number
        raise DataError(f"{path}: row {line}: column {name}: expected a number, found {cell!r}",
                        status="unreadable")
    if not_finite:
        line, name, cell = not_finite
        raise DataError(f"{path}: row {line}: column {name}: not finite ({cell})", status="unreadable")


def _is_float(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


class _Arrays:
    """The pick's arrays, filled block by block into buffers sized from an estimate of the
    rows (grown by half when short), so that no block list is joined at the end."""

    SHAPES: ClassVar[dict[str, tuple[int, ...]]] = {"t": (), "force": (3,), "torque": (3,), "pos": (3,),
                                          "rot": (3, 3)}

    def __init__(self) -> None:
        self.buffers: dict[str, np.ndarray] = {}
        self.n = 0

    def add(self, rows_hint: int, **blocks: np.ndarray) -> None:
        m = blocks["t"].shape[0]
        capacity = self.buffers["t"].shape[0] if self.buffers else 0
        if self.n + m > capacity:
            size = max(self.n + m, rows_hint, int(1.5 * capacity))
            for key, shape in self.SHAPES.items():
                grown = np.empty((size, *shape))
                if key in self.buffers:
                    grown[: self.n] = self.buffers[key][: self.n]
                self.buffers[key] = grown  # the old buffer is freed before the next one is made
        for key, block in blocks.items():
            self.buffers[key][self.n : self.n + m] = block
        self.n += m

    def pop(self, key: str) -> np.ndarray:
        return self.buffers.pop(key)[: self.n]


def _robot_model(path: Path, config: Config) -> URModel:
    """The arm a joint-form pick needs, or a one-line error naming ``dataset.toml`` and `path`."""
    from ..kinematics import get_robot_model

    config.require_robot(f"{path} (a joint-form pick)")
    try:
        return get_robot_model(config.robot.model)
    except ConfigError as exc:
        where = config.path if config.path is not None else "dataset.toml"
        raise ConfigError(f"{where}: [robot] model: {exc} ({path} is a joint-form pick)") from None


def _assemble(path: Path, blocks: Iterator[Block], model: URModel | None,
              config: Config) -> _Arrays:
    """The pick's arrays from the blocks, each block turned into them as it comes; `model`
    is the arm of a joint-form pick (None: pose form).

    A bad quaternion or joint angle, else the first stamp that does not increase, is
    raised once every block has been seen (as a whole-file check would); from the block
    that holds it on, no arrays are kept.
    """
    out = _Arrays()
    bad_quat: tuple[int, str] | None = None
    bad_joint: tuple[int, int, float] | None = None
    bad_time: tuple[int, float, float] | None = None
    last_t: float | None = None
    for values, lines, rows_hint in blocks:
        if lines is None and not np.isfinite(values).all():
            raise _Retry
        t = values[:, 0]
        prev = np.concatenate(([-np.inf if last_t is None else last_t], t[:-1]))
        later = np.flatnonzero(t <= prev)
        if later.size and bad_time is None:
            if lines is None:
                raise _Retry
            i = int(later[0])
            bad_time = (int(lines[i]), float(t[i]), float(prev[i]))
        last_t = float(t[-1])
        if model is None:
            try:
                quats = normalize_quaternions(values[:, 10:14])
            except QuaternionError as exc:
                if lines is None:
                    raise _Retry from None
                bad_quat = bad_quat or (int(lines[exc.index]), exc.reason)
            if bad_quat or bad_time:
                continue
            rot = quat_to_matrix(quats)
            pos = values[:, 7:10]
        else:
            from ..kinematics import joint_out_of_range, sensor_pose_from_joints

            if bad_joint is None and (where := joint_out_of_range(values[:, 7:13])) is not None:
                if lines is None:
                    raise _Retry
                bad_joint = (int(lines[where[0]]), where[1], float(values[where[0], 7 + where[1]]))
            if bad_time or bad_joint:
                continue
            rot, pos = sensor_pose_from_joints(model, values[:, 7:13], config.robot.flange_to_sensor)
        out.add(rows_hint, t=t, force=values[:, 1:4], torque=values[:, 4:7], pos=pos, rot=rot)
    if bad_quat:
        raise DataError(f"{path}: row {bad_quat[0]}: columns qx,qy,qz,qw: {bad_quat[1]}",
                        status="unreadable")
    if bad_joint:
        line, joint, angle = bad_joint
        raise DataError(f"{path}: row {line}: column q{joint + 1}: expected an angle within "
                        f"±2π rad (joint angles are radians), found {angle:g}", status="unreadable")
    if bad_time:
        line, t_now, t_prev = bad_time
        raise DataError(f"{path}: row {line}: t = {t_now:.9g} s does not increase "
                        f"(previous {t_prev:.9g} s)", status="unreadable")
    if not out.n:
        raise DataError(f"{path}: no data rows after the header", status="unreadable")
    return out


def read_csv_pick(path: str | Path, config: Config) -> Pick:
    """Read a pick CSV in pose form or joint form (chosen by its header).

    Pose form: ``t,fx,fy,fz,tx,ty,tz,px,py,pz,qx,qy,qz,qw`` ({S} in {W}).
    Joint form: ``t,fx,fy,fz,tx,ty,tz,q1,...,q6`` (UR joint order, rad), turned into the pose
    of {S} by forward kinematics of ``config.robot.model`` and ``flange_to_sensor``.

    The header is the first line that is not blank; its names are stripped and must not
    repeat; further columns are allowed and only their field count is checked. Blank lines
    (and lines of blank fields) are skipped; stamps must increase strictly. The data are
    parsed by pyarrow, column-wise, one block of the file at a time, each block turned at
    once into the pick's arrays (the file's text is never held whole); a file it refuses, or
    whose values fail a check, is read again line by line with Python's csv module to name
    the problem's line.

    Raises
    ------
    DataError
        One line with the file, the row (its file line: the header and blank lines count)
        and the column. A last line cut short is an error like any line with too few fields;
        one cut within its last field still parses, and is kept with a note
        (:data:`UNENDED_NOTE` in ``Pick.notes``) when the file does not end its last line.
    """
    path = Path(path)
    ends_line = _check_text(path)
    header, byte_offset = _read_header(path)
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if name and name in seen:
            raise DataError(f"{path}: duplicate column {name} (columns {seen[name] + 1} and {i + 1} "
                            f"of the header)", status="unreadable")
        seen[name] = i
    names: tuple[str, ...]
    if "qw" in seen or "px" in seen:
        names, pose_form = POSE_COLUMNS, True
    elif "q1" in seen:
        names, pose_form = JOINT_COLUMNS, False
    else:
        raise DataError(
            f"{path}: missing columns: neither pose form (px,py,pz,qx,qy,qz,qw) nor joint form "
            f"(q1..q6) (found: {', '.join(header)})",
            status="missing_stream",
        )
    missing = [n for n in names if n not in seen]
    if missing:
        raise DataError(
            f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(found: {', '.join(header)})",
            status="missing_stream",
        )
    model: URModel | None = None
    if not pose_form:
        model = _robot_model(path, config)
    cols = [seen[n] for n in names]
    width = len(header)
    data = None
    if byte_offset >= 0:
        # on _Retry, read again after this block, once the first attempt's arrays are freed
        with contextlib.suppress(_Retry):
            data = _assemble(path, _arrow_blocks(path, byte_offset, width, cols), model, config)
    if data is None:
        data = _assemble(path, _csv_blocks(path, width, cols, names), model, config)
    stamps = data.pop("t")
    pose_kind = "pose" if pose_form else "joints"
    streams = (stream_info("wrench", "csv", stamps), stream_info(pose_kind, "csv", stamps))
    return make_pick(
        stamps,
        data.pop("force"),
        data.pop("torque"),
        data.pop("rot"),
        data.pop("pos"),
        source=str(path),
        force_sign=config.signal.force_sign,
        row_label="row",
        row_offset=2,
        streams=streams,
        notes=() if ends_line else (UNENDED_NOTE,),
    )
