"""One chunk of a sweep, run where the work runs (in this process or on a Dask worker): its sets simulated
in one call of ``thelen.simulate`` (set by set if that call raises) and reduced to per-set summaries,
statistics, statuses and the trajectories asked for.

:func:`_run_chunk` is what the engines (``thelen.sweep_engines``) send out: a module-level function,
pickled by reference, with picklable arguments.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .errors import ThelenError
from .params import BaseParams
from .signal import Signal
from .sweep_args import _bad
from .sweep_summaries import REDUCTIONS, STATS


def _run_chunk(params: BaseParams, part: dict[str, Any], sim_outputs: Sequence[str] | None, outputs: Sequence[str],
               reductions: Sequence[tuple[str, Any]], threads: int | None) -> dict[str, np.ndarray]:
    """Simulate one chunk of sets and reduce it: {variable: array (n,) or (n, T)}. Runs where the work runs."""
    from .simulation import simulate

    n = params.shape[0]
    t = part["t"]
    try:
        result = simulate(params, **part, threads=threads, on_failure="return", outputs=sim_outputs)
        results: list[tuple[np.ndarray, Any]] = [(np.arange(n), result)]
        from ._broadcast import _COLUMNS

        _COLUMNS.pop((id(params), params.shape), None)  # the chunk's columns are not needed again: memory per chunk
    except (ThelenError, ValueError, ArithmeticError) as exc:  # not expected (checked up front): then set by set
        results = []
        for i in range(n):
            try:
                results.append((np.array([i]), simulate(params[i : i + 1], **_one_set(part, i, n), threads=threads,
                                                        on_failure="return", outputs=sim_outputs)))
            except (ThelenError, ValueError, ArithmeticError) as exc_i:
                results.append((np.array([i]), f"error: {exc_i or exc}"))
    out: dict[str, np.ndarray] = {
        "success": np.zeros(n, dtype=bool),
        "status": np.empty(n, dtype=object),
        **{k: np.zeros(n, dtype=np.int64) for k in STATS},
        **{name: np.full(n, np.nan) for name, _ in reductions},
        **{k: np.full((n, t.size), np.nan) for k in outputs},
    }
    for idx, r in results:
        if isinstance(r, str):
            out["status"][idx] = r
            continue
        ok = np.array([s == "success" for s in r.status])
        out["success"][idx] = ok
        out["status"][idx] = np.array(r.status, dtype=object)
        for k in STATS:
            out[k][idx] = r.stats[k]
        for name, fn in reductions:
            if isinstance(fn, str):
                v = np.asarray(REDUCTIONS[fn][0](r, t), dtype=np.float64)
                v = np.where(ok, v, np.nan)
            else:
                v = np.asarray(fn(r), dtype=np.float64)
                if v.shape != (idx.size,):
                    raise _bad("reduce", f"reduce[{name!r}]: returned shape {v.shape} for {idx.size} sets, expected ({idx.size},)")
            out[name][idx] = v
        for k in outputs:
            out[k][idx] = getattr(r, k)
    out["status"] = out["status"].astype(str)
    return out


def _one_set(part: dict[str, Any], i: int, n: int) -> dict[str, Any]:
    """simulate()'s arguments for set i of a chunk of n (per-set signals and initial values picked)."""
    one = dict(part)
    for k in ("excitation", "mtu_length"):
        s = part[k]
        if s.n_muscles is not None:
            one[k] = Signal(s.kind, s.times, s.values[i : i + 1], s.coef[i : i + 1])
    for k in ("initial_activation", "initial_fiber_length"):
        v = part[k]
        if v is not None and v.ndim == 1 and v.size == n:
            one[k] = v[i : i + 1]
    return one
