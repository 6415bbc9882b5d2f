"""Inputs matched to muscles by name: tables from files, StoTables, DataFrames and DataArrays,
each muscle's column found under any of OpenSim's labels (``StoTable.muscle_label``), and a
:class:`~thelen.errors.NameMismatchError` naming both sides when one is missing."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError, NameMismatchError
from .sto import StoTable

__all__ = ["TIME_TOL", "ARGUMENTS", "read_table", "muscle_columns", "by_name", "mtu_length_table", "mtu_speed_rows",
           "name_index"]

#: Times closer than this (s) are the same time: OpenSim writes 8 decimals by default, and the same
#: instant appears as 0.83 in one file and 0.83000000000000007 in another.
TIME_TOL = 1e-8
#: How the arguments are named in messages (the command line names its options instead).
ARGUMENTS = {k: k for k in ("model", "muscles", "excitation", "mtu_length", "mtu_speed", "initial_state", "start", "t0", "t1",
                            "dt", "t", "outputs", "formulation")}


def _setting(arg: Mapping[str, str], key: str, value: str) -> str:
    """An argument with its value as the user would write it: ``start='opensim'`` or ``--start opensim``."""
    return f"{arg[key]} {value}" if arg[key].startswith("-") else f"{arg[key]}={value!r}"


# -- tables: files, StoTables, DataFrames, DataArrays -------------------------------------------------
def _is_path(x: Any) -> bool:
    return isinstance(x, (str, os.PathLike))


def _is_frame(x: Any) -> bool:
    mod = type(x).__module__ or ""
    return mod.startswith(("pandas", "xarray"))


def read_table(source: Any, what: str) -> StoTable:
    """A table from a ``.sto``/``.mot`` path, a StoTable, a pandas DataFrame or an xarray DataArray."""
    from .frames import table_from_frame
    from .sto import read_sto

    if isinstance(source, StoTable):
        return source
    if _is_path(source):
        p = Path(source)
        if not p.exists():
            raise FileFormatError(f"{p}: no such file ({what})")
        if p.is_dir():
            raise FileFormatError(f"{p}: is a directory, expected a file ({what})")
        return read_sto(p)
    if _is_frame(source):
        return table_from_frame(source, what)
    raise TypeError(f"{what}: expected a file path, a StoTable, a pandas DataFrame or an xarray DataArray, got {type(source).__name__}")


def _where(table: StoTable) -> str:
    return str(table.path) if table.path is not None else table.name or "the table"


def _listing(items: Sequence[str], most: int = 12) -> str:
    items = list(items)
    return ", ".join(items[:most]) + (f", ... ({len(items)} in all)" if len(items) > most else "")


def _mismatch(where: str, first: Exception, names: Sequence[str], theirs: Sequence[str], side: str) -> NameMismatchError:
    """A NameMismatchError: the first muscle's own message, then the names on both sides."""
    text = str(first).rstrip(".")
    err = NameMismatchError(f"{text}. The trial's muscles: {_listing(names)}; {side}: {_listing(theirs)}")
    err.where, err.muscles, err.available = where, list(names), list(theirs)
    return err


def _muscle_label(table: StoTable, name: str, names: Sequence[str], quantity: str | None, also: str | None,
                  where: str, what: str) -> str:
    """Muscle ``name``'s label in ``table`` for ``quantity``, else for ``also``; a name mismatch
    (naming ``where`` and ``what`` of it was searched) when neither is there."""
    try:
        return table.muscle_label(name, quantity)
    except FileFormatError as first:
        try:
            if also is None:
                raise
            return table.muscle_label(name, also)
        except FileFormatError:
            raise _mismatch(where, first, names, table.labels, what) from None


def muscle_columns(table: StoTable, names: Sequence[str], quantity: str | None = None,
                   also: str | None = None) -> tuple[np.ndarray, list[str]]:
    """((N, T) values, labels) of each muscle's column (see StoTable.muscle_label); ``also`` is a
    second quantity tried when the first is missing (``length`` for MuscleAnalysis tables)."""
    labels = [_muscle_label(table, n, names, quantity, also, _where(table), "its columns") for n in names]
    cols = np.array([table.data[:, table.labels.index(lab)] for lab in labels]).reshape(len(names), table.time.size)
    return cols, labels


def _unused(table_labels: Sequence[str], used: Sequence[str]) -> list[str]:
    u = set(used)
    return [x for x in table_labels if x not in u]


def mtu_length_table(source: Any, names: Sequence[str], arg: str = "mtu_length") -> tuple[StoTable, np.ndarray]:
    """(table, (N, T) lengths) of a muscle-tendon length table with a column per muscle, checked > 0."""
    table = read_table(source, "the muscle-tendon lengths")
    arr, _ = muscle_columns(table, names, None, "length")
    if table.time.size < 2:
        raise FileFormatError(f"{_where(table)}: needs at least 2 rows, has {table.time.size}")
    bad = ~np.isfinite(arr) | (arr <= 0)
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise FileFormatError(f"{_where(table)}: muscle-tendon length of {names[i]!r} at t = {table.time[j]:g} s "
                              f"(row {j}) is {float(arr[i, j])!r} (must be > 0 m)")
    return table, arr


def mtu_speed_rows(source: Any, names: Sequence[str], lengths: StoTable | None, arg: Mapping[str, str] = ARGUMENTS) -> Any:
    """The muscle-tendon speeds: 0.0 (none), a value, or (N, T) at the rows of the length table."""
    if source is None:
        return 0.0
    if isinstance(source, (int, float, np.number)) and not isinstance(source, bool):
        if not np.isfinite(source):
            raise ValueError(f"{arg['mtu_speed']} must be finite, got {source!r}")
        return float(source)
    if lengths is None:
        raise ValueError(f"{arg['mtu_speed']} FILE.sto needs a {arg['mtu_length']} table (with its rows)")
    st = read_table(source, "the muscle-tendon speeds")
    if st.time.size != lengths.time.size or np.abs(st.time - lengths.time).max() > TIME_TOL:
        raise FileFormatError(f"{_where(st)}: its times are not those of {_where(lengths)} ({arg['mtu_speed']} needs "
                              f"the rows of {arg['mtu_length']})")
    arr, _ = muscle_columns(st, names, None, "speed")
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise FileFormatError(f"{_where(st)}: muscle-tendon speed of {names[i]!r} at t = {st.time[j]:g} s (row {j}) is "
                              f"{float(arr[i, j])!r} (must be finite)")
    return arr


def name_index(exc: Exception, names: Sequence[str]) -> str:
    """The error's message, led by the muscle's name where its ``index`` (a core error's) names one."""
    index = getattr(exc, "index", None)
    index = index[0] if isinstance(index, tuple) and index else index
    if isinstance(index, int) and 0 <= index < len(names):
        return f"muscle {names[index]!r}: {exc}"
    return str(exc)


def by_name(where: str, signals: Mapping[str, Any], names: Sequence[str], quantity: str | None = None,
             also: str | None = None) -> list[Any]:
    """Each muscle's entry of a {label: value} mapping (labels in OpenSim's forms, see muscle_columns)."""
    labels = [str(k) for k in signals]
    table = StoTable(np.zeros(0), np.zeros((0, len(labels))), labels, name=where)
    keys = dict(zip(labels, signals))
    return [signals[keys[_muscle_label(table, n, names, quantity, also, where, "its names")]] for n in names]
