"""A SimulationResult as a table: columns, pandas, xarray, and files (.sto, .csv, .parquet).

Labels: ``/forceset/NAME/QUANTITY`` per muscle and quantity (OpenSim 4.x's
state and output paths, which OpenSim's ``Storage`` and ``TimeSeriesTable``
read), the same in a written ``.sto``, ``.csv`` or ``.parquet`` and in
``result.to_pandas()``. Per muscle, ``activation``, ``fiber_length``,
``tendon_force``, ``fiber_velocity``, ``pennation_angle`` come first, then the
other quantities in the core's order; a muscle gets only its formulation's
quantities (a merged result of both formulations holds NaN elsewhere).
Units are SI (``UNITS``).

Files are written atomically (a temporary file in the same folder, then
renamed): complete or absent. ``.csv``: a header line ``time,LABEL,...``
then rows of ``%.17g`` values (they read back bit for bit). ``.parquet``:
pandas with pyarrow (``pip install 'thelen[pandas]'``), a ``time`` column
then the labels.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from ..errors import MissingExtraError

__all__ = ["result_columns", "result_block", "result_frame", "result_dataset", "write_result", "estimate_size", "UNITS", "FORMATS",
           "FIRST"]

#: The quantities written per muscle, in this order first; then the rest, in the core's order.
FIRST = ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle")
#: The output formats, by suffix of the path.
FORMATS = {".sto": "sto", ".mot": "sto", ".csv": "csv", ".parquet": "parquet"}


def _units() -> dict[str, str]:
    from ..model import _UNITS

    return {"activation": "", "fiber_length": "m", "excitation": "", "mtu_length": "m", "mtu_speed": "m/s", **_UNITS}


#: quantity -> unit (SI; "" for a dimensionless one).
UNITS: dict[str, str] = _units()


def _order(keys: Sequence[str], outputs: Sequence[str] | None) -> list[str]:
    keys = list(keys)
    if outputs is not None:
        unknown = [k for k in outputs if k not in keys]
        if unknown:
            raise ValueError(f"outputs: {unknown} are not quantities of this result; it has {', '.join(keys)}")
        keys = [k for k in keys if k in set(outputs)]
    return [k for k in FIRST if k in keys] + [k for k in keys if k not in FIRST]


def _names(result) -> list[str]:
    n = 1 if result._single else len(result.status)
    if result.names is not None:
        return list(result.names)
    return ["muscle"] if n == 1 else [f"muscle{i}" for i in range(n)]


def result_columns(result, names: Sequence[str] | None = None, outputs: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """{``/forceset/NAME/QUANTITY``: values} per muscle and quantity (see the module docstring)."""
    from ..simulation import SIM_OUTPUTS_OF

    names = _names(result) if names is None else list(names)
    keys = list(result.keys())
    _order(keys, outputs)  # unknown outputs: ValueError
    forms = result.formulations
    mixed = len(set(forms)) > 1
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        own = [k for k in SIM_OUTPUTS_OF[forms[i]] if k in keys] if mixed else keys
        for k in _order(own, None if outputs is None else [k for k in outputs if k in own]):
            v = np.asarray(result[k])
            cols[f"/forceset/{name}/{k}"] = v if v.ndim == 1 else v[i]
    return cols


def result_frame(result, outputs: Sequence[str] | None = None):
    """A pandas DataFrame of the result: index ``time`` (s), the columns of :func:`result_columns`."""
    from .frames import pandas

    pd = pandas()
    labels, block = result_block(result, outputs=outputs)
    # one (columns, times) block, copied once, handed to pandas as the frame's single block: a dict of
    # columns would be copied column by column and then consolidated (4-16x the simulation's time)
    return pd.DataFrame(block.T, index=pd.Index(np.asarray(result.t), name="time"), columns=labels, copy=False)


def result_block(result, names: Sequence[str] | None = None, outputs: Sequence[str] | None = None
                 ) -> tuple[list[str], np.ndarray]:
    """(labels, values): the columns of :func:`result_columns` as one C-contiguous (columns, times) array."""
    cols = result_columns(result, names, outputs)
    block = np.empty((len(cols), np.asarray(result.t).size))
    for j, v in enumerate(cols.values()):
        block[j] = v
    return list(cols), block


def result_dataset(result, outputs: Sequence[str] | None = None):
    """An xarray Dataset: dims (muscle, time), a variable per quantity with its ``units``;
    coordinates ``formulation`` and ``status`` per muscle; attributes ``formulation``
    (one name, or ``NAME: formulation; ...``) and ``units_system`` ``SI``."""
    from .frames import xarray

    xr = xarray()
    names = _names(result)
    order = _order(result.keys(), outputs)
    forms = list(result.formulations) or [""] * len(names)
    data = {}
    for k in order:
        v = np.asarray(result[k], dtype=float).reshape(len(names), -1)
        data[k] = (("muscle", "time"), v, {"units": UNITS.get(k, ""), "long_name": k.replace("_", " ")})
    one = sorted(set(forms))
    attrs = {"formulation": one[0] if len(one) == 1 else "; ".join(f"{n}: {f}" for n, f in zip(names, forms)),
             "units_system": "SI", "success": int(result.success)}
    return xr.Dataset(data, coords={"muscle": names, "time": ("time", np.asarray(result.t), {"units": "s"}),
                                    "formulation": ("muscle", forms), "status": ("muscle", list(result.status))},
                      attrs=attrs)


def output_format(path: str | os.PathLike) -> str:
    """'sto', 'csv' or 'parquet' from the path's suffix; ValueError for another."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: the output table must end in {', '.join(FORMATS)}")
    return FORMATS[suffix]


def require_format(path: str | os.PathLike) -> str:
    """The format of the path (see :func:`output_format`), its packages checked: MissingExtraError
    before any work when Parquet lacks pandas or pyarrow."""
    fmt = output_format(path)
    if fmt == "parquet":
        try:
            import pandas  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError:
            raise MissingExtraError(f"{path}: writing Parquet needs pandas and pyarrow: pip install 'thelen[pandas]'") from None
    return fmt


def estimate_size(columns: Mapping[str, np.ndarray], t: np.ndarray, fmt: str) -> float:
    """The size in bytes of the table, estimated from its first and last rows (text) or 8 bytes a value (Parquet)."""
    n_cols = len(columns) + 1
    if fmt == "parquet":
        return 8.0 * n_cols * t.size + 200.0 * n_cols
    sample = [0, t.size - 1] if t.size > 1 else [0]
    widths = [len("\t".join("%.17g" % v for v in [t[k], *(c[k] for c in columns.values())])) + 1 for k in sample]
    header = sum(len(k) + 1 for k in columns) + 200
    return float(np.mean(widths)) * t.size + header


def write_result(path: str | os.PathLike, result, names: Sequence[str] | None = None, *, description: str = "",
                 metadata: Mapping[str, str] | None = None, outputs: Sequence[str] | None = None,
                 progress: Callable[[int, int], None] | None = None, columns: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write a result as ``.sto`` (Storage version 1, with the metadata), ``.csv`` or
    ``.parquet`` by the path's suffix, atomically. ``progress(rows_done, rows)`` is called
    while writing text formats."""
    from .sto import StoTable, header_text, write_sto

    target = Path(path)
    fmt = output_format(target)
    cols = dict(columns) if columns is not None else result_columns(result, names, outputs)
    t = np.asarray(result.t)
    if fmt == "sto":
        table = StoTable.from_columns(t, cols, name=header_text(target.stem).replace("=", "-") or "table")
        return write_sto(target, table, metadata=dict(metadata or {}), description=description, progress=progress)
    if fmt == "csv":
        for label in cols:
            if any(c in label for c in ',"\n\r'):
                raise ValueError(f"{target}: column label {label!r} holds a comma, quote or line break")
        from .sto import _atomic_write

        _atomic_write(target, [",".join(["time", *cols])], [t, *cols.values()], sep=",", progress=progress)
        return target
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise MissingExtraError(f"{target}: writing Parquet needs pyarrow: pip install 'thelen[pandas]'") from None
    from .frames import pandas

    pd = pandas()
    block = np.empty((len(cols) + 1, t.size))  # one block (a dict of columns is copied column by column)
    block[0] = t
    for j, v in enumerate(cols.values()):
        block[j + 1] = v
    df = pd.DataFrame(block.T, columns=["time", *cols], copy=False)
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        df.to_parquet(tmp, index=False)
        os.replace(tmp, target)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from exc
        raise
    if progress is not None:
        progress(t.size, t.size)
    return target
