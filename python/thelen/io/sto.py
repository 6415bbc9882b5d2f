"""Read and write OpenSim Storage files (``.sto``, ``.mot``).

Reading (:func:`read_sto`) accepts

* **version 1** (``Storage``; CMC, Forward, Analyze, IK in OpenSim 2.x-4.x):
  a name line, ``key=value`` lines (``version=1``, ``nRows``, ``nColumns``
  (time counts as a column), ``inDegrees=yes|no``, and any others such as
  ``OpenSimVersion=`` or ``comment=``), optional free-text lines, then
  ``endheader``;
* **version 3** (``STOFileAdapter``, TimeSeriesTable): optional free text and
  ``key=value`` metadata, ``DataType=double``, ``version=3``,
  ``OpenSimVersion=...``, ``endheader``; nRows/nColumns are optional;
* a header without a ``version`` line (Storage "version 0").

After ``endheader`` comes one line of column labels, split on **tabs only**
(trailing tabs and spaces are tolerated), whose first label is ``time``, then
the data rows, whose values are split on any whitespace. Windows line endings
are accepted. Numbers are ASCII decimal only (``1_000``, digits of other
scripts and decimals beyond the float64 range such as ``1e999`` are not
numbers; ``nan``, ``inf`` are). Checked, each as a FileFormatError naming the file and the line
number: a missing ``endheader`` or label line, empty or duplicate labels, a
first label other than ``time``, a row with too few or too many values, a
value that is not a number, a non-finite time, a time that does not
**strictly** increase (none of the shared OpenSim results repeats a time, so
repeated times are treated as an error), and ``nRows`` / ``nColumns`` that
disagree with the data. Data values may be ``nan``; times may not.

Writing (:func:`write_sto`) produces Storage version 1 with full-precision
values (``%.17g``, so that they read back bit for bit), atomically.
"""

from __future__ import annotations

import difflib
import os
import re
import secrets
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError
from .._numeric import real_array
from ._numbers import decimal, is_decimal_text, overflow_ok, shown, why_not

__all__ = ["StoTable", "read_sto", "write_sto"]

# Header keys that describe the layout, recomputed on writing (compared lower-case).
_ROWS_KEYS = ("nrows", "nr", "datarows")
_COLS_KEYS = ("ncolumns", "nc", "datacolumns")
_LAYOUT_KEYS = frozenset(("version", "indegrees", "datatype", "opensimversion") + _ROWS_KEYS + _COLS_KEYS)


def _meta_get(metadata: Mapping[str, str], keys: tuple[str, ...]) -> tuple[str, str] | None:
    """The first (key, value) of metadata whose lower-cased key is in keys."""
    for k, v in metadata.items():
        if k.lower() in keys:
            return k, v
    return None


class StoTable:
    """A table of time series: ``time`` (T,) and ``data`` (T, M) with M ``labels``.

    Attributes: ``name`` (the table name: first header line), ``metadata``
    (the header's ``key=value`` lines, as str), ``description`` (free-text
    header lines), ``labels`` (column labels, without ``time``), ``time``,
    ``data``, ``in_degrees`` (``inDegrees=yes``), ``version`` (the header's
    ``version``, 0 when absent), ``path`` (the file read, or None).
    """

    def __init__(
        self,
        time: Any,
        data: Any,
        labels: list[str],
        *,
        name: str = "",
        metadata: Mapping[str, str] | None = None,
        in_degrees: bool = False,
        version: int = 1,
        path: str | os.PathLike | None = None,
        description: str = "",
    ) -> None:
        t = real_array("StoTable: time", time, "a 1-D array of real times (s)")
        d = real_array("StoTable: data", data, "a (len(time), len(labels)) array of real values")
        labels = [str(x) for x in labels]
        if t.ndim != 1:
            raise ValueError(f"StoTable: time must be 1-D, got shape {t.shape}")
        if d.ndim != 2 or d.shape != (t.size, len(labels)):
            raise ValueError(
                f"StoTable: data must have shape (len(time), len(labels)) = {(t.size, len(labels))}, got {d.shape}"
            )
        self.time = t
        self.data = d
        self.labels = labels
        self.name = name
        self.metadata = dict(metadata or {})
        self.in_degrees = bool(in_degrees)
        self.version = int(version)
        self.path = None if path is None else Path(path)
        self.description = description

    @classmethod
    def from_columns(cls, time: Any, columns: Mapping[str, Any], **kwargs: Any) -> "StoTable":
        """A table from a time array and a dict label -> values (one per time)."""
        t = real_array("StoTable: time", time, "a 1-D array of real times (s)")
        labels = list(columns)
        cols = []
        for label in labels:
            c = real_array(f"StoTable: column {label!r}", columns[label], "real values, one per time")
            if c.shape != t.shape:
                raise ValueError(f"StoTable: column {label!r} has shape {c.shape}, time has shape {t.shape}")
            cols.append(c)
        data = np.empty((t.size, len(cols)))
        # filled in blocks of rows, not in one numpy call: a large table stays interruptible (Ctrl-C)
        for start in range(0, t.size, _ROW_BLOCK):
            for j, c in enumerate(cols):
                data[start : start + _ROW_BLOCK, j] = c[start : start + _ROW_BLOCK]
        return cls(t, data, labels, **kwargs)

    # -- access ---------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns), time not counted."""
        return self.data.shape  # type: ignore[return-value]

    def __len__(self) -> int:
        return self.time.size

    def __contains__(self, label: object) -> bool:
        return label in self.labels

    def _where(self) -> str:
        return str(self.path) if self.path is not None else f"table {self.name!r}"

    def column(self, label: str) -> np.ndarray:
        """The values of one column (``time`` gives the time). FileFormatError if absent."""
        if label == "time":
            return self.time
        try:
            j = self.labels.index(label)
        except ValueError:
            close = difflib.get_close_matches(label, self.labels, n=3, cutoff=0.6)
            hint = f"; close labels: {', '.join(repr(c) for c in close)}" if close else ""
            raise FileFormatError(f"{self._where()}: no column {label!r}{hint}") from None
        return self.data[:, j]

    def muscle_label(self, muscle: str, quantity: str | None = None) -> str:
        """The label of a muscle's column, in any of OpenSim's conventions.

        With a quantity (``"activation"``, ``"fiber_length"``...), tries
        ``muscle.quantity`` (3.x and older states), ``/forceset/muscle/quantity``
        (4.x states) and ``muscle|quantity`` / ``/forceset/muscle|quantity``
        (TimeSeriesTable outputs). Without a quantity, and also for
        ``"excitation"`` and ``"control"``, a bare ``muscle`` or
        ``/forceset/muscle`` column (MuscleAnalysis, controls, Actuation files) is
        accepted. The first match in that order wins. FileFormatError names the
        file and the labels tried.
        """
        tried: list[str] = []
        if quantity is not None:
            tried += [
                f"{muscle}.{quantity}",
                f"/forceset/{muscle}/{quantity}",
                f"{muscle}|{quantity}",
                f"/forceset/{muscle}|{quantity}",
            ]
        if quantity is None or quantity in ("excitation", "control"):
            tried += [muscle, f"/forceset/{muscle}"]
        for label in tried:
            if label in self.labels:
                return label
        what = f"muscle {muscle!r}" + (f" quantity {quantity!r}" if quantity else "")
        mine = [x for x in self.labels if muscle in x]
        hint = f"; its columns: {', '.join(mine)}" if mine else ""
        raise FileFormatError(
            f"{self._where()}: no column for {what} (tried {', '.join(repr(x) for x in tried)}){hint}"
        )

    def muscle_column(self, muscle: str, quantity: str | None = None) -> np.ndarray:
        """The values of a muscle's column: see :meth:`muscle_label`."""
        return self.data[:, self.labels.index(self.muscle_label(muscle, quantity))]

    def to_pandas(self):
        """A pandas DataFrame: time index (``time``), a column per label (needs pandas)."""
        from .frames import frame_from_table

        return frame_from_table(self)

    def __repr__(self) -> str:
        span = f"t=[{float(self.time[0])!r} .. {float(self.time[-1])!r}]" if self.time.size else "no rows"
        shown = ", ".join(self.labels[:5]) + (", ..." if len(self.labels) > 5 else "")
        where = f", path={str(self.path)!r}" if self.path is not None else ""
        return (
            f"StoTable(name={self.name!r}, version={self.version}, {self.time.size} rows x "
            f"{len(self.labels)} columns [{shown}], {span}, in_degrees={self.in_degrees}{where})"
        )


# -- reading -------------------------------------------------------------------------
#: A file larger than this must show its 'endheader' line, and no NUL byte, in its first MAX_HEADER bytes
#: (checked before the rest is read: a 1 GiB sparse file is refused at once).
MAX_HEADER = 1 << 20
#: Files are read in pieces of this many bytes (Ctrl-C is honoured between them).
_PIECE = 1 << 24


def _read_bytes(p: Path) -> bytes:
    """The file's bytes, read in pieces (interruptible); a large file without a header near its start is refused first."""
    with open(p, "rb") as f:
        head = f.read(MAX_HEADER)
        if len(head) == MAX_HEADER:
            if b"\0" in head:
                raise FileFormatError(f"{p}: a binary file (NUL bytes in its first {MAX_HEADER} bytes), not an OpenSim Storage file")
            if b"endheader" not in head:
                raise FileFormatError(f"{p}: no 'endheader' line in its first {MAX_HEADER} bytes (not an OpenSim Storage file)")
        pieces = [head]
        while len(pieces[-1]) == (MAX_HEADER if len(pieces) == 1 else _PIECE):
            pieces.append(f.read(_PIECE))
    return b"".join(pieces)


def _read_text(p: Path) -> str:
    try:
        raw = _read_bytes(p)
    except FileNotFoundError as exc:
        raise FileFormatError(f"{p}: no such file") from exc
    except IsADirectoryError as exc:
        raise FileFormatError(f"{p}: is a directory, not a .sto file") from exc
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read the file ({exc.strerror or exc})") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # old files may carry a degree sign in a comment
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _parse_yes_no(value: str, where: str) -> bool:
    low = value.strip().lower()
    if low in ("yes", "true"):
        return True
    if low in ("no", "false"):
        return False
    raise FileFormatError(f"{where}: inDegrees={value!r}, expected yes or no")


def read_sto(path: str | os.PathLike, *, as_pandas: bool = False) -> Any:
    """Read an OpenSim Storage file (``.sto`` / ``.mot``, version 1 or 3): see the module docstring.

    ``as_pandas=True`` gives ``read_sto(path).to_pandas()``: a DataFrame with a
    ``time`` index (the header's metadata in its ``attrs``)."""
    if as_pandas:
        table = read_sto(path)
        df = table.to_pandas()
        df.attrs.update({"name": table.name, **table.metadata})
        return df
    p = Path(path)
    lines = _read_text(p).split("\n")

    end = next((i for i, line in enumerate(lines) if line.strip() == "endheader"), None)
    if end is None:
        raise FileFormatError(f"{p}: no 'endheader' line (not an OpenSim Storage file, or a truncated header)")

    # header
    name = ""
    metadata: dict[str, str] = {}
    meta_line: dict[str, int] = {}
    text_lines: list[str] = []
    for i, raw in enumerate(lines[:end]):
        line = raw.strip()
        if "=" in line:
            key, value = line.split("=", 1)
            metadata[key.strip()] = value.strip()
            meta_line[key.strip()] = i + 1
        elif i == 0:
            name = line
        else:
            text_lines.append(line)
    description = "\n".join(text_lines).strip("\n")

    version = 0
    if (kv := _meta_get(metadata, ("version",))) is not None:
        if not (kv[1].isascii() and kv[1].isdigit() and len(kv[1]) <= 9):
            raise FileFormatError(f"{p}: line {meta_line[kv[0]]}: version={shown(kv[1])} is not an integer (ASCII digits)")
        version = int(kv[1])
        if version not in (0, 1, 3):
            raise FileFormatError(f"{p}: line {meta_line[kv[0]]}: unsupported Storage version={version}")
    if (kv := _meta_get(metadata, ("datatype",))) is not None and kv[1].lower() != "double":
        raise FileFormatError(f"{p}: line {meta_line[kv[0]]}: DataType={kv[1]} is not supported (only double)")
    in_degrees = False
    if (kv := _meta_get(metadata, ("indegrees",))) is not None:
        in_degrees = _parse_yes_no(kv[1], f"{p}: line {meta_line[kv[0]]}")

    # labels
    lab_no = end + 2  # 1-based line number of the label line
    if end + 1 >= len(lines) or not lines[end + 1].strip():
        raise FileFormatError(f"{p}: line {lab_no}: expected the column labels after 'endheader'")
    labels = [x.strip() for x in lines[end + 1].rstrip("\t ").split("\t")]
    if len(labels) == 1 and len(labels[0].split()) > 1:
        raise FileFormatError(f"{p}: line {lab_no}: the column labels are not tab-separated")
    if labels[0].lower() != "time":
        raise FileFormatError(f"{p}: line {lab_no}: the first column is {labels[0]!r}, expected 'time'")
    seen: set[str] = set()
    for j, label in enumerate(labels):
        if not label:
            raise FileFormatError(f"{p}: line {lab_no}: column {j + 1} has an empty label")
        if label in seen:
            raise FileFormatError(f"{p}: line {lab_no}: duplicate column label {label!r}")
        seen.add(label)
    ncol = len(labels)

    # rows
    rows: list[list[float]] = []
    row_lines: list[int] = []
    for i in range(end + 2, len(lines)):
        line = lines[i]
        fields = line.split()
        if not fields:
            continue
        if len(fields) != ncol:
            raise FileFormatError(f"{p}: line {i + 1}: {len(fields)} values, expected {ncol} (one per label)")
        try:
            if not is_decimal_text(line):
                raise ValueError
            rows.append([float(x) for x in fields])
        except ValueError:
            j_bad = next((j for j, x in enumerate(fields) if decimal(x) is None), None)
            if j_bad is None:  # the values are numbers, the separators are not ASCII whitespace
                c = next(c for c in line if not c.isascii())
                raise FileFormatError(
                    f"{p}: line {i + 1}: the character {c!r} (U+{ord(c):04X}) separates values; expected tabs or spaces"
                ) from None
            raise FileFormatError(
                f"{p}: line {i + 1}: value {shown(fields[j_bad])} in column {shown(labels[j_bad])} is not a number{why_not(fields[j_bad])}"
            ) from None
        row_lines.append(i + 1)

    table = np.array(rows, dtype=np.float64).reshape(len(rows), ncol)
    if np.isinf(table).any():  # an infinity is read only from 'inf' / 'infinity', never from 1e999
        for k, j in np.argwhere(np.isinf(table)):
            text = lines[row_lines[k] - 1].split()[j]
            if not overflow_ok(text):
                raise FileFormatError(
                    f"{p}: line {row_lines[k]}: value {shown(text)} in column {shown(labels[j])} is not a number{why_not(text)}"
                )
    time = table[:, 0].copy()
    bad = ~np.isfinite(time)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{p}: line {row_lines[k]}: time {float(time[k])!r} is not finite")
    with np.errstate(over="ignore"):  # +-1e308 times: an infinite step is still an increase
        steps = np.diff(time)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0))
        raise FileFormatError(
            f"{p}: line {row_lines[k + 1]}: time {float(time[k + 1])!r} does not increase "
            f"(previous row, line {row_lines[k]}, has time {float(time[k])!r}); times must be strictly increasing"
        )
    if (kv := _meta_get(metadata, _ROWS_KEYS)) is not None and kv[1].strip() != str(len(rows)):
        raise FileFormatError(f"{p}: line {meta_line[kv[0]]}: {kv[0]}={kv[1]} but the file has {len(rows)} data rows")
    if (kv := _meta_get(metadata, _COLS_KEYS)) is not None and kv[1].strip() != str(ncol):
        raise FileFormatError(
            f"{p}: line {meta_line[kv[0]]}: {kv[0]}={kv[1]} but the file has {ncol} columns (time included)"
        )
    return StoTable(
        time,
        table[:, 1:].copy(),
        labels[1:],
        name=name,
        metadata=metadata,
        in_degrees=in_degrees,
        version=version,
        path=p,
        description=description,
    )


# -- writing -------------------------------------------------------------------------
# Characters that read_sto cannot give back inside a header line or a label: line breaks
# (\n, \r, and \v \f \x1c-\x1e \x85 \u2028 \u2029, which str.splitlines breaks on), the other
# C0/C1 control characters, and lone surrogates (not UTF-8).
_UNWRITABLE = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029\ud800-\udfff]")


def header_text(text: str) -> str:
    """``text`` made writable as a header line: control characters and line breaks escaped
    (``\\n``, ``\\x01``, ``\\u2028``), surrounding whitespace stripped."""
    return _UNWRITABLE.sub(lambda m: m.group().encode("unicode_escape", "backslashreplace").decode("ascii"), text).strip()


def _check_header_text(text: Any, what: str, *, allow_tab: bool = False) -> str:
    """``text`` if read_sto gives it back exactly as one header line or label, else ValueError."""
    if not isinstance(text, str):
        raise TypeError(f"write_sto: {what} must be a str, got {type(text).__name__} {text!r}")
    for m in _UNWRITABLE.finditer(text):
        c = m.group()
        if allow_tab and c == "\t":
            continue
        kind = "a line break" if c in "\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029" else (
            "a lone surrogate (not UTF-8)" if "\ud800" <= c <= "\udfff" else "a control character")
        raise ValueError(
            f"write_sto: {what} {shown(text)} holds {kind} {c!r} (U+{ord(c):04X}) at position {m.start()}; "
            "header text and labels must be printable, one line each (read_sto could not read it back)"
        )
    if text != text.strip():
        raise ValueError(
            f"write_sto: {what} {shown(text)} has leading or trailing whitespace, which read_sto strips; strip it first"
        )
    return text


def write_sto(
    path: str | os.PathLike,
    table: StoTable | tuple[Any, Mapping[str, Any]],
    *,
    name: str | None = None,
    in_degrees: bool | None = None,
    metadata: Mapping[str, str] | None = None,
    description: str | None = None,
    progress: Any = None,
) -> Path:
    """Write a Storage version 1 file, atomically; returns the path.

    ``table`` is a :class:`StoTable`, a pair ``(time, {label: values})``, or a
    pandas DataFrame (time index, a column per label: see
    :mod:`thelen.io.frames`; duplicate columns or a non-increasing index are
    refused, naming the column or row). ``progress(rows_done, rows)`` is
    called as the rows are written.
    ``name`` (default: the table's name, else the file's stem, with control
    characters escaped and ``=`` replaced by ``-``),
    ``in_degrees`` (default: the table's, else False), extra ``metadata``
    ``key=value`` lines (default: the table's, less the layout keys, which are
    recomputed) and free-text ``description`` lines go in the header. The
    header is: name, ``version=1``, ``nRows``, ``nColumns`` (time counts),
    ``inDegrees``, the metadata, the description, ``endheader``; then the
    tab-separated labels (``time`` first) and rows of ``%.17g`` values.

    The file is written to a temporary file in the same directory and moved
    onto ``path`` with ``os.replace``: readers never see a partial file, and
    on any error the temporary file is removed and ``path`` is untouched.
    Bad input (labels with tabs, a time that does not strictly increase,
    non-finite values...) raises ValueError before anything is written, and so
    does header text or a label that :func:`read_sto` would not give back
    exactly: control characters and line breaks (``\\r``, ``\\x85``,
    ``\\u2028``... ; a tab is allowed inside metadata values and description
    lines), lone surrogates, leading or trailing whitespace, a description that
    starts or ends with an empty line. :func:`header_text` escapes such text.
    A failed write (a full disk...) raises the OSError with ``filename`` the
    target, so that its message names the file.
    """
    target = Path(path)
    if (type(table).__module__ or "").startswith(("pandas", "xarray")):
        from .frames import table_from_frame

        table = table_from_frame(table, "write_sto: table")
    if not isinstance(table, StoTable):
        try:
            time, columns = table
        except (TypeError, ValueError):
            raise TypeError("write_sto: table must be a StoTable, a pandas DataFrame or a pair (time, {label: values})") from None
        table = StoTable.from_columns(time, columns)
    name = table.name if name is None else name
    name = name or (header_text(target.stem).replace("=", "-") or "table")
    in_degrees = table.in_degrees if in_degrees is None else in_degrees
    # a read version-3 table keeps its OpenSimVersion and DataType (valid in a version-1 header too)
    kept = {k: str(v) for k, v in table.metadata.items() if k.lower() in ("opensimversion", "datatype")}
    if metadata is None:
        metadata = {k: v for k, v in table.metadata.items() if k.lower() not in _LAYOUT_KEYS}
    for k, v in kept.items():
        _check_header_text(v, f"the value of metadata {shown(k)}")
    description = table.description if description is None else description

    # validate everything before touching the disk: what is written reads back exactly
    _check_header_text(name, "name")
    if "=" in name or name in ("", "endheader"):
        raise ValueError(f"write_sto: invalid table name {shown(name)} (not empty, no '=', not 'endheader')")
    metadata = {_check_header_text(k, "a metadata key"): str(v) for k, v in metadata.items()}
    for k, v in metadata.items():
        if not k or "=" in k or k.lower() in _LAYOUT_KEYS:
            raise ValueError(f"write_sto: invalid metadata key {shown(k)} (not empty, no '=', not a layout key: "
                             "version, nRows, nColumns, inDegrees, DataType, OpenSimVersion)")
        _check_header_text(v, f"the value of metadata {shown(k)}", allow_tab=True)
    if not isinstance(description, str):
        raise TypeError(f"write_sto: description must be a str, got {type(description).__name__}")
    desc_lines = description.split("\n") if description else []
    for n, line in enumerate(desc_lines):
        if line:
            _check_header_text(line, f"description line {n + 1}", allow_tab=True)
        elif n in (0, len(desc_lines) - 1):
            raise ValueError("write_sto: the description starts or ends with an empty line, which read_sto drops")
        if "=" in line or line == "endheader":
            raise ValueError(f"write_sto: description line {shown(line)} would be read as a header entry ('=' or 'endheader')")
    for label in table.labels:
        _check_header_text(label, "invalid column label")
        if not label or label.lower() == "time":
            raise ValueError(f"write_sto: invalid column label {shown(label)} (not empty, not 'time')")
    if len(set(table.labels)) != len(table.labels):
        seen: set[str] = set()
        for dup in table.labels:  # the first label that repeats one before it
            if dup in seen:
                break
            seen.add(dup)
        raise ValueError(f"write_sto: duplicate column label {shown(dup)}")
    t = table.time
    if not np.isfinite(t).all():
        raise ValueError("write_sto: time values must be finite")
    with np.errstate(over="ignore"):
        steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise ValueError(f"write_sto: time must be strictly increasing, but time[{i + 1}]={float(t[i + 1])!r} <= {float(t[i])!r}")
    if not np.isfinite(table.data).all():
        i, j = (int(x) for x in np.argwhere(~np.isfinite(table.data))[0])
        raise ValueError(f"write_sto: non-finite value in column {shown(table.labels[j])} at time {float(t[i])!r} ({float(table.data[i, j])!r})")

    header = [
        name,
        "version=1",
        f"nRows={t.size}",
        f"nColumns={len(table.labels) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        *(f"{k}={v}" for k, v in kept.items()),
        *(f"{k}={v}" for k, v in metadata.items()),
        *desc_lines,
        "endheader",
        "\t".join(["time", *table.labels]),
    ]
    _atomic_write(target, header, [t, table.data], progress=progress)
    return target


def format_rows(rows: np.ndarray, sep: str = "\t") -> bytes:
    """The text of rows of values: each value as ``%.17g`` (the text of Python's
    ``"%.17g" % v``, byte for byte: 17 significant digits, reading back bit for bit),
    joined by ``sep``, each row ended by ``\n``; UTF-8 bytes. Formatted in the Rust core
    (``thelen._core.format_rows``), in parallel, not row by row in Python."""
    from .. import _core

    rows = np.ascontiguousarray(rows, dtype=np.float64)
    if rows.ndim != 2:
        raise ValueError(f"format_rows: expected a 2-D array of rows, got shape {rows.shape}")
    if rows.size == 0:
        return b""
    return _core.format_rows(rows.reshape(-1), rows.shape[1], sep)


def _naming(exc: OSError, target: Path) -> OSError:
    """The same kind of OSError, naming the file being written (a full disk says which file)."""
    if exc.errno is not None:
        out = OSError(exc.errno, exc.strerror or str(exc), str(target))  # ENOSPC, EACCES, ENOENT -> the same subclass
    else:
        out = type(exc)(f"{target}: {exc}")  # no errno: the message itself names the file
    return out


#: Rows a block of the table is built and formatted in: each step is short, so Ctrl-C is taken between them.
_ROW_BLOCK = 1 << 16


def _atomic_write(target: Path, header: list[str], columns: Sequence[np.ndarray], sep: str = "\t", progress: Any = None) -> None:
    """Write header lines and the rows of ``columns`` (1-D or 2-D arrays of one
    length, side by side) to a temporary file next to target, then os.replace it.
    The rows are stacked and formatted a block at a time (never the whole
    table in one numpy call: Ctrl-C is taken between blocks).

    Any OSError (a full disk, no permission, a missing folder) is raised as the
    same kind of OSError with ``filename`` the target, so that its message names
    the file; the temporary file is removed and the target is untouched.
    """
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    # os.open with 0o666 lets the umask decide the mode, as for an ordinary new file
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    except OSError as exc:
        raise _naming(exc, target) from exc
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(("\n".join(header) + "\n").encode("utf-8"))
            total = len(columns[0])
            width = sum(c.shape[1] if c.ndim == 2 else 1 for c in columns)
            block = max(1, 100_000 // max(1, width))  # ~2 MB of text a block
            for start in range(0, total, block):
                f.write(format_rows(np.column_stack([c[start : start + block] for c in columns]), sep))
                if progress is not None:
                    progress(min(start + block, total), total)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise _naming(exc, target) from exc
        raise
