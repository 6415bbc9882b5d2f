"""Summaries of a finished sweep: statistics per summary and first-order sensitivity indices.

First-order (main-effect) index of a summary Y to a varied parameter X_i:
S_i = Var(E[Y | X_i]) / Var(Y), the share of Y's variance explained by X_i
alone. It is estimated from the sweep's own sets (any design of independent
parameters: uniform, Latin hypercube or normal draws), by the "given-data"
binning estimator: the sets are sorted by X_i and cut into M bins of equal
count (M = floor(sqrt(n)), at most 50, at least 2), and

    S_i = (SS_between - (M - 1) SS_within / (n - M)) / SS_total,

SS_between = sum_m n_m (mean_m - mean)^2 over the bins, SS_within the sum of
squares around each bin's mean, SS_total = SS_between + SS_within. Without
the correction term this is the correlation ratio eta^2, whose bias is about
(M - 1) / n for a parameter without effect; the corrected value (epsilon^2)
is about 0 there, and may then be slightly negative: it is reported as it
is. Only the sets that succeeded and whose summary is finite are used. The
indices assume independent parameters (as the samplers draw them); the sum
over the parameters is at most about 1, less where parameters interact.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .errors import InputError

__all__ = ["first_order_index", "summarize", "plot_summary"]

def _bad(field: str | None, message: str) -> InputError:
    """A bad argument: an InputError (a ValueError) naming it."""
    return InputError(message, field=field)



def first_order_index(x: Any, y: Any, bins: int | None = None) -> float:
    """The first-order sensitivity index of y to x (module docstring); NaN with fewer than 4 values or constant y.

    >>> rng = __import__("numpy").random.default_rng(0)
    >>> x1, x2 = rng.random(4000), rng.random(4000)
    >>> round(first_order_index(x1, x1 + 0.1 * x2), 2), round(first_order_index(x2, x1 + 0.1 * x2), 2)
    (0.99, 0.01)
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = x.size
    if n < 4:
        return math.nan
    m = bins if bins is not None else max(2, min(50, int(math.isqrt(n))))
    order = np.argsort(x, kind="stable")
    groups = np.array_split(y[order], m)
    mean = y.mean()
    ss_between = sum(g.size * (g.mean() - mean) ** 2 for g in groups)
    ss_within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    total = ss_between + ss_within
    if not total > 0:
        return math.nan
    return float((ss_between - (m - 1) * ss_within / (n - m)) / total)


def _summaries(ds) -> list[str]:
    return [k for k in ds.attrs.get("summaries", []) if k in ds]


def summarize(ds) -> tuple[list[str], list[list[str]], list[str], list[list[str]]]:
    """(headers, rows) of the statistics of each summary, and (headers, rows) of its first-order indices."""
    varied = list(ds.attrs.get("varied", []))
    ok = np.asarray(ds["success"].values, dtype=bool)
    stats_h = ["summary", "unit", "sets ok", "mean", "sd", "min", "max"]
    units = ds.attrs.get("summary_units", {}) or {}
    stats_rows, idx_rows = [], []
    for name in _summaries(ds):
        y = np.asarray(ds[name].values, dtype=np.float64)
        good = ok & np.isfinite(y)
        v = y[good]
        stats_rows.append([name, units.get(name, ""), f"{int(good.sum())}/{y.size}"] +
                          ([f"{f(v):.6g}" for f in (np.mean, np.std, np.min, np.max)] if v.size else ["nan"] * 4))
        idx_rows.append([name] + [f"{first_order_index(np.asarray(ds[p].values)[good], v):.3f}" for p in varied])
    return stats_h, stats_rows, ["summary"] + varied, idx_rows


def plot_summary(ds, path: Any, format: str | None = None) -> None:
    """A grid of scatter plots: each summary (rows) against each varied parameter (columns), S_i in each title."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("plotting a sweep needs matplotlib: pip install 'thelen[plot]'") from None
    names: Sequence[str] = _summaries(ds)
    varied = list(ds.attrs.get("varied", []))
    if not names or not varied:
        raise _bad("ds", "the sweep has no summaries or no varied parameters to plot")
    ok = np.asarray(ds["success"].values, dtype=bool)
    fig, axes = plt.subplots(len(names), len(varied), figsize=(3.2 * len(varied), 2.6 * len(names)), squeeze=False)
    for i, name in enumerate(names):
        y = np.asarray(ds[name].values, dtype=np.float64)
        good = ok & np.isfinite(y)
        for j, p in enumerate(varied):
            ax = axes[i][j]
            x = np.asarray(ds[p].values)
            ax.plot(x[good], y[good], ".", ms=2, alpha=0.5)
            if (~good).any():
                ax.plot(x[~good], np.full((~good).sum(), np.nanmin(y[good]) if good.any() else 0.0), "x", color="red", ms=3,
                        label="failed")
            ax.set_title(f"S = {first_order_index(x[good], y[good]):.2f}", fontsize=8)
            if i == len(names) - 1:
                ax.set_xlabel(p, fontsize=8)
            if j == 0:
                ax.set_ylabel(name, fontsize=8)
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, format=format)
    plt.close(fig)
