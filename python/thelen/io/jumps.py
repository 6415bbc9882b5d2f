"""Jumps in a muscle-tendon lengths table: a step between two rows much larger than its neighbours'.

A path's length jumps where a wrapping surface engages or a conditional
path point switches on: OpenSim's CMC then takes tiny steps, and its
results hold rows microseconds apart across which the length changes by
a fraction of a millimetre (gait2354's ``med_gas_l``: 0.45 mm in 1.5 us,
about 3,000 times the rate of the rows around it). Given such a table and
no lengthening speeds, :func:`thelen.io.load_trial` interpolates the
lengths with a natural cubic spline, which passes through every row but
spreads the jump, silently: on that ``med_gas_l`` its speed at the rows
around the jump is up to 264 m/s off OpenSim's (which stay below 0.1 m/s)
and it overshoots the straight line between rows by up to 0.54 mm. With
the speeds given, the Hermite interpolation keeps the jump inside its own
interval (the speeds at the rows are OpenSim's). :func:`find_jumps` finds them, and load_trial says so
in ``trial.assumed`` (a sentence beginning with ``"note: "``, which
``thelen simulate`` also prints on stderr).

The rule (a decision): in each muscle's column, the rate of row interval k
(its step over its duration, m/s) is compared with the median of the
rates' magnitudes of the :data:`NEIGHBOURS` intervals on each side of it.
Interval k is a jump when its rate is more than :data:`JUMP_RATIO` (10)
times that median **and** its step is more than :data:`JUMP_MIN_STEP`
(1e-6 m). Rates, not steps, because CMC's rows are unevenly spaced (from
microseconds to milliseconds apart); a median of six, not the two nearest
neighbours, so that a jump spread over two rows is still seen. Why 10:
on smooth motions sampled as OpenSim writes them the ratio stays below 3
(at most 2.6 on the three CMC trials of the tests, every muscle and row
but gait2354's jump), and a sampled smooth motion cannot go much higher
(at a turning point the middle interval's rate is the smallest, not the
largest); the jumps it is meant for are hundreds to thousands of times
(3,100 for that ``med_gas_l``). Why 1e-6 m: 100 times the 8 decimals
OpenSim writes, so rounding (a length that stays put but for its last
digit) never counts, while a micrometre over a microsecond is already a
speed of 1 m/s.
times. Why 1e-6 m: 100 times the 8 decimals OpenSim writes, so rounding
(a length that stays put but for its last digit) never counts, while a
micrometre over a microsecond is already a speed of 1 m/s.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

__all__ = ["find_jumps", "jump_note", "Jump", "JUMP_RATIO", "JUMP_MIN_STEP", "NEIGHBOURS"]

#: How many times the neighbouring intervals' (median) rate a jump's rate is, at least.
JUMP_RATIO = 10.0
#: The smallest step (m) between two rows that counts as a jump.
JUMP_MIN_STEP = 1e-6
#: The intervals on each side of one whose rates make the comparison.
NEIGHBOURS = 3


class Jump(NamedTuple):
    """The largest jump of one muscle: between rows ``row`` and ``row + 1`` (times ``t0``, ``t1``),
    ``step`` metres, ``ratio`` times its neighbours' median rate (inf where they stand still)."""

    muscle: str
    row: int
    t0: float
    t1: float
    step: float
    ratio: float


def find_jumps(t: np.ndarray, lengths: np.ndarray, names: Sequence[str]) -> list[Jump]:
    """The muscles whose lengths (N, K) at times ``t`` (K,) jump between two rows (module docstring),
    each with its largest jump, the largest first."""
    t = np.asarray(t, float)
    y = np.atleast_2d(np.asarray(lengths, float))
    if t.size < 3:
        return []
    h = np.diff(t)
    out: list[Jump] = []
    with np.errstate(all="ignore"):
        for i, name in enumerate(names):
            d = np.diff(y[i])
            rate = np.abs(d / h)
            if not np.isfinite(rate).all():
                continue
            padded = np.concatenate([np.full(NEIGHBOURS, np.nan), rate, np.full(NEIGHBOURS, np.nan)])
            windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * NEIGHBOURS + 1)
            around = np.delete(windows, NEIGHBOURS, axis=1)
            ref = np.nanmedian(around, axis=1)
            ratio = np.where(ref > 0, rate / ref, np.where(rate > 0, np.inf, 0.0))
            hit = (np.abs(d) > JUMP_MIN_STEP) & (ratio > JUMP_RATIO)
            if hit.any():
                k = int(np.argmax(np.where(hit, np.abs(d), -1.0)))
                out.append(Jump(name, k, float(t[k]), float(t[k + 1]), float(d[k]), float(ratio[k])))
    return sorted(out, key=lambda j: -abs(j.step))


def jump_note(what: str, jumps: Sequence[Jump], speed_arg: str) -> str:
    """The sentence of ``trial.assumed`` about ``jumps`` in the lengths of ``what`` (no speeds given)."""
    j = jumps[0]
    times = "inf" if not np.isfinite(j.ratio) else f"{j.ratio:.3g}"
    others = [x.muscle for x in jumps[1:]]
    also = ""
    if others:
        shown = ", ".join(others[:5]) + (f" and {len(others) - 5} more" if len(others) > 5 else "")
        also = f"; also {shown}"
    return (f"note: mtu_length: the lengths of {what} jump between two rows for {len(jumps)} muscle"
            f"{'s' if len(jumps) > 1 else ''}: {j.muscle} by {j.step * 1e3:+.3g} mm between t = {j.t0:.10g} and "
            f"{j.t1:.10g} s, {times} times the rate of the rows around it (a wrapping surface engaging?){also}. "
            f"With no {speed_arg} the natural cubic spline through the rows spreads a jump (speeds far off at the rows "
            f"around it, overshoot between them): give the lengthening speeds ({speed_arg}, e.g. OpenSim's MuscleAnalysis "
            "*_LengtheningSpeed.sto) to keep it inside its own interval.")
