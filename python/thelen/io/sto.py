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
are accepted. Checked, each as a FileFormatError naming the file and the line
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
import secrets
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import FileFormatError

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
        t = np.asarray(time, dtype=np.float64)
        d = np.asarray(data, dtype=np.float64)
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
        t = np.asarray(time, dtype=np.float64)
        labels = list(columns)
        cols = []
        for label in labels:
            c = np.asarray(columns[label], dtype=np.float64)
            if c.shape != t.shape:
                raise ValueError(f"StoTable: column {label!r} has shape {c.shape}, time has shape {t.shape}")
            cols.append(c)
        data = np.column_stack(cols) if cols else np.empty((t.size, 0))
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

    def __repr__(self) -> str:
        span = f"t=[{float(self.time[0])!r} .. {float(self.time[-1])!r}]" if self.time.size else "no rows"
        shown = ", ".join(self.labels[:5]) + (", ..." if len(self.labels) > 5 else "")
        where = f", path={str(self.path)!r}" if self.path is not None else ""
        return (
            f"StoTable(name={self.name!r}, version={self.version}, {self.time.size} rows x "
            f"{len(self.labels)} columns [{shown}], {span}, in_degrees={self.in_degrees}{where})"
        )


# -- reading -------------------------------------------------------------------------
def _read_text(p: Path) -> str:
    try:
        raw = p.read_bytes()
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


def read_sto(path: str | os.PathLike) -> StoTable:
    """Read an OpenSim Storage file (``.sto`` / ``.mot``, version 1 or 3): see the module docstring."""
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
        try:
            version = int(kv[1])
        except ValueError:
            raise FileFormatError(f"{p}: line {meta_line[kv[0]]}: version={kv[1]!r} is not an integer") from None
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
        fields = lines[i].split()
        if not fields:
            continue
        if len(fields) != ncol:
            raise FileFormatError(f"{p}: line {i + 1}: {len(fields)} values, expected {ncol} (one per label)")
        try:
            rows.append([float(x) for x in fields])
        except ValueError:
            j = next(j for j, x in enumerate(fields) if not _is_float(x))
            raise FileFormatError(
                f"{p}: line {i + 1}: value {fields[j]!r} in column {labels[j]!r} is not a number"
            ) from None
        row_lines.append(i + 1)

    table = np.array(rows, dtype=np.float64).reshape(len(rows), ncol)
    time = table[:, 0].copy()
    bad = ~np.isfinite(time)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{p}: line {row_lines[k]}: time {float(time[k])!r} is not finite")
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


def _is_float(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True


# -- writing -------------------------------------------------------------------------
def _check_header_text(text: str, what: str) -> None:
    if "\n" in text or "\r" in text:
        raise ValueError(f"write_sto: {what} must be one line, got {text!r}")


def write_sto(
    path: str | os.PathLike,
    table: StoTable | tuple[Any, Mapping[str, Any]],
    *,
    name: str | None = None,
    in_degrees: bool | None = None,
    metadata: Mapping[str, str] | None = None,
    description: str | None = None,
) -> Path:
    """Write a Storage version 1 file, atomically; returns the path.

    ``table`` is a :class:`StoTable` or a pair ``(time, {label: values})``.
    ``name`` (default: the table's name, else the file's stem),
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
    non-finite values...) raises ValueError before anything is written.
    """
    target = Path(path)
    if not isinstance(table, StoTable):
        try:
            time, columns = table
        except (TypeError, ValueError):
            raise TypeError("write_sto: table must be a StoTable or a pair (time, {label: values})") from None
        table = StoTable.from_columns(time, columns)
    name = table.name if name is None else name
    name = name or target.stem
    in_degrees = table.in_degrees if in_degrees is None else in_degrees
    if metadata is None:
        metadata = {k: v for k, v in table.metadata.items() if k.lower() not in _LAYOUT_KEYS}
    description = table.description if description is None else description

    # validate everything before touching the disk
    _check_header_text(name, "name")
    if "=" in name or name.strip() in ("", "endheader"):
        raise ValueError(f"write_sto: invalid table name {name!r}")
    for k, v in metadata.items():
        _check_header_text(f"{k}={v}", "a metadata entry")
        if not k.strip() or "=" in k or k.lower() in _LAYOUT_KEYS:
            raise ValueError(f"write_sto: invalid metadata key {k!r}")
    desc_lines = description.split("\n") if description else []
    for line in desc_lines:
        if "=" in line or line.strip() == "endheader":
            raise ValueError(f"write_sto: description line {line!r} would be read as a header entry")
    for label in table.labels:
        if not label or label != label.strip() or any(c in label for c in "\t\n\r") or label.lower() == "time":
            raise ValueError(f"write_sto: invalid column label {label!r}")
    if len(set(table.labels)) != len(table.labels):
        dup = next(x for x in table.labels if table.labels.count(x) > 1)
        raise ValueError(f"write_sto: duplicate column label {dup!r}")
    t = table.time
    if not np.isfinite(t).all():
        raise ValueError("write_sto: time values must be finite")
    if (np.diff(t) <= 0).any():
        k = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"write_sto: time must be strictly increasing, but time[{k + 1}]={float(t[k + 1])!r} <= {float(t[k])!r}")
    if not np.isfinite(table.data).all():
        i, j = (int(x) for x in np.argwhere(~np.isfinite(table.data))[0])
        raise ValueError(f"write_sto: non-finite value in column {table.labels[j]!r} at time {float(t[i])!r}")

    header = [
        name,
        "version=1",
        f"nRows={t.size}",
        f"nColumns={len(table.labels) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        *(f"{k}={v}" for k, v in metadata.items()),
        *desc_lines,
        "endheader",
        "\t".join(["time", *table.labels]),
    ]
    _atomic_write(target, header, np.column_stack([t, table.data]))
    return target


def _format_row(row: np.ndarray) -> str:
    return "\t".join(["%.17g" % v for v in row.tolist()])


def _atomic_write(target: Path, header: list[str], rows: np.ndarray) -> None:
    """Write header lines and rows to a temporary file next to target, then os.replace it."""
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    # os.open with 0o666 lets the umask decide the mode, as for an ordinary new file
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write("\n".join(header) + "\n")
            for row in rows:
                f.write(_format_row(row) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
