"""pandas DataFrames and xarray DataArrays as tables of time series.

pandas and xarray are optional (``pip install 'thelen[pandas]'``, which
brings pyarrow for Parquet too, and xarray, in the ``sweep`` extra); they are imported
only here, inside the functions, and a missing one is a
:class:`~thelen.errors.MissingExtraError` naming the extra.

A DataFrame is a table when its index is the time (s; or, with a default
``RangeIndex``, a column named ``time``) and its columns are labels (a
muscle's name in any of OpenSim's forms: ``soleus_r``,
``/forceset/soleus_r/activation``, ``soleus_r.excitation``...). A DataArray
is one when it has a dimension ``time`` (with its coordinate) and one other
dimension (``muscle`` or any name) whose coordinate holds the labels, in
either order. Checked, as a FileFormatError naming the input and the
column or row: duplicate or empty labels, a time index that is not numeric,
not finite or not strictly increasing, values that are not real numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import FileFormatError, MissingExtraError
from .sto import StoTable

__all__ = ["pandas", "xarray", "table_from_frame", "frame_from_table"]


def pandas():
    """The pandas module, or MissingExtraError naming the extra."""
    try:
        import pandas as pd
    except ImportError:
        raise MissingExtraError("this needs pandas: pip install 'thelen[pandas]'") from None
    return pd


def xarray():
    """The xarray module, or MissingExtraError naming the extra."""
    try:
        import xarray as xr
    except ImportError:
        raise MissingExtraError("this needs xarray: pip install xarray (or 'thelen[sweep]')") from None
    return xr


def _check_time(what: str, time: np.ndarray, rows: Any) -> np.ndarray:
    bad = ~np.isfinite(time)
    if bad.any():
        k = int(np.argmax(bad))
        raise FileFormatError(f"{what}: time {rows[k]!r} (row {k}) is not finite")
    with np.errstate(over="ignore"):
        steps = np.diff(time)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        raise FileFormatError(f"{what}: the time index is not strictly increasing: row {k} has time {rows[k]!r} after "
                              f"{rows[k - 1]!r} (row {k - 1}); sort it (df.sort_index()) and drop repeated times")
    return time


def _labels(what: str, labels: list[Any]) -> list[str]:
    out = []
    seen: set[str] = set()
    for j, label in enumerate(labels):
        text = str(label).strip()
        if not text:
            raise FileFormatError(f"{what}: column {j} has an empty label")
        if text in seen:
            raise FileFormatError(f"{what}: duplicate column {text!r} (column {j}); each muscle's column must appear once")
        seen.add(text)
        out.append(text)
    return out


def _values(what: str, data: Any, labels: list[str], time: np.ndarray) -> np.ndarray:
    try:
        arr = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        for j, label in enumerate(labels):
            try:
                np.asarray(data[:, j], dtype=np.float64)
            except (TypeError, ValueError):
                raise FileFormatError(f"{what}: column {label!r} holds values that are not real numbers") from None
        raise FileFormatError(f"{what}: the values are not real numbers") from None
    return arr.reshape(time.size, len(labels))


def table_from_frame(obj: Any, what: str = "the table") -> StoTable:
    """A StoTable (time, labels, data) from a pandas DataFrame or an xarray DataArray."""
    mod = type(obj).__module__ or ""
    if mod.startswith("xarray"):
        return _from_dataarray(obj, what)
    pd = pandas()
    if isinstance(obj, pd.Series):
        obj = obj.to_frame()
    if not isinstance(obj, pd.DataFrame):
        raise TypeError(f"{what}: expected a pandas DataFrame, got {type(obj).__name__}")
    where = f"{what} (DataFrame)"
    df = obj
    if isinstance(df.index, pd.RangeIndex) and "time" in [str(c) for c in df.columns]:
        df = df.set_index([c for c in df.columns if str(c) == "time"][0])
    if isinstance(df.columns, pd.MultiIndex):
        raise FileFormatError(f"{where}: its columns are a MultiIndex; flatten them to labels such as '/forceset/NAME/activation'")
    index = df.index
    if not (pd.api.types.is_numeric_dtype(index.dtype) and not pd.api.types.is_bool_dtype(index.dtype)):
        raise FileFormatError(f"{where}: the index must be the time in seconds (numbers), got {index.dtype} "
                              f"(first {index[0]!r})" if len(index) else f"{where}: the index must be the time in seconds")
    rows = list(index)
    time = _check_time(where, np.asarray(index, dtype=np.float64), rows)
    labels = _labels(where, list(df.columns))
    for label, dtype in zip(labels, df.dtypes):
        if not (pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype)):
            raise FileFormatError(f"{where}: column {label!r} holds {dtype} values, not real numbers")
    data = _values(where, df.to_numpy(dtype=np.float64), labels, time)
    return StoTable(time, data, labels, name=where)


def _from_dataarray(da: Any, what: str) -> StoTable:
    where = f"{what} (DataArray)"
    if not hasattr(da, "dims") or hasattr(da, "data_vars"):
        raise TypeError(f"{what}: expected an xarray DataArray (dims time and muscle), got {type(da).__name__}")
    dims = list(da.dims)
    if "time" not in dims or len(dims) != 2:
        raise FileFormatError(f"{where}: needs two dimensions, 'time' and one of the muscles (e.g. ('time', 'muscle')), "
                              f"got {tuple(dims)}")
    other = next(d for d in dims if d != "time")
    if "time" not in da.coords or other not in da.coords:
        missing = [d for d in ("time", other) if d not in da.coords]
        raise FileFormatError(f"{where}: dimension {missing[0]!r} has no coordinate (the {'times' if missing[0] == 'time' else 'muscle names'})")
    da = da.transpose("time", other)
    rows = [v.item() if hasattr(v, "item") else v for v in np.asarray(da.coords["time"].values)]
    try:
        time = np.asarray(da.coords["time"].values, dtype=np.float64)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}: the time coordinate must be in seconds (numbers)") from None
    _check_time(where, time, rows)
    labels = _labels(where, [str(x) for x in np.asarray(da.coords[other].values)])
    data = _values(where, np.asarray(da.values), labels, time)
    return StoTable(time, data, labels, name=where)


def frame_from_table(table: StoTable):
    """A pandas DataFrame of a StoTable: time index named ``time``, a column per label."""
    pd = pandas()
    return pd.DataFrame(table.data, index=pd.Index(table.time, name="time"), columns=list(table.labels))
