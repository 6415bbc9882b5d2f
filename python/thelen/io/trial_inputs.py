"""The inputs of a trial, read and aligned by muscle name for :func:`thelen.io.load_trial`: the
excitations (a ControlSet, a table, a dict, a Signal or a number), the muscle-tendon lengths (a table, a
dict, a Signal or a number; with speeds, Hermite) and the state at t0 (a states table, or the excitation
and the isometric fiber). What each form means and what is assumed: ``thelen.io.trial``'s module docstring.

Each reader takes load_trial's ``_Context`` (the model, the muscles, the argument names), adds what it
assumed to ``c.assumed`` and what the input was to ``c.sources``, and raises the typed errors that name
the input and the muscle. A sentence of ``c.assumed`` that begins with ``"note: "`` deserves the user's
look (a lengths table that jumps between rows with no speeds given, ``thelen.io.jumps``): ``thelen
simulate`` also prints it on stderr.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError, UnknownMuscleError
from ..signal import Signal
from .align import (TIME_TOL, _is_frame, _is_path, _listing, _mismatch, _setting, _unused, _where, by_name,
                    mtu_length_table, mtu_speed_rows, muscle_columns, name_index, read_table)
from .jumps import find_jumps, jump_note
from .sto import StoTable

if TYPE_CHECKING:
    from .trial import _Context


# -- a value, an array or a Signal without names ----------------------------------------------------------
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


def _positional(x: Any, arg: str, names: Sequence[str], chosen: bool, assumed: list[str]) -> None:
    """Rows without names are taken in the order of ``muscles=``, which must then be given."""
    if len(names) > 1 and not chosen:
        raise ValueError(f"{arg}: {len(names)} rows without muscle names; give them by name (a dict, a DataFrame, a "
                         "table), or give muscles=[...] in the order of the rows")
    assumed.append(f"{arg}: its {len(names)} rows taken in the order of muscles=: {_listing(names)}.")


def _rows(sig: Signal, sel: np.ndarray) -> Signal:
    if sig.n_muscles is None:
        return sig
    if sig.kind == "constant":
        return Signal("constant", None, np.asarray(sig.values)[sel], sig.coef[sel])
    return Signal(sig.kind, sig.times, np.asarray(sig.values)[sel], sig.coef[sel])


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
        c.exc_file = p
    elif isinstance(excitation, Mapping):
        controls, exc_where, exc_kind = excitation, f"{arg['excitation']} (a dict)", "dict"
        sources["excitation"] = "a dict of signals"
    elif _is_path(excitation) or isinstance(excitation, StoTable) or _is_frame(excitation):
        exc_table = c.exc_table = read_table(excitation, "the excitations")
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


# -- muscle-tendon lengths -------------------------------------------------------------------------------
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
            jumps = find_jumps(mtu_table.time, mtu_cols, names)
            if jumps:
                assumed.append(jump_note(what, jumps, arg["mtu_speed"]))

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


# -- the state at t0 ---------------------------------------------------------------------------------------
#: The values of load_trial's ``start`` (docs/trials.md).
STARTS = ("opensim", "equilibrium", "states")
_CLAMPED = ("opensim3", "opensim3.0")  # OpenSim 3.x writes the clamped activation into the state at t0


def _start_kind(c: _Context, start: Any, initial_state: Any) -> str:
    """The start asked for (default: ``states`` with a states file, else ``opensim``); typed errors naming it."""
    from ..errors import InputError

    arg = c.arg
    if start is None:
        return "opensim" if initial_state is None else "states"
    if not isinstance(start, str) or start not in STARTS:
        raise InputError(f"{arg['start']} must be one of {', '.join(STARTS)}, got {start!r}", field="start",
                         expected=" | ".join(STARTS))
    if start == "states" and initial_state is None:
        raise InputError(f"{_setting(arg, 'start', 'states')} reads the state at t0 from a states file: give "
                         f"{arg['initial_state']} too", field="start", expected=f"with {arg['initial_state']}")
    if start != "states" and initial_state is not None:
        raise InputError(f"{_setting(arg, 'start', start)} computes the state at t0, and {arg['initial_state']} gives it: "
                         f"give one (with {arg['initial_state']}, the start is the states file's)", field="start",
                         expected=f"states with {arg['initial_state']}")
    return start


def _start(c: _Context, initial_state: Any, final, t0: float, start: Any = None) -> tuple[np.ndarray, np.ndarray, str]:
    """(activation, fiber length, where they come from) at t0, as ``start`` says (see :func:`_start_kind`)."""
    names, forms, n, assumed, sources = c.names, c.forms, c.n, c.assumed, c.sources
    kind = _start_kind(c, start, initial_state)
    c.start = kind
    if kind == "states":
        a0, l0, how, c.state_table = _initial_state(initial_state, names, t0, [forms[nm][0] == "opensim2" for nm in names])
        sources["initial_state"] = how
        assumed.append(f"initial state: {how}.")
        return a0, l0, how
    a0 = np.empty(n)
    l0 = np.empty(n)
    seen: dict[str, None] = {}
    for idx, pg, sig, mt in final:
        f = pg.formulation
        seen[f] = None
        u0 = np.broadcast_to(np.asarray(sig(t0), dtype=float).reshape(-1), (idx.size,))
        lmt0 = np.broadcast_to(np.asarray(mt(t0), dtype=float).reshape(-1), (idx.size,))
        if kind == "opensim" and f != "opensim2":
            a0[idx] = np.clip(u0, np.asarray(pg.minimum_activation, dtype=float), 1.0) if f in _CLAMPED else u0
            v0 = np.broadcast_to(np.asarray(mt.derivative(t0), dtype=float).reshape(-1), (idx.size,))
            l0[idx] = _fiber_at_t0(c, pg, a0[idx], lmt0, v0, [names[i] for i in idx], t0, "opensim")
        else:  # OpenSim 2.x's computeIsometricForce solves thelen's isometric equation (docs/trials.md)
            a0[idx] = u0
            l0[idx] = _fiber_at_t0(c, pg, a0[idx], lmt0, None, [names[i] for i in idx], t0, "exact")
    if kind == "equilibrium":
        how = "activation = excitation at t0, fiber length = thelen's exact isometric equilibrium (start equilibrium)"
    else:
        parts = {"opensim2": "opensim2: activation = excitation at t0, fiber length = the isometric equilibrium "
                             "(OpenSim 2.x's computeIsometricForce)",
                 "opensim4": "opensim4: activation = excitation at t0, fiber length = OpenSim 4.6's "
                             "computeInitialFiberEquilibrium at the muscle-tendon length and speed at t0"}
        for f in _CLAMPED:
            parts[f] = (f"{f}: activation = excitation at t0 clamped to [minimum_activation, 1] (OpenSim 3.x writes it "
                        "back), fiber length = OpenSim 3.x's computeInitialFiberEquilibrium at the muscle-tendon length "
                        "and speed at t0")
        how = "OpenSim's initialisation at t0 (start opensim): " + "; ".join(parts[f] for f in seen)
    sources["initial_state"] = how
    default = (f" ({_setting(c.arg, 'start', 'opensim')} is the default without {c.arg['initial_state']}; "
               f"{_setting(c.arg, 'start', 'equilibrium')} starts from thelen's exact isometric equilibrium)"
               if start is None else "")
    assumed.append(f"initial state: {how}{default}.")
    return a0, l0, how


def _fiber_at_t0(c: _Context, params, a0, lmt0, v0, names: Sequence[str], t0: float, method: str) -> np.ndarray:
    """equilibrium_fiber_length of one batch at t0; OpenSim's warnings become notes (c.notes and c.assumed)."""
    import warnings

    from ..errors import EquilibriumError
    from ..simulation import equilibrium_fiber_length

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            if method == "opensim":
                out = equilibrium_fiber_length(params, a0, lmt0, mtu_speed=v0, method="opensim")
            else:
                out = equilibrium_fiber_length(params, a0, lmt0)
    except EquilibriumError as exc:
        other = "equilibrium" if method == "opensim" else None
        hint = (f"; {_setting(c.arg, 'start', other)} starts from thelen's exact isometric equilibrium instead"
                if other else "")
        raise EquilibriumError(f"initial fiber length at t0 = {t0:g} s: {name_index(exc, list(names))}{hint}",
                               field=exc.field, value=exc.value, t=t0, expected=exc.expected, reason=exc.reason) from None
    for w in caught:
        if issubclass(w.category, RuntimeWarning):
            msg = " ".join(str(w.message).split()).rstrip(".")
            c.note(f"initial fiber length at t0 = {t0:g} s, {_listing(list(names), 6)}: {msg}.")
    return np.asarray(out, dtype=float)


def _initial_state(source: Any, names: Sequence[str], t0: float,
                   unit: Sequence[bool]) -> tuple[np.ndarray, np.ndarray, str, StoTable]:
    """Activation and fiber length per muscle at t0 from a states table (exact row, else linear interpolation);
    (activation, fiber length, where they come from, the table)."""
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
    return np.ascontiguousarray(a0, float), np.ascontiguousarray(l0, float), how, table
