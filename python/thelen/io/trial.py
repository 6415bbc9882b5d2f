"""A trial: a model's muscles with their excitations, muscle-tendon lengths
and initial state, aligned by muscle name, ready to simulate.

:func:`load_trial` is what ``thelen simulate`` does before it integrates,
as a library call::

    trial = thelen.io.load_trial("leg.osim", excitation="leg_controls.xml",
                                 mtu_length="leg_Length.sto", initial_state="leg_states.sto")
    result = trial.simulate(rtol=1e-8)      # a SimulationResult, result.names in trial.names
    df = result.to_pandas()                 # columns /forceset/NAME/QUANTITY, time index

Every input is matched to the muscles **by name**, never by position: a
column or control of a muscle may carry any of OpenSim's labels
(``soleus_r``, ``/forceset/soleus_r``, ``soleus_r.excitation``,
``/forceset/soleus_r/activation``, ``soleus_r|activation``...; see
:meth:`thelen.io.StoTable.muscle_label`), in any order. A muscle without its
column is a :class:`~thelen.errors.NameMismatchError` naming the muscle,
the labels tried and the names on both sides. Inputs without names (a
Signal or array with a row per muscle) are taken in the order of
``muscles=``, which must then be given. What the trial assumed (the
muscles, the formulation, the interpolation of each input, the span, the
output times, the initial state) is ``trial.assumed``, a list of sentences.

Inputs: ``excitation`` is a number (every muscle), a ControlSet ``.xml``
(``use_steps=true``: steps; else linear), a ``.sto``/``.mot`` table, a
:class:`~thelen.io.StoTable`, a pandas DataFrame (time index, a column per
muscle) or an xarray DataArray (dims time and muscle), interpolated
linearly, a dict ``{name: Signal or number}``, or a Signal. ``mtu_length``
(m): a number, a table in any of those forms (a natural cubic spline through
its rows; with ``mtu_speed``, the same rows' lengthening speeds, the
piecewise cubic Hermite interpolation instead), a dict of numbers, or a
Signal. ``initial_state``: a states table (``NAME.activation`` and
``NAME.fiber_length``, or 4.x ``/forceset/NAME/activation``...), read at t0
(linearly interpolated between two rows, which ``assumed`` says); without
it the activation is the excitation at t0 and the fiber isometric.

Times: ``t0``/``t1`` default to the span that every input covers (with
constants only: [0, 1] s); output times are the ``mtu_length`` table's rows
inside [t0, t1] plus t0 and t1 (with a constant length: every 1 ms), or
``dt`` a uniform grid, or ``t`` given. Times within ``TIME_TOL`` (1e-8 s)
are the same time (OpenSim writes 8 decimals).
"""

from __future__ import annotations

import math
from functools import partial
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError, UnknownMuscleError
from ..signal import Signal
from .align import (ARGUMENTS, TIME_TOL, _is_frame, _is_path, _listing, _mismatch, _unused, _where, by_name,
                    mtu_length_table, mtu_speed_rows, muscle_columns, name_index, read_table)
from .sto import StoTable

__all__ = ["Trial", "load_trial", "merge_results", "TIME_TOL", "DEFAULT_DT"]

#: The default output interval (s) when no muscle-tendon length table gives the times.
DEFAULT_DT = 1e-3


# -- excitations ---------------------------------------------------------------------------------------
def _check_range(where: str, values: np.ndarray, names: Sequence[str], times: np.ndarray | None, unit: bool) -> None:
    bad = ~np.isfinite(values) | ((values < 0) | (values > 1) if unit else False)
    if bad.any():
        idx = np.argwhere(bad)[0]
        i = int(idx[0])
        at = f" at t = {times[int(idx[1])]:g} s" if times is not None and values.ndim == 2 else ""
        must = "in [0, 1]" if unit else "finite"
        raise ValueError(f"{where}: excitation of {names[i]!r}{at} is {float(values[tuple(idx)])!r}, must be {must}")


def _stack_controls(where: str, sigs: list[Signal], names: Sequence[str], unit: bool) -> Signal:
    """One Signal with a muscle axis from per-muscle signals of one kind (constants join any kind)."""
    kinds = {s.kind for s in sigs if s.kind != "constant"}
    if not kinds:
        vals = np.array([float(np.asarray(s.values).reshape(-1)[0]) for s in sigs])
        _check_range(where, vals, names, None, unit)
        return Signal.constant(vals)
    kind = kinds.pop()
    ref = next(s for s in sigs if s.kind != "constant")
    ref_times = ref.times if ref.times is not None else np.zeros(0)  # (a non-constant signal has times)
    if all(s.times is None or (s.times.size == ref_times.size and np.array_equal(s.times, ref_times)) for s in sigs):
        times = ref_times
    else:
        # different nodes: re-express every control on the union of the nodes, inside the common span
        lo = max(s.span[0] for s in sigs if s.kind != "constant")
        hi = min(s.span[1] for s in sigs if s.kind != "constant")
        if not hi > lo:
            raise ValueError(f"{where}: the controls of the muscles have no common time span")
        times = np.unique(np.concatenate([s.times for s in sigs if s.times is not None]))
        times = times[(times >= lo) & (times <= hi)]
    rows = []
    for s in sigs:
        if s.kind == "constant":
            rows.append(np.full(times.size, float(np.asarray(s.values).reshape(-1)[0])))
        else:
            rows.append(np.asarray(s(times)).reshape(-1))  # exact for linear; for steps, node j's value on (t_j-1, t_j]
    vals = np.array(rows)
    _check_range(where, vals, names, times, unit)
    if kind == "cubic":
        raise ValueError(f"{where}: cubic excitations of several muscles on different knots cannot be stacked; "
                         "give them on the same times, or as linear or step signals")
    try:
        return (Signal.steps if kind == "steps" else Signal.linear)(times, vals)
    except ValueError as exc:
        raise ValueError(f"{where}: the controls on their common nodes: {exc}") from None


def _positional(x: Any, arg: str, names: Sequence[str], chosen: bool, assumed: list[str]) -> None:
    """Rows without names are taken in the order of ``muscles=``, which must then be given."""
    if len(names) > 1 and not chosen:
        raise ValueError(f"{arg}: {len(names)} rows without muscle names; give them by name (a dict, a DataFrame, a "
                         "table), or give muscles=[...] in the order of the rows")
    assumed.append(f"{arg}: its {len(names)} rows taken in the order of muscles=: {_listing(names)}.")


# -- times -----------------------------------------------------------------------------------------------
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


def _hermite(times: np.ndarray, values: np.ndarray, slopes: np.ndarray, arg: Mapping[str, str]) -> Signal:
    """The piecewise cubic Hermite interpolation of (N, K) values with (N, K) slopes: on each
    interval the cubic with the two samples' values and slopes (C1; no ringing across a jump
    or kink of the samples, unlike a spline). A piecewise cubic for the core (kind "cubic")."""
    t = np.asarray(times, float)
    y = np.atleast_2d(np.asarray(values, float))
    d = np.atleast_2d(np.asarray(slopes, float))
    coef = np.empty((y.shape[0], t.size - 1, 4))
    with np.errstate(all="ignore"):  # huge values: refused below, without NumPy warnings
        h = np.diff(t)
        dy = np.diff(y, axis=1) / h
        coef[:, :, 0] = y[:, :-1]
        coef[:, :, 1] = d[:, :-1]
        coef[:, :, 2] = (3.0 * dy - 2.0 * d[:, :-1] - d[:, 1:]) / h
        coef[:, :, 3] = (d[:, :-1] + d[:, 1:] - 2.0 * dy) / h**2
    if not np.isfinite(coef).all():
        i = int(np.argwhere(~np.isfinite(coef).all(axis=2))[0][1])
        raise ValueError(f"{arg['mtu_length']} with {arg['mtu_speed']}: the cubic on [{float(t[i])!r}, {float(t[i + 1])!r}] s "
                         "overflows (lengths or speeds too large for the spacing of the rows)")
    return Signal("cubic", t, np.asarray(values, float), coef)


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


# -- the trial -----------------------------------------------------------------------------------------------
class Trial:
    """A model's muscles with their inputs aligned by name (made by :func:`load_trial`).

    Attributes
    ----------
    model : OsimModel
        The model read.
    names : list[str]
        The muscles simulated, in order (every result's rows follow it).
    formulation : dict[str, tuple[str, str]]
        Muscle -> (formulation, why).
    t : ndarray
        The output times, s; ``t0``, ``t1`` its ends.
    groups : list[tuple[ndarray, params, Signal, Signal]]
        The batches: (indices into ``names``, stacked parameters, excitation,
        muscle-tendon length). One per formulation (and per kind of control
        when a ControlSet mixes step and linear controls).
    initial_activation, initial_fiber_length : ndarray (N,)
        The state at t0.
    initial_state : str
        Where it comes from (a row of a states file, interpolated, or the
        excitation and the isometric fiber length).
    sources : dict[str, str]
        What each input was (a file's path, a value, "DataFrame"...).
    assumed : list[str]
        What was assumed, one sentence each.
    outputs : tuple[str, ...] or None
        The quantities :meth:`simulate` returns by default (None: all).
    """

    def __init__(self, model, names, formulation, t, groups, initial_activation, initial_fiber_length, initial_state,
                 sources, assumed, outputs=None) -> None:
        self.model = model
        self.names = list(names)
        self.formulation = dict(formulation)
        self.t = t
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.groups = groups
        self.initial_activation = initial_activation
        self.initial_fiber_length = initial_fiber_length
        self.initial_state = initial_state
        self.sources = dict(sources)
        self.assumed = list(assumed)
        self.outputs = outputs

    def __repr__(self) -> str:
        forms = sorted({f for f, _ in self.formulation.values()})
        return (f"Trial({len(self.names)} muscle(s) of {self.model.path.name} [{_listing(self.names, 5)}] "
                f"({', '.join(forms)}), {self.t.size} output times in [{self.t0:g}, {self.t1:g}] s)")

    def formulation_text(self) -> str:
        """``opensim4 (why)`` when every muscle has one formulation, else ``NAME: formulation (why); ...``."""
        forms = self.formulation
        if len(set(forms.values())) == 1:
            return "{} ({})".format(*next(iter(forms.values())))
        return "; ".join(f"{nm}: {f} ({why})" for nm, (f, why) in forms.items())

    def batches(self, size: int | None = None) -> list[tuple[np.ndarray, Any, Signal, Signal]]:
        """The groups, each split into batches of at most ``size`` muscles (default: whole groups).
        Each muscle is its own adaptive solve: it gets the same numbers in any batch."""
        out = []
        for idx, params, exc, mtu in self.groups:
            if size is None or idx.size <= size:
                out.append((idx, params, exc, mtu))
                continue
            for s in range(0, idx.size, size):
                sel = np.arange(s, min(s + size, idx.size))
                out.append((idx[sel], _take(params, sel), _rows(exc, sel), _rows(mtu, sel)))
        return out

    def simulate(self, rtol: float = 1e-8, atol: float | None = None, *, outputs: Sequence[str] | None = None,
                 threads: int | None = None, h_max: float | None = None, max_steps: int = 1_000_000, events: bool = True,
                 on_failure: str = "raise", progress: Callable[[float, float], None] | None = None,
                 batch_size: int | None = None):
        """Simulate every muscle of the trial: a SimulationResult with ``names``, rows in the trial's order.

        ``outputs`` (default: the trial's, else all) and the other options are
        :func:`thelen.simulate`'s. A trial with muscles of both formulations
        runs one batch per formulation; the merged result holds the
        quantities of both, NaN for a muscle whose formulation lacks one
        (``result.formulations`` says which is which). ``progress(done,
        total)`` is called in muscle-seconds after each batch (of at most
        ``batch_size`` muscles; the numbers do not depend on the batches).
        """
        from ..errors import SimulationError
        from ..simulation import simulate as run

        outputs = self.outputs if outputs is None else outputs
        if isinstance(outputs, str):
            outputs = [outputs]
        if outputs is not None:
            every = set().union(*(SIM_OUTPUTS_OF[p.formulation] for _, p, _, _ in self.groups))
            unknown = [k for k in outputs if k not in every]
            if unknown:
                raise ValueError(f"outputs: {unknown} are not quantities of this trial's simulation; they are "
                                 f"{', '.join(k for k in _all_outputs(self) if k in every)}")
        span = self.t1 - self.t0
        total = span * len(self.names)
        done = 0.0
        parts = []
        if progress is not None:
            progress(0.0, total)
        for idx, params, exc, mtu in self.batches(batch_size):
            want = None if outputs is None else [k for k in outputs if k in SIM_OUTPUTS_OF[params.formulation]]
            r = run(params, self.t, exc, mtu, self.initial_activation[idx], self.initial_fiber_length[idx], rtol, atol,
                    h_max=h_max, max_steps=max_steps, events=events, threads=threads, on_failure="return",
                    names=[self.names[i] for i in idx], outputs=want)
            parts.append((idx, r))
            done += span * idx.size
            if progress is not None:
                progress(done, total)
        result = merge_results(parts, self.t, self.names)
        if on_failure not in ("raise", "return"):
            raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
        if on_failure == "raise" and not result.success:
            bad = [(self.names[i], s) for i, s in enumerate(result.status) if s != "success"]
            lines = "; ".join(f"{n}: {s}" for n, s in bad[:5])
            more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
            err = SimulationError(f"simulation failed for {len(bad)} of {len(self.names)} muscle(s): {lines}{more}")
            err.result = result
            raise err
        return result


def _all_outputs(trial: Trial) -> list[str]:
    seen: dict[str, None] = {}
    for _, p, _, _ in trial.groups:
        seen.update(dict.fromkeys(SIM_OUTPUTS_OF[p.formulation]))
    return list(seen)


def _take(params, sel: np.ndarray):
    return type(params)(**{k: np.asarray(v)[sel] for k, v in params.arrays().items()})


def _rows(sig: Signal, sel: np.ndarray) -> Signal:
    if sig.n_muscles is None:
        return sig
    if sig.kind == "constant":
        return Signal("constant", None, np.asarray(sig.values)[sel], sig.coef[sel])
    return Signal(sig.kind, sig.times, np.asarray(sig.values)[sel], sig.coef[sel])


def merge_results(parts, t: np.ndarray, names: Sequence[str]):
    """One SimulationResult from the results of groups of muscles (rows in the order of ``names``):
    the quantities of every part, NaN for the muscles of a part without one."""
    from ..simulation import SimulationResult

    if len(parts) == 1 and len(parts[0][0]) == len(names) and np.array_equal(parts[0][0], np.arange(len(names))):
        return parts[0][1]
    n = len(names)
    keys: dict[str, None] = {}
    for _, r in parts:
        keys.update(dict.fromkeys(r.keys()))
    data = {k: np.full((n, t.size), np.nan) for k in keys}
    stats = {k: np.zeros(n, dtype=np.int64) for k in parts[0][1].stats}
    status = [""] * n
    forms = [""] * n
    for idx, r in parts:
        for k in r.keys():
            data[k][idx] = r[k]
        for k in stats:
            stats[k][idx] = r.stats[k]
        for j, i in enumerate(idx):
            status[i] = r.status[j]
            forms[i] = r.formulations[j]
    return SimulationResult(t, data, stats, status, False, list(names), tuple(forms))


from ..simulation import SIM_OUTPUTS_OF  # noqa: E402  (after the definitions: simulation imports nothing of io)


def load_trial(
    model: Any,
    excitation: Any,
    mtu_length: Any,
    initial_state: Any = None,
    *,
    mtu_speed: Any = None,
    muscles: Sequence[str] | str | None = None,
    formulation: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
    dt: float | None = None,
    t: Any = None,
    outputs: Sequence[str] | None = None,
    argument_names: Mapping[str, str] | None = None,
) -> Trial:
    """Read and align a trial: see the module docstring for the inputs and what is assumed.

    ``model``: a ``.osim`` path or an :class:`OsimModel`; ``muscles``: the
    muscles to simulate (default: every Thelen muscle of the model, in file
    order); ``formulation``: read every muscle as ``"opensim2"`` or
    ``"opensim4"`` (default: by element and file version). ``outputs``: the
    quantities :meth:`Trial.simulate` returns by default (the memory of the
    result is checked against them before any work). ``argument_names``
    renames the arguments in messages (``{"excitation": "--excitation"}``).

    Raises NameMismatchError (a muscle without its column or control: the
    names on both sides), FileFormatError (a malformed file, times that do
    not cover the span), UnknownMuscleError, ValueError (a value out of its
    range), MemoryError (a result beyond the memory limit), before any
    simulation.
    """
    arg = {**ARGUMENTS, **(argument_names or {})}
    c = _Context(_model(model, formulation, arg), arg)
    c.choose(muscles)
    outputs = _check_outputs(c, outputs)
    groups = _excitations(c, excitation)
    mtu_of, mtu_table = _lengths(c, mtu_length, mtu_speed)
    t_out, final = _times(c, groups, mtu_of, mtu_table, t0, t1, dt, t, outputs)
    a0, l0, how = _start(c, initial_state, final, float(t_out[0]))
    return Trial(c.m, c.names, c.forms, t_out, final, a0, l0, how, c.sources, c.assumed,
                 None if outputs is None else tuple(outputs))


class _Context:
    """What the steps of load_trial share: the model, the muscles, the argument names, what was assumed."""

    def __init__(self, m, arg: Mapping[str, str]) -> None:
        self.m, self.arg = m, arg
        self.assumed: list[str] = []
        self.sources: dict[str, str] = {}
        self.exc_where = ""  # where the excitations came from (for messages): set by _excitations

    def choose(self, muscles: Sequence[str] | str | None) -> None:
        """The muscles (default: all, in file order), their formulations, and the sentences about them."""
        m, arg, assumed = self.m, self.arg, self.assumed
        chosen = muscles is not None and len(muscles) > 0
        if isinstance(muscles, str):
            muscles = [muscles]
        names = list(muscles) if chosen and muscles is not None else m.names
        for nm in names:
            m[nm]  # UnknownMuscleError naming the model and the available muscles
        dup = next((nm for nm in names if names.count(nm) > 1), None)
        if dup is not None:
            raise ValueError(f"{arg['muscles']} {dup!r} is given twice")
        if not chosen:
            assumed.append(f"muscles: all {len(names)} Thelen 2003 muscles of {m.path.name}, in file order.")
        n = len(names)
        forms = {nm: m.formulation[nm] for nm in names}
        by_form: dict[str, list[int]] = {}
        for i, nm in enumerate(names):
            by_form.setdefault(m[nm].formulation, []).append(i)
        for f, idx in by_form.items():
            whys = sorted({forms[names[i]][1] for i in idx})
            who = f"all {len(idx)} muscles" if len(idx) == n else f"{len(idx)} muscles ({_listing([names[i] for i in idx], 4)})"
            assumed.append(f"formulation: {f} for {who} ({'; '.join(whys)}).")
        if any(m.assumed.get(nm) for nm in names):
            k = sum(1 for nm in names if m.assumed.get(nm))
            assumed.append(f"parameters: {k} muscle(s) have values the model file does not give (defaults; see "
                           "OsimModel.assumed and assumed_reason).")

        self.names, self.chosen, self.forms, self.by_form, self.n = names, chosen, forms, by_form, n


def _model(model: Any, formulation: str | None, arg: Mapping[str, str]):
    """The OsimModel of a path (read as ``formulation``) or the model itself; it must have Thelen muscles."""
    from .osim import OsimModel, read_osim

    if isinstance(model, OsimModel):
        if formulation is not None:
            raise ValueError(f"{arg['model']}: formulation= needs a model file (read_osim(path, formulation=...)), "
                             "not an OsimModel")
        m = model
    elif _is_path(model):
        p = Path(model)
        if not p.exists():
            raise FileFormatError(f"{p}: no such file (the model)")
        if p.is_dir():
            raise FileFormatError(f"{p}: is a directory, expected a file (the model)")
        m = read_osim(p, formulation=formulation)
    else:
        raise TypeError(f"{arg['model']}: expected a .osim path or an OsimModel, got {type(model).__name__}")
    if not m.muscles:
        others = ", ".join(f"{n} ({tp})" for n, tp in m.skipped[:8]) or "no forces"
        raise FileFormatError(f"{m.path}: the model has no Thelen2003Muscle (it has {others})")
    if not m.muscles:
        others = ", ".join(f"{n} ({tp})" for n, tp in m.skipped[:8]) or "no forces"
        raise FileFormatError(f"{m.path}: the model has no Thelen2003Muscle (it has {others})")
    return m


def _check_outputs(c: _Context, outputs: Sequence[str] | str | None) -> list[str] | None:
    """The outputs asked for, each a quantity of one of the trial's formulations."""
    arg, by_form = c.arg, c.by_form
    if outputs is not None:
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        every = list(dict.fromkeys(q for f in by_form for q in SIM_OUTPUTS_OF[f]))
        unknown = [q for q in outputs if q not in every]
        if unknown or not outputs:
            raise ValueError(f"{arg['outputs']}: {', '.join(map(str, unknown)) or 'no quantity'} "
                             f"{'is not a quantity' if len(unknown) == 1 else 'are not quantities'} of the simulation; "
                             f"they are {', '.join(every)}")

    return outputs


def _excitations(c: _Context, excitation: Any) -> list[tuple[np.ndarray, Any, Signal]]:
    """[(indices, params, Signal)]: one batch per formulation and kind of control; (the input's name)."""
    from .controls import control_name, read_controls

    m, arg, names, by_form, chosen, assumed, sources = c.m, c.arg, c.names, c.by_form, c.chosen, c.assumed, c.sources
    groups: list[tuple[np.ndarray, Any, Signal]] = []
    exc_where = arg["excitation"]
    exc_kind = None
    controls: Mapping[str, Any] | None = None
    exc_table: StoTable | None = None
    if _is_path(excitation) and Path(excitation).suffix.lower() == ".xml":
        p = Path(excitation)
        if not p.exists():
            raise FileFormatError(f"{p}: no such file (the excitations)")
        if p.is_dir():
            raise FileFormatError(f"{p}: is a directory, expected a file (the excitations)")
        controls, exc_where, exc_kind = read_controls(p), str(p), "controls"
        sources["excitation"] = str(p)
    elif isinstance(excitation, Mapping):
        controls, exc_where, exc_kind = excitation, f"{arg['excitation']} (a dict)", "dict"
        sources["excitation"] = "a dict of signals"
    elif _is_path(excitation) or isinstance(excitation, StoTable) or _is_frame(excitation):
        exc_table = read_table(excitation, "the excitations")
        exc_where, exc_kind = _where(exc_table), "table"
        sources["excitation"] = str(exc_table.path) if exc_table.path is not None else type(excitation).__name__
    if controls is not None:
        if exc_kind == "controls":
            sig_of = []
            for nm in names:
                try:
                    sig_of.append(controls[control_name(controls, nm)])
                except UnknownMuscleError as exc:
                    raise _mismatch(exc_where, FileFormatError(f"{exc_where}: {exc}"), names, list(controls),
                                    "its controls") from None
            used = [control_name(controls, nm) for nm in names]
        else:
            vals = by_name(exc_where, controls, names, "excitation")
            sig_of = [v if isinstance(v, Signal) else Signal.constant(v) for v in vals]
            used = []
        kinds = sorted({s.kind for s in sig_of if s.kind != "constant"})
        if exc_kind == "controls":
            extra = _unused(list(controls), used)
            how = {"steps": "step functions (use_steps=true)", "linear": "linear between nodes"}
            assumed.append(f"excitation: the controls of {Path(exc_where).name}, "
                           + (", ".join(how.get(k, k) for k in kinds) if kinds else "constants")
                           + (f"; {len(extra)} not used (no muscle of the trial): {_listing(extra, 6)}" if extra else "")
                           + ".")
        for f, idx_list in by_form.items():
            fidx = np.array(idx_list)
            sigs = [sig_of[i] for i in fidx]
            sub_kinds = sorted({s.kind for s in sigs if s.kind != "constant"})
            if len(sub_kinds) <= 1:
                sub = [(np.arange(fidx.size), sigs)]
            else:
                sub = []
                for kind in sub_kinds:  # constants join the first group
                    sel = np.array([j for j, s in enumerate(sigs) if s.kind == kind or (s.kind == "constant" and not sub)])
                    sub.append((sel, [sigs[j] for j in sel]))
            for sel, ss in sub:
                gi = fidx[sel]
                groups.append((gi, m.params([names[i] for i in gi]),
                               _stack_controls(exc_where, ss, [names[i] for i in gi], f == "opensim2")))
    elif exc_table is not None:
        cols, labels = muscle_columns(exc_table, names, "excitation")
        if exc_table.time.size < 2:
            raise FileFormatError(f"{exc_where}: needs at least 2 rows, has {exc_table.time.size}")
        extra = _unused(exc_table.labels, labels)
        assumed.append(f"excitation: the columns of {Path(exc_where).name if exc_table.path else exc_where}, "
                       "interpolated linearly between rows"
                       + (f"; {len(extra)} not used (no muscle of the trial): {_listing(extra, 6)}" if extra else "") + ".")
        for f, idx_list in by_form.items():
            fidx = np.array(idx_list)
            _check_range(exc_where, cols[fidx], [names[i] for i in fidx], exc_table.time, f == "opensim2")
            try:
                sig = Signal.linear(exc_table.time, cols[fidx])
            except ValueError as exc:
                raise ValueError(f"{exc_where}: the excitations: {exc}") from None
            groups.append((fidx, m.params([names[i] for i in fidx]), sig))
    else:
        value = _scalar(excitation)
        if value is not None and not (0 <= value <= 1 if "opensim2" in by_form else math.isfinite(value)):
            raise ValueError(f"{arg['excitation']} must be {'in [0, 1]' if 'opensim2' in by_form else 'finite'}, got {value:g}")
        sig = _signal_input(excitation, arg["excitation"], names, chosen, assumed)
        if sig.kind == "constant" and sig.n_muscles is None:
            sources["excitation"] = f"{float(np.asarray(sig.values).reshape(-1)[0]):g}"
            assumed.append(f"excitation: {sources['excitation']} for every muscle, constant.")
        else:
            sources["excitation"] = "a Signal" if isinstance(excitation, Signal) else "an array"
        for f, idx_list in by_form.items():
            fidx = np.array(idx_list)
            sub_sig = _rows(sig, fidx)
            v = np.asarray(sub_sig.values)
            unit = f == "opensim2"
            if not (np.isfinite(v).all() and (not unit or ((v >= 0) & (v <= 1)).all())):
                if sig.kind == "constant" and sig.n_muscles is None:
                    raise ValueError(f"{arg['excitation']} must be {'in [0, 1]' if unit else 'finite'}, got {float(v.reshape(-1)[0]):g}")
                if sub_sig.n_muscles is None:  # one signal shared by every muscle
                    _check_range(arg["excitation"], v.reshape(1, -1), ["every muscle"], sub_sig.times, unit)
                _check_range(arg["excitation"], v, [names[i] for i in fidx], sub_sig.times, unit)
            groups.append((fidx, m.params([names[i] for i in fidx]), sub_sig))

    c.exc_where = exc_where
    return groups


def _lengths(c: _Context, mtu_length: Any, mtu_speed: Any):
    """(mtu_of(indices[, times]) -> the Signal of those muscles, the length table or None)."""
    arg, names, chosen, assumed, sources = c.arg, c.names, c.chosen, c.assumed, c.sources
    mtu_table = None
    speeds = None
    mtu_cols = None
    if _is_path(mtu_length) or isinstance(mtu_length, StoTable) or _is_frame(mtu_length):
        mtu_table, mtu_cols = mtu_length_table(mtu_length, names, arg["mtu_length"])
        sources["mtu_length"] = str(mtu_table.path) if mtu_table.path is not None else type(mtu_length).__name__
        what = Path(_where(mtu_table)).name if mtu_table.path is not None else _where(mtu_table)
        if mtu_speed is None:
            assumed.append(f"mtu_length: a natural cubic spline through the rows of {what} (its derivative is the mtu_speed).")

            def mtu_of(idx, times=mtu_table.time):
                try:
                    return Signal.cubic(times, mtu_cols[idx])
                except ValueError as exc:
                    raise ValueError(f"{_where(mtu_table)}: the muscle-tendon lengths: {exc}") from None
        else:
            speeds = mtu_speed_rows(mtu_speed, names, mtu_table, arg)
            if np.ndim(speeds) == 0:
                raise ValueError(f"{arg['mtu_speed']} must be a table (the speeds at the rows of {arg['mtu_length']}), not a value")
            sources["mtu_speed"] = str(mtu_speed) if _is_path(mtu_speed) else type(mtu_speed).__name__
            assumed.append(f"mtu_length: the piecewise cubic Hermite interpolation of the lengths of {what} and the "
                           "speeds of mtu_speed at the same rows.")
            mtu_of = lambda idx, times=mtu_table.time: _hermite(times, mtu_cols[idx], speeds[idx], arg)  # noqa: E731
    else:
        if mtu_speed is not None:
            raise ValueError(f"{arg['mtu_speed']} needs a {arg['mtu_length']} table (a constant length has speed 0)")
        if isinstance(mtu_length, Mapping):
            vals = by_name(f"{arg['mtu_length']} (a dict)", mtu_length, names, None, "length")
            if all(not isinstance(v, Signal) for v in vals):
                msig = Signal.constant(np.array([float(v) for v in vals]))
            elif all(isinstance(v, Signal) and v.kind == vals[0].kind and v.times is not None
                     and np.array_equal(v.times, vals[0].times) for v in vals):
                msig = getattr(Signal, vals[0].kind)(vals[0].times, np.array([np.asarray(v.values).reshape(-1) for v in vals]))
            else:
                raise ValueError(f"{arg['mtu_length']}: a dict of lengths must hold numbers, or Signals of one kind on the "
                                 "same times (give a table otherwise)")
            sources["mtu_length"] = "a dict"
        else:
            value = _scalar(mtu_length)
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{arg['mtu_length']} must be a finite number > 0 m, got {value:g}")
            msig = _signal_input(mtu_length, arg["mtu_length"], names, chosen, assumed)
            sources["mtu_length"] = "a Signal" if isinstance(mtu_length, Signal) else "a value"
        v = np.asarray(msig.values)
        if not (np.isfinite(v).all() and (v > 0).all()):
            if msig.kind == "constant" and msig.n_muscles is None:
                raise ValueError(f"{arg['mtu_length']} must be a finite number > 0 m, got {float(v.reshape(-1)[0]):g}")
            i = int(np.argmax(~(np.isfinite(v) & (v > 0)).reshape(-1)))
            raise ValueError(f"{arg['mtu_length']}: values must be finite and > 0 m, got {float(v.reshape(-1)[i])!r}")
        if msig.kind == "constant" and msig.n_muscles is None:
            sources["mtu_length"] = f"{float(v.reshape(-1)[0]):g}"
            assumed.append(f"mtu_length: {sources['mtu_length']} m for every muscle, constant (speed 0).")
        mtu_of = lambda idx, times=None: _rows(msig, idx)  # noqa: E731

    return mtu_of, mtu_table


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


def _start(c: _Context, initial_state: Any, final, t0: float) -> tuple[np.ndarray, np.ndarray, str]:
    """(activation, fiber length, where they come from) at t0."""
    from ..errors import EquilibriumError
    from ..simulation import equilibrium_fiber_length

    names, forms, n, assumed, sources = c.names, c.forms, c.n, c.assumed, c.sources
    if initial_state is not None:
        a0, l0, how = _initial_state(initial_state, names, t0, [forms[nm][0] == "opensim2" for nm in names])
        sources["initial_state"] = how
        assumed.append(f"initial state: {how}.")
    else:
        a0 = np.empty(n)
        l0 = np.empty(n)
        for idx, pg, sig, mt in final:
            a0[idx] = np.broadcast_to(np.asarray(sig(t0), dtype=float).reshape(-1), (idx.size,))
            lmt0 = np.broadcast_to(np.asarray(mt(t0), dtype=float).reshape(-1), (idx.size,))
            try:
                l0[idx] = np.asarray(equilibrium_fiber_length(pg, a0[idx], lmt0), dtype=float)
            except EquilibriumError as exc:
                raise EquilibriumError(f"initial fiber length at t0 = {t0:g} s: {name_index(exc, [names[i] for i in idx])}") from None
        how = "activation = excitation at t0, fiber length = isometric equilibrium"
        assumed.append(f"initial state: {how}.")
    return a0, l0, how




def _n_outputs(groups, outputs) -> int:
    per = [len(SIM_OUTPUTS_OF[p.formulation]) for _, p, _ in groups] or [len(SIM_OUTPUTS_OF["opensim2"])]
    if outputs is None:
        return max(per)
    if isinstance(outputs, str):
        outputs = [outputs]
    return len({"activation", "fiber_length", *outputs})


def _scalar(x: Any) -> float | None:
    """The value of a real number (not a bool), else None."""
    if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)):
        try:
            return float(x)
        except OverflowError:
            return math.inf
    return None


def _signal_input(x: Any, arg: str, names: Sequence[str], chosen: bool, assumed: list[str]) -> Signal:
    """A Signal from a number, a Signal, or an (N,) array of per-muscle constants."""
    if isinstance(x, bool) or x is None:
        raise TypeError(f"{arg}: expected a number, a file, a table, a dict or a Signal, got {x!r}")
    if isinstance(x, Signal):
        sig = x
    else:
        from .._numeric import real_array

        arr = real_array(arg, x, "a number, an (N,) array of one value per muscle, a file, a table, a dict or a Signal")
        if arr.ndim > 1:
            raise ValueError(f"{arg}: an array of shape {arr.shape} has no times; give a Signal, a table or a DataFrame")
        bad = ~np.isfinite(arr)
        if arr.ndim == 0:
            return Signal.constant(float(arr))
        if bad.any():
            raise ValueError(f"{arg}: values must be finite, got {float(arr[np.argmax(bad)])!r} at index {int(np.argmax(bad))}")
        sig = Signal.constant(arr)
    rows = sig.n_muscles
    if rows is None:
        return sig
    if rows == 1 and len(names) != 1:
        return sig.row(0)  # one row: shared by every muscle
    if rows != len(names):
        raise ValueError(f"{arg}: has {rows} rows, but the trial has {len(names)} muscles ({_listing(names)})")
    if len(names) > 1:
        _positional(x, arg, names, chosen, assumed)
    return sig


def _initial_state(source: Any, names: Sequence[str], t0: float, unit: Sequence[bool]) -> tuple[np.ndarray, np.ndarray, str]:
    """Activation and fiber length per muscle at t0 from a states table (exact row, else linear interpolation)."""
    table = read_table(source, "the initial states")
    a, _ = muscle_columns(table, names, "activation")
    lm, _ = muscle_columns(table, names, "fiber_length")
    t = table.time
    where = _where(table)
    if not (t[0] - TIME_TOL <= t0 <= t[-1] + TIME_TOL):
        raise FileFormatError(f"{where}: its times [{t[0]:g}, {t[-1]:g}] s do not include the start time t0 = {t0:g} s")
    k = int(np.argmin(np.abs(t - t0)))
    if abs(t[k] - t0) <= TIME_TOL:
        a0, l0 = a[:, k], lm[:, k]
        how = f"row t = {t[k]:.9g} s of {where}"
    else:
        j = int(np.searchsorted(t, t0)) - 1
        w = (t0 - t[j]) / (t[j + 1] - t[j])
        a0 = (1 - w) * a[:, j] + w * a[:, j + 1]
        l0 = (1 - w) * lm[:, j] + w * lm[:, j + 1]
        how = f"{where}, interpolated linearly between rows t = {t[j]:.9g} and {t[j + 1]:.9g} s"
    for i, nm in enumerate(names):
        if not (np.isfinite(a0[i]) and (0 <= a0[i] <= 1 or not unit[i])):
            must = "in [0, 1]" if unit[i] else "finite"
            raise ValueError(f"{where}: activation of {nm!r} at t0 = {t0:g} s is {float(a0[i])!r}, must be {must}")
        if not (np.isfinite(l0[i]) and l0[i] > 0):
            raise ValueError(f"{where}: fiber length of {nm!r} at t0 = {t0:g} s is {float(l0[i])!r}, must be > 0 m")
    return np.ascontiguousarray(a0, float), np.ascontiguousarray(l0, float), how
