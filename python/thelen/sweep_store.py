"""A sweep's Zarr store: created as ``NAME.partial``, written chunk by chunk (each chunk's variables,
then its ``chunk_done`` flag), renamed to ``NAME`` once complete; the digests that say which sweep a
store belongs to; :func:`open_store`.

What a store promises (complete or absent, resumable, refused when it is another sweep's) is in
``thelen.sweep``'s module docstring.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import SweepError
from .params import BaseParams
from .scenario import Scenario
from .sweep_args import _bad, _need
from .sweep_dataset import _coords, _variables

__all__ = ["open_store"]

#: The dtype of the status text in a store (NumPy 2's variable-width strings; object arrays before).
_TEXT = np.dtypes.StringDType() if hasattr(getattr(np, "dtypes", None), "StringDType") else object


def _digests(p: BaseParams, scenario: Scenario, outputs: Sequence[str], reductions: Sequence[tuple[str, Any]]) -> dict[str, str]:
    h = hashlib.sha256(p.formulation.encode() + repr(p.shape).encode())
    for k in p.FIELDS:
        v = p._values[k]
        h.update(k.encode())
        if v.ndim == 0 or (v == v.flat[0]).all():  # one value for all sets, however it was given
            h.update(np.float64(v.flat[0]).astype("<f8").tobytes())
        else:
            h.update(np.ascontiguousarray(v, dtype="<f8").tobytes())
    return {
        "parameters": h.hexdigest(),
        "scenario": scenario.digest(),
        "outputs": hashlib.sha256(repr(tuple(outputs)).encode()).hexdigest(),
        "summaries": hashlib.sha256(repr([n for n, _ in reductions]).encode()).hexdigest(),
    }


def _store_paths(store: Any) -> tuple[Path, Path]:
    if not isinstance(store, (str, os.PathLike)):
        raise _bad("store", f"store: expected the path of a Zarr store (a directory, e.g. 'sweep.zarr'), got {type(store).__name__}")
    final = Path(store)
    if not final.name:
        raise _bad("store", f"store: expected the path of a Zarr store, got {store!r}")
    return final, final.with_name(final.name + ".partial")


def open_store(path: Any):
    """Open a sweep's Zarr store as an ``xarray.Dataset`` (lazily).

    A complete store gives the same Dataset as the sweep that wrote it; a
    ``.partial`` one also has ``chunk_done`` (which chunks are written)."""
    xr = _need("xarray", "reading a sweep store")
    _need("zarr", "reading a sweep store")
    p = Path(path)
    if not p.is_dir():
        raise SweepError(f"store {p}: no such Zarr store (a directory)")
    try:
        ds = xr.open_zarr(p, consolidated=False)
    except Exception as exc:  # zarr and xarray raise many kinds
        raise SweepError(f"store {p}: not a readable Zarr store of a sweep: {type(exc).__name__}: {exc}") from None
    if "chunk_done" not in ds or "digest_parameters" not in ds.attrs:
        raise SweepError(f"store {p}: a Zarr store, but not one of a thelen sweep")
    if not p.name.endswith(".partial"):
        ds = ds.drop_vars("chunk_done")
    return ds


def _check_belongs(path: Path, ds, digests: dict[str, str]) -> None:
    differ = [k for k, v in digests.items() if ds.attrs.get(f"digest_{k}") != v]
    if differ:
        raise SweepError(f"store {path} belongs to a different sweep: its recorded {', '.join(differ)} differ from this one's; "
                         "use another store path, or delete it to start over")


def _create_store(path: Path, p, t, outputs, reductions, attrs, chunk: int, n_chunks: int) -> None:
    xr = _need("xarray", "thelen.sweep with store=")
    _need("zarr", "thelen.sweep with store=")
    da = _need("dask.array", "thelen.sweep with store=")
    n = p.shape[0]
    data: dict[str, Any] = {}
    encoding: dict[str, Any] = {}
    for name, (dims, dtype) in _variables(n, t, outputs, reductions).items():
        shape = (n,) if dims == ("sample",) else (n, t.size)
        chunks = (chunk,) if dims == ("sample",) else (chunk, t.size)
        if dtype is str:
            data[name] = (dims, np.full(n, "", dtype=_TEXT))
        elif dtype is bool:
            data[name] = (dims, da.zeros(shape, dtype=bool, chunks=chunks))
        elif dtype is np.int64:
            data[name] = (dims, da.zeros(shape, dtype=np.int64, chunks=chunks))
        else:
            data[name] = (dims, da.full(shape, np.nan, chunks=chunks))
        encoding[name] = {"chunks": chunks}
    data["chunk_done"] = (("chunk",), np.zeros(n_chunks, dtype=bool), {"sets_per_chunk": int(chunk)})
    encoding["chunk_done"] = {"chunks": (1,)}
    ds = xr.Dataset(data, coords=_coords(p, t, outputs, copy=False), attrs=attrs)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        ds.to_zarr(tmp, mode="w-", compute=False, encoding=encoding, consolidated=False)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


class _StoreWriter:
    """Writes chunks into a store created by _create_store: each chunk's variables, then its chunk_done flag."""

    def __init__(self, path: Path, variables) -> None:
        import zarr

        self.group: Any = zarr.open_group(str(path), mode="r+")
        self.arrays: dict[str, Any] = {name: self.group[name] for name in variables}
        self.done: Any = self.group["chunk_done"]

    def write(self, i: int, a: int, b: int, out: dict[str, np.ndarray]) -> None:
        for name, arr in self.arrays.items():
            v = out[name]
            arr[a:b] = v.astype(_TEXT) if name == "status" else v
        self.done[i] = True
