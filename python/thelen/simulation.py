"""Initial equilibrium and forward simulation of one muscle or thousands.

``simulate`` integrates activation and fiber length with the project's own
Dormand-Prince 5(4) (``crates/thelen/src/dopri5.rs``): adaptive steps under a
PI controller, FSAL, Hairer's initial step, 4th-order dense output at the
requested times (never extrapolated), a step ending exactly on every knot of
the input signals, and the model's kinks located as events so that the
error keeps scaling with the tolerance (``crates/thelen/src/simulate.rs``).
Each muscle of a set is its own adaptive solve, run in parallel over all
cores with the interpreter released; its numbers do not depend on the
number of threads.
"""

from __future__ import annotations

import math
import warnings
from operator import lt as _lt
from typing import Any, Sequence

import numpy as np

from . import _core
from ._broadcast import as_float, as_params, broadcast_shape, check_result_size, check_threads, column, param_columns
from .errors import EquilibriumError, InputError, SimulationError, ThelenError
from ._numeric import shown_value
from .model import Quantities, Rows
from .params import BaseParams
from .signal import Signal, _plain, as_signal

__all__ = ["equilibrium_fiber_length", "simulate", "SimulationResult", "SIM_OUTPUTS", "SIM_OUTPUTS_OPENSIM4"]

#: The quantities of a SimulationResult of ``"opensim2"`` muscles, in the core's order.
SIM_OUTPUTS: tuple[str, ...] = tuple(_core.SIM_OUTPUTS)
#: The quantities of a SimulationResult of ``"opensim4"`` muscles.
SIM_OUTPUTS_OPENSIM4: tuple[str, ...] = tuple(_core.SIM_OUTPUTS_OPENSIM4)
SIM_OUTPUTS_OF: dict[str, tuple[str, ...]] = {
    "opensim2": SIM_OUTPUTS,
    "opensim3": SIM_OUTPUTS_OPENSIM4,
    "opensim3.0": SIM_OUTPUTS_OPENSIM4,
    "opensim4": SIM_OUTPUTS_OPENSIM4,
}
_SIM_INDEX = {f: {k: i for i, k in enumerate(names)} for f, names in SIM_OUTPUTS_OF.items()}

#: The excitation's range, and the initial activation's, per formulation:
#: the 2.x model takes u and a in [0, 1]; OpenSim 4.x's uses any finite
#: excitation as given and clamps the activation inside the model (3.x's
#: clamp the excitation too, inside the model).
_EXCITATION_RANGE = {f: (0.0, 1.0) if f == "opensim2" else (-math.inf, math.inf) for f in SIM_OUTPUTS_OF}

#: The same ranges as closed finite intervals: a plain float inside them is
#: finite and in range (the fast path of a constant; all else is checked by
#: the general path, with its messages).
_FMAX = 1.7976931348623157e308
_FAST_EXCITATION_RANGE = {f: (0.0, 1.0) if f == "opensim2" else (-_FMAX, _FMAX) for f in SIM_OUTPUTS_OF}

_KIND = {"constant": 0, "linear": 1, "cubic": 3, "steps": 2}
_EMPTY = np.zeros(0)
_F64 = np.dtype(np.float64)
#: Output times of at most this many are checked in plain Python (cheaper than NumPy's reductions there).
_SMALL_T = 16
_STATS_INDEX = {k: i for i, k in enumerate(("n_accepted", "n_rejected", "n_fev", "n_events", "n_segments"))}  # the core's signal::Kind
_MAX_STEPS = 2**63 - 1


def equilibrium_fiber_length(
    params: Any,
    activation: Any,
    mtu_length: Any,
    mtu_speed: Any = 0.0,
    *,
    method: str = "exact",
    threads: int | None = None,
) -> np.ndarray:
    """The fiber length (m) at which the fiber is isometric (fiber velocity zero).

    For scalars, arrays and sets of muscles (NumPy broadcasting).

    ``method="exact"`` (the default) solves the isometric equation of the
    formulation: for ``"opensim2"`` F^T(eT) = cos(alpha) (Fa + F^PE) with
    Fa = max(a, 1e-6) fl, for ``"opensim4"`` f_SE = cos(phi) (a f_AL + f_PE)
    with the activation clamped to [a_min, 1] (the same for ``"opensim3"``
    and ``"opensim3.0"``, whose fiber is opensim4's). Where several fiber lengths
    are isometric, the one returned is the stable equilibrium whose basin
    holds the optimal fiber length: the fiber, started at its optimal
    length and held at this activation and muscle-tendon length, settles
    there (``crates/thelen/src/equilibrium.rs`` and
    ``crates/thelen/src/opensim4/equilibrium.rs`` document the searches).
    An ``"opensim4"`` fiber that would shorten below its minimum length
    l_min rests there, held by the fiber clamp: l_min is returned.
    ``mtu_speed`` is not used.

    ``method="opensim"`` reproduces the ``computeInitialFiberEquilibrium``
    of the formulation's OpenSim (``"opensim3"``, ``"opensim3.0"``,
    ``"opensim4"``; OpenSim 2.x's is not modelled):

    * opensim4, OpenSim 4.6's (docs/opensim4.md §7): Newton's method with
      backtracking, the force-velocity multiplier estimated from
      ``mtu_speed`` shared between fiber and tendon by stiffness, tolerance
      max(1e-8 F_max, 10 SignificantReal) N, 20 iterations. Where OpenSim
      ends at the minimum fiber length without converging (it warns), l_min
      is returned with a ``RuntimeWarning``; where OpenSim throws
      ``MuscleCannotEquilibrate``, ``EquilibriumError`` is raised.
    * opensim3 and opensim3.0, OpenSim 3.x's (docs/opensim3.md §4): full
      Newton steps from all of ``mtu_speed`` in the fiber, the same
      tolerance, 200 iterations, a stop after 10 hits of l_min (l_min is
      then returned with a ``RuntimeWarning``, as 3.x printed a message).
      Where 3.x found nothing in 200 iterations it warned and went on with
      the optimal fiber length: so does this, with a ``RuntimeWarning``.
      3.x also wrote the clamped activation, clamp(a, a_min, 1), back into
      the activation state: a simulation started this way starts there.

    Raises
    ------
    EquilibriumError
        No isometric fiber length exists (the message says why), or
        OpenSim's iteration does not converge (``method="opensim"``).
    InputError
        (a ValueError) An input outside its domain (activation in [0, 1]
        for opensim2, finite for opensim4; mtu_length > 0), with its
        ``field``, ``value`` and ``index``.
    ValueError
        An unknown method.
    """
    params = as_params(params)
    if method not in ("exact", "opensim"):
        raise ValueError(f"method must be 'exact' or 'opensim', got {method!r}")
    if method == "opensim" and params.formulation == "opensim2":
        raise ValueError(
            "method='opensim' reproduces the Thelen2003Muscle initialisation of OpenSim 3.x or 4.x: it needs opensim3, "
            "opensim3.0 or opensim4 parameters (MuscleParams3, MuscleParams30, MuscleParams4), got opensim2"
        )
    states = {"activation": as_float("activation", activation), "mtu_length": as_float("mtu_length", mtu_length)}
    if method == "opensim":
        states["mtu_speed"] = as_float("mtu_speed", mtu_speed)
    shape = broadcast_shape(states, params)
    n = math.prod(shape)
    if n == 0:
        return np.empty(shape)
    check_result_size((3 if method == "opensim" else 1) * n + len(states) * n, f"equilibrium_fiber_length ({n} states)")
    cols = {k: column(v, shape) for k, v in states.items()}
    if method == "opensim":
        for k, v in cols.items():
            bad = ~np.isfinite(v) | ((v <= 0) if k == "mtu_length" else False)
            if bad.any():
                i = int(np.argmax(bad))
                expected = "finite and > 0 m" if k == "mtu_length" else "finite"
                raise InputError(
                    f"{k} must be {expected}, got {v[i]!r}",
                    field=k, value=float(v[i]), expected=expected,
                    index=tuple(int(j) for j in np.unravel_index(i, shape)) if shape else None,
                )
        out, status, iterations = _core.equilibrium_opensim(
            params.formulation, param_columns(params, shape), cols["activation"], cols["mtu_length"], cols["mtu_speed"], n,
            check_threads(threads),
        )
        soft = np.flatnonzero(status == 2) if params.formulation != "opensim4" else np.empty(0, int)
        if soft.size:
            warnings.warn(
                f"OpenSim 3.x's initialisation found no equilibrium fiber length for {soft.size} of {n} state(s) in "
                f"{int(iterations[soft[0]])} iterations and set the optimal fiber length, as OpenSim 3.x does "
                "(with a warning)",
                RuntimeWarning,
                stacklevel=2,
            )
        failed = np.flatnonzero((status == 3) | ((status == 2) & (params.formulation == "opensim4")))
        if failed.size:
            i = int(failed[0])
            index = tuple(int(j) for j in np.unravel_index(i, shape)) if shape else None
            where = f" at index {index}" if shape else ""
            if status[i] == 3:  # it ended at a fiber length evaluate refuses (zero, or a negative tendon)
                raise EquilibriumError(
                    f"OpenSim's initialisation ended outside the model's domain{where} (a fiber length of zero or a "
                    f"negative tendon length; {failed.size} of {n} failed)",
                    index=index, reason="the initialisation ended at a fiber length outside the model's domain",
                )
            raise EquilibriumError(
                f"OpenSim's initialisation found no equilibrium fiber length{where} in {int(iterations[i])} iterations "
                f"({failed.size} of {n} failed): OpenSim 4.6 throws MuscleCannotEquilibrate there",
                index=index,
                reason=f"no convergence in {int(iterations[i])} iterations (OpenSim 4.6 throws MuscleCannotEquilibrate)",
            )
        at_min = np.flatnonzero(status == 1)
        if at_min.size:
            which = "OpenSim 4.6" if params.formulation == "opensim4" else "OpenSim 3.x"
            warnings.warn(
                f"OpenSim's initialisation did not converge for {at_min.size} of {n} state(s) and set the minimum fiber "
                f"length, as {which} does (with a warning)",
                RuntimeWarning,
                stacklevel=2,
            )
        return out.reshape(shape)
    try:
        out = _core.equilibrium(params.formulation, param_columns(params, shape), cols["activation"], cols["mtu_length"], n, check_threads(threads))
    except ThelenError as exc:  # the core's typed error (EquilibriumError, InputError): its index in the caller's shape
        raise exc._located(shape) from None
    return out.reshape(shape)


class SimulationResult(Quantities):
    """Trajectories of a simulation: ``t`` (T,) and, per quantity, arrays of
    shape (T,) for one muscle or (N, T) for a set.

    Quantities: ``activation``, ``fiber_length`` (the states), ``excitation``,
    ``mtu_length``, ``mtu_speed`` (the inputs), and (unless ``outputs=``
    chose fewer) every quantity of
    ``thelen.evaluate`` (``tendon_force``, ``fiber_velocity``,
    ``pennation_angle``, ...). ``stats`` holds per muscle the accepted and
    rejected steps, the function evaluations, the events located and the
    segments; ``status`` is ``"success"`` or the failure's message per
    muscle, ``success`` whether all succeeded. After a failure a muscle's
    values are NaN from the first output time it did not reach.
    """

    __slots__ = ("t", "stats", "status", "_single", "names", "formulations")

    def __init__(self, t, data, stats, status, single, names=None, formulations=None):
        self.t = t
        self._data = data
        self.stats = stats
        self.status = status
        self._single = single
        self.names = names
        #: The formulation of each muscle (a merged result of a trial may hold both).
        self.formulations = tuple(formulations) if formulations is not None else ()

    def to_pandas(self, outputs: Sequence[str] | None = None):
        """A pandas DataFrame: time index (``time``, s), a column ``/forceset/NAME/QUANTITY`` per
        muscle and quantity (the labels ``write_sto`` writes; see ``thelen.io.results``)."""
        from .io.results import result_frame

        return result_frame(self, outputs)

    def to_xarray(self, outputs: Sequence[str] | None = None):
        """An xarray Dataset: dims ``muscle`` x ``time``, a data variable per quantity (units in
        its attributes), the formulation and status of each muscle as coordinates."""
        from .io.results import result_dataset

        return result_dataset(self, outputs)

    @property
    def success(self) -> bool:
        return all(s == "success" for s in self.status)

    def __repr__(self) -> str:
        n = 1 if self._single else len(self.status)
        st = self.stats
        return (
            f"SimulationResult({n} muscle(s), {self.t.size} times in [{self.t[0]:g}, {self.t[-1]:g}] s, "
            f"{int(st['n_accepted'].sum())} steps, {int(st['n_fev'].sum())} evaluations, "
            f"{'success' if self.success else 'FAILED'})"
        )


def _check_t(t: Any) -> np.ndarray:
    """The output times as a contiguous float64 array: 1-D, at least 2, finite, strictly increasing."""
    if type(t) is np.ndarray and t.ndim == 1 and t.dtype is _F64 and t.size >= 2 and t.flags.c_contiguous:
        # the common case: increasing with finite ends is finite throughout
        if t.size <= _SMALL_T:
            v = t.tolist()
            if math.isfinite(v[0]) and math.isfinite(v[-1]) and all(map(_lt, v, v[1:])):
                return t
        elif (t[1:] > t[:-1]).all() and math.isfinite(t[0]) and math.isfinite(t[-1]):
            return t
    t = as_float("t", t)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t: output times must be a 1-D array of at least 2 times, got shape {t.shape}")
    d = t[1:] - t[:-1]
    if np.isfinite(t).all() and (d > 0).all():
        return np.ascontiguousarray(t)
    bad = ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise InputError(f"t: output times must be finite, got {t[i]!r} at index {i}", field="t", index=(i,), value=float(t[i]), expected="finite")
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise InputError(
            f"t: output times must be strictly increasing, but t[{i + 1}]={t[i + 1]!r} <= t[{i}]={t[i]!r}",
            field="t", index=(i + 1,), value=float(t[i + 1]), expected="strictly increasing",
        )
    return np.ascontiguousarray(t)


def _check_between_knots(sig: Signal, name: str, lo: float, hi: float | None) -> None:
    """A cubic spline can overshoot between its knots: refuse one that leaves
    [lo, hi] anywhere in its span (each piece's extrema are where its
    derivative c1 + 2 c2 s + 3 c3 s^2 vanishes), naming the time and value."""
    if sig.times is None or not (math.isfinite(lo) or (hi is not None and math.isfinite(hi))):
        return  # (a constant has no knots: only a cubic is checked here)
    c = sig.coef  # (rows, pieces, 4)
    k, row, piece, r, val = _core.cubic_outside(np.ascontiguousarray(sig.times, dtype=np.float64), np.ascontiguousarray(c).reshape(-1), c.shape[0], lo,
                                                math.nan if hi is None else hi)  # one pass in the core
    if k >= 0:
        t_bad = float(sig.times[piece] + r)
        rng = f"in [{lo}, {hi}]" if hi is not None else f"> {lo}"
        who = f" (muscle {row})" if c.shape[0] > 1 else ""
        raise InputError(
            f"{name}{who}: the cubic spline through the values overshoots between its knots: "
            f"{val!r} at t = {t_bad!r} s (values must be {rng}); "
            "use Signal.linear or Signal.steps, or add knots",
            field=name, index=(row,) if c.shape[0] > 1 else None, value=val, t=t_bad, expected=rng,
        )


def _signal_arg(sig: Signal | float | int, name: str, t: np.ndarray, n: int, lo: float, hi: float | None):
    """Check a signal (or a plain number: a constant) against the output times and its physical range; pack it for the
    core (a float for a plain number, else the tuple (kind, times, coef, rows, initial) of ``_core.simulate``)."""
    if not isinstance(sig, Signal):
        x = float(sig)
        if not (x >= lo and (hi is None or x <= hi)):
            rng = f"in [{lo}, {hi}]" if hi is not None else f"> {lo}"
            raise InputError(f"{name}: values must be {rng}, got {np.float64(x)!r} at index ()", field=name, index=(), value=x, expected=rng)
        return x  # (the core takes a float as a constant signal)
    a, b = sig.span
    if t[0] < a or t[-1] > b:
        raise ValueError(f"{name}: output times [{t[0]!r}, {t[-1]!r}] are outside the signal's span [{a!r}, {b!r}]")
    rows = sig.coef.shape[0]
    if rows != 1 and rows != n:
        raise ValueError(f"{name}: has values for {rows} muscles, but there are {n}")
    packed = sig._packed
    if packed is not None and packed[0] == (name, lo, hi):
        return packed[1]
    v = np.asarray(sig.values)
    first = -1
    if v.ndim == 0:  # one constant: plain comparisons (NaN is refused by Signal)
        out_of_range = not (float(v) >= lo and (hi is None or float(v) <= hi))
    else:
        first = _core.first_outside(np.ascontiguousarray(v, dtype=np.float64).reshape(-1), lo, math.nan if hi is None else hi)
        out_of_range = first >= 0
    if out_of_range:
        idx = tuple(int(i) for i in np.unravel_index(first, v.shape)) if v.ndim else ()
        rng = f"in [{lo}, {hi}]" if hi is not None else f"> {lo}"
        raise InputError(f"{name}: values must be {rng}, got {v[idx]!r} at index {idx}", field=name, index=idx, value=float(v[idx]), expected=rng)
    if sig.kind == "cubic":
        _check_between_knots(sig, name, lo, hi)
    times = np.ascontiguousarray(sig.times if sig.times is not None else np.zeros(0), dtype=np.float64)
    initial = np.ascontiguousarray(np.atleast_2d(sig.values)[:, 0] if sig.kind != "constant" else sig.coef[:, 0, 0], dtype=np.float64)
    arg = (_KIND[sig.kind], times, np.ascontiguousarray(sig.coef, dtype=np.float64).reshape(-1), rows, initial)
    sig._packed = ((name, lo, hi), arg)
    return arg


def check_options(rtol: Any, atol: Any, h_max: Any, max_steps: Any, events: Any) -> tuple[float, float, float, int, bool]:
    """The integrator's options of ``simulate`` (and ``Muscles``), checked:
    (rtol, atol (default rtol / 100), h_max (inf for None), max_steps, events)."""
    if not (isinstance(rtol, (int, float)) and 1e-13 <= rtol <= 0.1):
        raise ValueError(f"rtol must be a number in [1e-13, 0.1], got {rtol!r}")
    atol = rtol / 100 if atol is None else atol
    if not (isinstance(atol, (int, float)) and math.isfinite(atol) and 0 < atol <= 0.1):
        raise ValueError(f"atol must be a number in (0, 0.1], got {atol!r}")
    if h_max is not None and not (isinstance(h_max, (int, float, np.integer, np.floating)) and not isinstance(h_max, bool)):
        raise ValueError(f"h_max must be a number > 0 (s) or None, got {shown_value(h_max)} ({type(h_max).__name__})")
    h_max = math.inf if h_max is None else float(h_max)
    if not h_max > 0:
        raise ValueError(f"h_max must be > 0, got {h_max!r}")
    if not (isinstance(max_steps, (int, np.integer)) and not isinstance(max_steps, bool) and 1 <= max_steps <= _MAX_STEPS):
        raise ValueError(f"max_steps must be an integer in [1, 2**63 - 1], got {shown_value(max_steps)}")
    if not isinstance(events, (bool, np.bool_)):
        raise ValueError(f"events must be True or False, got {shown_value(events)} ({type(events).__name__})")
    return float(rtol), float(atol), h_max, int(max_steps), bool(events)


def simulate(
    params: Any,
    t: Any = None,
    excitation: Any = None,
    mtu_length: Any = None,
    initial_activation: Any = None,
    initial_fiber_length: Any = None,
    rtol: float = 1e-8,
    atol: float | None = None,
    *,
    h_max: float | None = None,
    max_steps: int = 1_000_000,
    events: bool = True,
    threads: int | None = None,
    on_failure: str = "raise",
    names: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
) -> SimulationResult:
    """Simulate one muscle, or a set of N muscles, over the output times ``t``.

    Parameters
    ----------
    params : MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30
        One muscle (scalar fields) or N muscles (fields of shape (N,)).
    t : array_like, shape (T,)
        Output times, s, strictly increasing, inside both signals' spans.
    excitation : Signal, float, or array
        u(t), in [0, 1] for opensim2 (anywhere in the span: a cubic spline
        that overshoots between its knots is refused), any finite value for
        opensim4: a ``Signal`` (values may carry a muscle axis), a
        constant (scalar, or (N,) per muscle), or samples on ``t``
        (shape (T,) or (N, T), interpolated linearly). The range is checked
        at the signal's knots; a cubic excitation can overshoot between
        them, so use steps or linear interpolation for excitations.
    mtu_length : Signal, float, or array
        lMT(t) in m, > 0; same forms. Its derivative is the ``mtu_speed``
        (use ``Signal.cubic`` for a smooth speed).
    initial_activation : float or (N,), optional
        Activation at t[0]; default: the excitation at t[0].
    initial_fiber_length : float or (N,), optional
        Fiber length at t[0], m; default: ``equilibrium_fiber_length`` at t[0].
    rtol : float
        Relative tolerance, in [1e-13, 1e-1].
    atol : float, optional
        Absolute tolerance in natural units (activation, and fiber length in
        optimal fiber lengths); default ``rtol / 100``.
    h_max : float, optional
        Largest step, s.
    max_steps : int
        Most step attempts per muscle.
    events : bool
        Locate the model's kinks as events (default True; False shows what
        the error control alone achieves).
    threads : int, optional
        Worker threads, in [1, thelen.MAX_THREADS] (default: all cores).
    on_failure : "raise" or "return"
        What a failed integration does: raise ``SimulationError`` (the
        default; the partial result is its ``result`` attribute), or return
        the result with ``status`` saying what failed.
    names : sequence of str, optional
        Muscle names, kept on the result (and used in messages).
    outputs : sequence of str, optional
        The quantities to return (default: all of ``SIM_OUTPUTS`` /
        ``SIM_OUTPUTS_OPENSIM4``); the states ``activation`` and
        ``fiber_length`` are always returned. The integration and its
        checks are the same; for opensim4, asking only for quantities of
        the fiber velocity's chain (``tendon_force``, ``fiber_velocity``,
        ``tendon_length``, the multipliers, ...) skips the stiffnesses,
        energies and powers at the output times.

    Returns
    -------
    SimulationResult

    ``simulate(trial, rtol=..., outputs=...)`` with a :class:`thelen.io.Trial`
    (from :func:`thelen.io.load_trial`) is ``trial.simulate(...)``.
    """
    if not isinstance(params, BaseParams):
        from .io.trial import Trial

        if isinstance(params, Trial):
            if t is not None or excitation is not None or mtu_length is not None or initial_activation is not None \
                    or initial_fiber_length is not None:
                raise TypeError("simulate(trial, ...): the trial holds the times and the inputs; pass only options "
                                "(rtol, atol, outputs, threads, ...)")
            return params.simulate(rtol, atol, h_max=h_max, max_steps=max_steps, events=events, threads=threads,
                                   on_failure=on_failure, outputs=outputs)
    if t is None or excitation is None or mtu_length is None:
        missing = [k for k, v in (("t", t), ("excitation", excitation), ("mtu_length", mtu_length)) if v is None]
        raise TypeError(f"simulate() missing the argument(s) {', '.join(missing)} (needed with muscle parameters)")
    if not isinstance(params, BaseParams):
        params = as_params(params)
    pshape = params._shape
    formulation = params.FORMULATION
    if len(pshape) > 1:
        raise ValueError(f"params: a set of muscles must have fields of shape (N,), got {pshape}")
    t = _check_t(t)
    u_lo, u_hi = _EXCITATION_RANGE[formulation]
    # the common case, constant inputs as plain floats in range: packed as they are
    lo, hi = _FAST_EXCITATION_RANGE[formulation]
    constants = type(excitation) is float and type(mtu_length) is float and lo <= excitation <= hi \
        and 1e-300 <= mtu_length <= _FMAX
    if constants:
        exc, mtu = excitation, mtu_length
        n = pshape[0] if pshape else 1
        single = not pshape
    else:
        exc = excitation if _plain_finite(excitation) else as_signal(excitation, t, "excitation", kind="linear")
        mtu = mtu_length if _plain_finite(mtu_length) else as_signal(mtu_length, t, "mtu_length", kind="linear")
        counts = {c for c in (pshape[0] if pshape else None, _rows_of(exc), _rows_of(mtu)) if c is not None}
        if len(counts) > 1:
            raise ValueError(f"params and signals disagree on the number of muscles: {sorted(counts)}")
        n = counts.pop() if counts else 1
        single = not pshape and _rows_of(exc) is None and _rows_of(mtu) is None
    if names is not None and len(names) != n:
        raise ValueError(f"names: {len(names)} names for {n} muscles")
    if type(rtol) is float and atol is None and h_max is None and max_steps == 1_000_000 and type(max_steps) is int \
            and events is True and 1e-13 <= rtol <= 0.1:
        atol, h_max = rtol / 100, math.inf  # the default options (as check_options makes them)
    else:
        rtol, atol, h_max, max_steps, events = check_options(rtol, atol, h_max, max_steps, events)
    if on_failure != "raise" and on_failure != "return":
        raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
    if constants:
        exc_arg, mtu_arg = exc, mtu
    else:
        exc_arg = _signal_arg(exc, "excitation", t, n, u_lo, u_hi)
        mtu_arg = _signal_arg(mtu, "mtu_length", t, n, 1e-300, None)
    a0 = _initial(initial_activation, "initial_activation", u_lo, u_hi, n)
    l0 = _initial(initial_fiber_length, "initial_fiber_length", 0.0, None, n)
    if pshape:
        pcols: Any = param_columns(params, (n,))
        atol_l: Any = column(np.asarray(atol * params._values["optimal_fiber_length"]), (n,))
    else:
        pcols, l_opt = _one_muscle(params)
        atol_l = atol * l_opt
    if outputs is None:
        sim_outputs, wanted = _SIM_INDEX[formulation], None
    else:
        all_outputs = SIM_OUTPUTS_OF[formulation]
        if isinstance(outputs, str):
            outputs = [outputs]
        unknown = [k for k in outputs if k not in all_outputs]
        if unknown:
            raise ValueError(f"outputs: {unknown} are not quantities of a {formulation} simulation; they are {', '.join(all_outputs)}")
        keep = {"activation", "fiber_length", *outputs}
        sim_outputs = {k: i for i, k in enumerate(k for k in all_outputs if k in keep)}
        wanted = [all_outputs.index(k) for k in sim_outputs]
    tn = t.size
    if len(sim_outputs) * n * tn >= 1 << 23:  # (smaller results pass check_result_size at once)
        check_result_size(len(sim_outputs) * n * tn, f"simulate ({n} muscles x {tn} output times)")
    outs, stats, status = _core.simulate(
        formulation, pcols, n, t, exc_arg, mtu_arg, a0, l0, rtol, atol, atol_l, h_max, max_steps, events,
        None if threads is None else check_threads(threads), wanted,
    )
    data = Rows(sim_outputs, outs, (tn,) if single else (n, tn))
    stats_d = Rows(_STATS_INDEX, stats, () if single else (n,))
    # status: None when every muscle succeeded, else per muscle None or its
    # error as the core's typed exception (SimulationError with t for an
    # integration failure; InputError or EquilibriumError for a failure
    # before the first step, at the start time)
    if status is None:
        status_s = ["success"] * n
    else:
        status_s = []
        for e in status:
            if e is None:
                status_s.append("success")
            elif isinstance(e, SimulationError) and e.t is not None:
                status_s.append(f"integration failed at t = {e.t!r} s: {e.reason}")
            else:
                status_s.append(f"failed at the start, t = {float(t[0])!r} s: {e}")
    result = SimulationResult(t, data, stats_d, status_s, single, list(names) if names is not None else None,
                              (formulation,) * n)
    if status is not None and on_failure == "raise":
        bad = [(i, s) for i, s in enumerate(status_s) if s != "success"]
        label = lambda i: (names[i] if names is not None else f"muscle {i}") if not single else "the muscle"  # noqa: E731
        lines = "; ".join(f"{label(i)}: {s}" for i, s in bad[:5])
        more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
        first = next(e for e in status if e is not None)  # the error of muscle bad[0][0]
        err = SimulationError(
            f"simulation failed for {len(bad)} of {n} muscle(s): {lines}{more}",
            index=None if single else bad[0][0],
            t=first.t if first.t is not None else float(t[0]),
            field=first.field,
            value=first.value,
            expected=first.expected,
            reason=first.reason if first.reason is not None else str(first),
        )
        err.result = result
        raise err from first
    return result


def _plain_finite(x: Any) -> bool:
    """A Python float or int within the float64 range, finite: a constant, packed as it is."""
    return _plain(x) and math.isfinite(x)


def _rows_of(sig: Any) -> int | None:
    """The muscle rows of a signal with a muscle axis, else None."""
    return None if type(sig) is not Signal or not sig.n_muscles else sig.coef.shape[0]


def _initial(x: Any, name: str, lo: float, hi: float | None, n: int) -> Any:
    """An initial state, checked (in [lo, hi], finite; a fiber length > 0), for the core: NaN for
    None (the default start), a float for a plain number, else a column of 1 or n values."""
    if x is None:
        return math.nan
    if type(x) is float or (type(x) is int and -(2**1000) < x < 2**1000):  # the common case, without NumPy's checks (errors: below)
        xf = float(x)
        if math.isfinite(xf) and xf >= lo and (hi is None or xf <= hi) and not (name == "initial_fiber_length" and xf <= 0):
            return xf
    arr = as_float(name, x)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, n)):
        raise ValueError(f"{name}: expected a scalar or {n} values, got shape {arr.shape}")
    bad = ~np.isfinite(arr) | (arr < lo) | ((arr > hi) if hi is not None else False)
    if lo == 0.0 and name == "initial_fiber_length":
        bad |= arr <= 0
    if bad.any():
        i = int(np.argmax(bad.reshape(-1)))
        rng = f"in [{lo}, {hi}]" if hi is not None else "finite and > 0"
        raise InputError(
            f"{name} must be {rng}, got {arr.reshape(-1)[i]!r}" + (f" at index {i}" if arr.ndim else ""),
            field=name, index=(i,) if arr.ndim else None, value=float(arr.reshape(-1)[i]), expected=rng,
        )
    return np.ascontiguousarray(arr.reshape(-1), dtype=np.float64)


_ONE: dict[int, tuple[BaseParams, np.ndarray, float]] = {}


def _one_muscle(params: BaseParams) -> tuple[np.ndarray, float]:
    """One muscle's fields as one (F,) array in the formulation's order, and its optimal fiber
    length as a float (cached per parameter object: parameters are immutable)."""
    hit = _ONE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1], hit[2]
    vals = params._values
    vec = np.array([float(vals[k]) for k in params.FIELDS])
    vec.flags.writeable = False
    l_opt = float(vals["optimal_fiber_length"])
    if len(_ONE) > 256:
        _ONE.clear()
    _ONE[id(params)] = (params, vec, l_opt)
    return vec, l_opt
