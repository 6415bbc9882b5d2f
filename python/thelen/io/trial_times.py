"""The times of a trial, for :func:`thelen.io.load_trial`: the span [t0, t1] (by default the one every
input covers), the output times (the ``mtu_length`` table's rows, ``dt``, or ``t``), the memory the
result would take checked before any work, and the inputs' first and last knots moved onto t0 and t1
when they miss them by at most ``TIME_TOL`` (OpenSim writes 8 decimals).
"""

from __future__ import annotations

import math
from functools import partial
from typing import TYPE_CHECKING, Callable, Mapping

import numpy as np

from ..errors import FileFormatError
from ..signal import Signal
from ..simulation import SIM_OUTPUTS_OF
from .align import TIME_TOL, _where

if TYPE_CHECKING:
    from .trial import _Context

__all__ = ["DEFAULT_DT"]

#: The default output interval (s) when no muscle-tendon length table gives the times.
DEFAULT_DT = 1e-3


def _times(c: _Context, groups, mtu_of, mtu_table, t0, t1, dt, t, outputs):
    """(output times, the batches with their signals' ends moved onto t0/t1 within TIME_TOL)."""
    arg, n, assumed, exc_where = c.arg, c.n, c.assumed, c.exc_where
    natural = mtu_table.time if mtu_table is not None else None
    inputs: list[tuple[str, Signal]] = [(exc_where, sig) for _, _, sig in groups if sig.times is not None]
    mtu_all = mtu_of(np.arange(n))
    if mtu_all.times is not None:
        inputs.append((_where(mtu_table) if mtu_table is not None else arg["mtu_length"], mtu_all))
    given_t = None
    if t is not None:
        from ..simulation import _check_t

        given_t = _check_t(t)
        if t0 is not None or t1 is not None or dt is not None:
            raise ValueError(f"{arg['t']}: give the output times, or t0/t1/dt, not both")
        t0, t1 = float(given_t[0]), float(given_t[-1])
    lo = max((s.span[0] for _, s in inputs), default=0.0)
    hi = min((s.span[1] for _, s in inputs), default=None)
    t0_given, t1_given = t0 is not None, t1 is not None
    t0 = _snap(lo if t0 is None else float(t0), natural)
    if hi is None:
        hi = 1.0 if t0 == 0.0 else t0 + 1.0
    t1 = _snap(hi if t1 is None else float(t1), natural)
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise ValueError(f"{arg['t0']} and {arg['t1']} must be finite, got [{t0!r}, {t1!r}]")
    if not t1 > t0:
        raise ValueError(f"the end time t1 = {t1:g} s must be after the start time t0 = {t0:g} s")
    for where, s in inputs:
        a, b = s.span
        if t0 < a - TIME_TOL or t1 > b + TIME_TOL:
            raise FileFormatError(f"{where}: its times [{a:.10g}, {b:.10g}] s do not cover the requested span "
                                  f"[{t0:.10g}, {t1:.10g}] s")
    if not (t0_given and t1_given):
        assumed.append(f"span: [{t0:g}, {t1:g}] s, " + ("the span every input covers." if inputs else
                                                        "1 s (no input has times)."))
    n_out = _n_outputs(groups, outputs)
    if given_t is None:
        _check_result_memory(arg, t0, t1, dt, natural, n, n_out)
        t_out = _output_times(arg, t0, t1, dt, natural)
        if dt is None:
            assumed.append(f"output times: {'the rows of the mtu_length table inside [t0, t1], plus t0 and t1' if natural is not None else 'every 1 ms'} ({t_out.size} times).")
    else:
        t_out = given_t
    final = []
    for idx, pg, sig in groups:
        final.append((idx, pg, _cover(sig, t0, t1), _cover(mtu_of(idx), t0, t1, partial(mtu_of, idx))))

    return t_out, final


def _snap(t: float, natural: np.ndarray | None) -> float:
    """t, or the time of ``natural`` within TIME_TOL of it."""
    if natural is not None and natural.size:
        with np.errstate(over="ignore"):  # +-1e308 times: never within TIME_TOL
            k = int(np.argmin(np.abs(natural - t)))
        if abs(natural[k] - t) <= TIME_TOL:
            return float(natural[k])
    return t


def _cover(sig: Signal, t0: float, t1: float, rebuild: Callable[[np.ndarray], Signal] | None = None) -> Signal:
    """The signal, its first/last knot moved onto t0/t1 when it misses them by at most TIME_TOL."""
    if sig.times is None or (sig.times[0] <= t0 and sig.times[-1] >= t1):
        return sig
    times = sig.times.copy()
    times[0] = min(times[0], t0)
    times[-1] = max(times[-1], t1)
    if rebuild is not None:
        return rebuild(times)
    return getattr(Signal, sig.kind)(times, sig.values)


def _check_result_memory(arg: Mapping[str, str], t0: float, t1: float, dt: float | None, natural: np.ndarray | None,
                         n_muscles: int, n_outputs: int) -> None:
    """Before any work: refuse output times whose result would not fit (the estimate in the message)."""
    from .._broadcast import MAX_RESULT_BYTES

    if dt is not None and not dt > 0:
        raise ValueError(f"{arg['dt']} must be > 0, got {dt:g}")
    with np.errstate(over="ignore"):
        span = t1 - t0
    if not np.isfinite(span):
        raise ValueError(f"the span [{t0:g}, {t1:g}] s is too long: t1 - t0 overflows")
    if dt is None and natural is not None:
        return  # the table's own times: already in memory
    step = DEFAULT_DT if dt is None else dt
    count = span / step + 2  # float: no overflow, no allocation
    need = 8.0 * count * (n_muscles * n_outputs + 1)
    if not need <= MAX_RESULT_BYTES:
        how = (f"{arg['dt']} {step:g} s" if dt is not None
               else f"the default output interval of {step:g} s (no {arg['mtu_length']} table)")
        raise MemoryError(
            f"{how} over [{t0:g}, {t1:g}] s gives {count:.3g} output times: the result for {n_muscles} muscle"
            f"{'s' if n_muscles != 1 else ''} ({n_outputs} quantities each) would take {need / 2**30:.3g} GiB, more than "
            f"the limit of {MAX_RESULT_BYTES / 2**30:.3g} GiB; use a larger {arg['dt']} or a shorter span"
        )


def _output_times(arg: Mapping[str, str], t0: float, t1: float, dt: float | None, natural: np.ndarray | None) -> np.ndarray:
    if dt is not None:
        if not dt > 0:
            raise ValueError(f"{arg['dt']} must be > 0, got {dt:g}")
        n = int(np.floor((t1 - t0) / dt * (1 + 1e-12) + 1e-9))
        t = t0 + dt * np.arange(n + 1)
        if t1 - t[-1] > 1e-9 * max(dt, 1e-300):
            t = np.append(t, t1)
        else:
            t[-1] = t1
        return t
    if natural is None:
        natural = np.linspace(t0, t1, int(round((t1 - t0) / DEFAULT_DT)) + 1)  # 1 ms
    inside = natural[(natural > t0 + TIME_TOL) & (natural < t1 - TIME_TOL)]
    return np.concatenate([[t0], inside, [t1]])


def _n_outputs(groups, outputs) -> int:
    per = [len(SIM_OUTPUTS_OF[p.formulation]) for _, p, _ in groups] or [len(SIM_OUTPUTS_OF["opensim2"])]
    if outputs is None:
        return max(per)
    if isinstance(outputs, str):
        outputs = [outputs]
    return len({"activation", "fiber_length", *outputs})
