"""A sweep's per-set summaries: the built-in ones (:data:`REDUCTIONS`, the default :data:`DEFAULT_REDUCE`),
the solver statistics always recorded (:data:`STATS`), and the check of ``reduce=`` (names or user functions).

What each summary computes is in ``thelen.sweep``'s module docstring; a chunk applies them
(``thelen.sweep_chunk``), where it runs.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .sweep_args import _bad

__all__ = ["REDUCTIONS", "DEFAULT_REDUCE", "STATS"]

#: Solver statistics recorded per set (those of ``SimulationResult.stats``).
STATS: tuple[str, ...] = ("n_accepted", "n_rejected", "n_fev", "n_events", "n_segments")


def _peak_tendon_force(r, t):
    return np.max(r.tendon_force, axis=1)


def _time_of_peak_tendon_force(r, t):
    f = r.tendon_force
    i = np.argmax(np.where(np.isnan(f), -np.inf, f), axis=1)
    return t[i]


def _trapezoid(y, t):
    return ((y[:, 1:] + y[:, :-1]) * np.diff(t)).sum(axis=1) / 2.0


def _tendon_force_impulse(r, t):
    return _trapezoid(r.tendon_force, t)


def _mean_fiber_length(r, t):
    return _trapezoid(r.fiber_length, t) / (t[-1] - t[0])


def _mean_tendon_force(r, t):
    return _trapezoid(r.tendon_force, t) / (t[-1] - t[0])


def _peak_activation(r, t):
    return np.max(r.activation, axis=1)


def _min_fiber_length(r, t):
    return np.min(r.fiber_length, axis=1)


#: Built-in summaries: name -> (function of (result, t), the quantities it needs, unit).
REDUCTIONS: dict[str, tuple[Callable, tuple[str, ...], str]] = {
    "peak_tendon_force": (_peak_tendon_force, ("tendon_force",), "N"),
    "time_of_peak_tendon_force": (_time_of_peak_tendon_force, ("tendon_force",), "s"),
    "tendon_force_impulse": (_tendon_force_impulse, ("tendon_force",), "N s"),
    "mean_fiber_length": (_mean_fiber_length, ("fiber_length",), "m"),
    "mean_tendon_force": (_mean_tendon_force, ("tendon_force",), "N"),
    "peak_activation": (_peak_activation, ("activation",), ""),
    "min_fiber_length": (_min_fiber_length, ("fiber_length",), "m"),
}
#: The summaries of ``reduce=None``.
DEFAULT_REDUCE: tuple[str, ...] = ("peak_tendon_force", "time_of_peak_tendon_force", "tendon_force_impulse", "mean_fiber_length")


def _reductions(reduce: Any, outputs: Sequence[str], fields: Sequence[str]) -> list[tuple[str, Any]]:
    if reduce is None:
        reduce = DEFAULT_REDUCE
    if isinstance(reduce, str):
        reduce = [reduce]
    items: list[tuple[str, Any]]
    if isinstance(reduce, Mapping):
        items = list(reduce.items())
    else:
        items = [(r, r) for r in reduce]
    taken = {"success", "status", "sample", "time", "chunk_done", *STATS, *outputs, *fields}
    seen: set[str] = set()
    for name, fn in items:
        if not isinstance(name, str) or not name.isidentifier():
            raise _bad("reduce", f"reduce: summary names must be identifiers, got {name!r}")
        if name in taken or name in seen:
            raise _bad("reduce", f"reduce: the name {name!r} is taken (by a parameter, an output, the status or the statistics, or twice)")
        seen.add(name)
        if isinstance(fn, str):
            if fn not in REDUCTIONS:
                raise _bad("reduce", f"reduce: unknown summary {fn!r}; the built-in ones are {', '.join(REDUCTIONS)}, "
                                 "or give a function: reduce={'name': fn}")
        elif not callable(fn):
            raise _bad("reduce", f"reduce[{name!r}]: expected a built-in summary's name or a function of the result, got {fn!r}")
    return items
