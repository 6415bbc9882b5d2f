"""A sweep's result as an ``xarray.Dataset``: its variables (dims and dtypes), coordinates (the sets'
parameters along ``sample``) and attributes, and the Dataset of the chunks' results held in memory.

The same layout is written to a Zarr store by ``thelen.sweep_store``.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .params import BaseParams
from .scenario import Scenario
from .sweep_args import _need
from .sweep_summaries import REDUCTIONS, STATS


def _varied(p: BaseParams) -> list[str]:
    return [k for k in p.FIELDS if p._values[k].ndim and not (p._values[k] == p._values[k].flat[0]).all()]


def _coords(p: BaseParams, t: np.ndarray, outputs: Sequence[str], copy: bool = True) -> dict[str, Any]:
    """The coordinates: sample, time (with trajectories) and every parameter field along sample (copies, or
    read-only broadcast views for writing a store: a field shared by all sets then takes no memory)."""
    coords: dict[str, Any] = {"sample": np.arange(p.shape[0])}
    if outputs:
        coords["time"] = t
    for k in p.FIELDS:
        v = np.broadcast_to(np.asarray(p._values[k], dtype=np.float64), p.shape)
        coords[k] = ("sample", np.array(v) if copy else v)
    return coords


def _attrs(p: BaseParams, scenario: Scenario, reductions, digests: dict[str, str]) -> dict[str, Any]:
    from . import __version__

    units = {name: REDUCTIONS[fn][2] for name, fn in reductions if isinstance(fn, str)}
    return {
        "thelen_version": __version__,
        "formulation": p.formulation,
        "varied": _varied(p),
        "summaries": [n for n, _ in reductions],
        "summary_units": units,
        "scenario": repr(scenario),
        **{f"digest_{k}": v for k, v in digests.items()},
    }


def _variables(n: int, t: np.ndarray, outputs, reductions) -> dict[str, tuple[tuple[str, ...], Any]]:
    """Each data variable's dims and dtype."""
    v: dict[str, tuple[tuple[str, ...], Any]] = {"success": (("sample",), bool), "status": (("sample",), str)}
    for name, _ in reductions:
        v[name] = (("sample",), np.float64)
    for k in STATS:
        v[k] = (("sample",), np.int64)
    for k in outputs:
        v[k] = (("sample", "time"), np.float64)
    return v


def _in_memory(p, t, outputs, reductions, attrs, parts: list[tuple[int, dict[str, np.ndarray]]]):
    xr = _need("xarray", "thelen.sweep (its result is an xarray.Dataset)")
    parts = sorted(parts, key=lambda x: x[0])
    data = {}
    for name, (dims, _) in _variables(p.shape[0], t, outputs, reductions).items():
        data[name] = (dims, np.concatenate([d[name] for _, d in parts]))
    return xr.Dataset(data, coords=_coords(p, t, outputs), attrs=attrs)
