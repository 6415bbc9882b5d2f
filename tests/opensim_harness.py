"""OpenSim 4.6 ``Thelen2003Muscle_Deprecated`` as an independent reference.

This module wraps OpenSim's copy of the OpenSim 2.x Thelen 2003 muscle (the
seed's model) behind three small entry points, so that tests and benchmarks
can compare ``thelen`` with it state by state, trajectory by trajectory and
equilibrium by equilibrium:

* :class:`OsimMuscle` -- one muscle in a one-coordinate model; evaluates
  tendon force, fiber velocity and activation rate at arbitrary states.
* :func:`simulate` -- a forward simulation with OpenSim's ``Manager``, the
  muscle-tendon length prescribed by an OpenSim ``Function`` and the
  excitation by a ``PrescribedController``.
* :func:`equilibrium` -- OpenSim's own ``Model.equilibrateMuscles`` for the
  muscle, i.e. ``ActivationFiberLengthMuscle_Deprecated``'s
  ``computeInitialFiberEquilibrium``.

The module imports without OpenSim: ``AVAILABLE`` is then ``False`` and every
entry point raises :class:`OpenSimUnavailable` when used.

The model (one decision per line, each checked by ``tests/test_opensim_harness.py``)
----------------------------------------------------------------------------
* Gravity is off; one body ``body`` (1 kg, unit inertia: irrelevant, only
  its coordinate is ever used) hangs on a ``SliderJoint`` from ground. The
  slider translates along the x axis of ground, so the body origin sits at
  ``(q, 0, 0)``.
* The muscle's path runs from ground's origin to the body's origin, so its
  length is ``sqrt(q*q) == q`` exactly in IEEE arithmetic for ``q > 0``
  (no offset): the coordinate value *is* the muscle-tendon length, and the
  coordinate speed its lengthening speed. The coordinate range is widened to
  ``[-10, 10]`` m so that no clamping interferes.
* The muscle is made through the object factory (the class is not wrapped by
  the Python bindings) and all 15 seed parameters are set by property name
  (:data:`PROPERTY_NAMES`); ``min_control = 0``, ``max_control = 1``.
  ``ignore_tendon_compliance`` and ``ignore_activation_dynamics`` keep their
  default ``false``. The property ``max_contraction_velocity`` of the
  ``Muscle`` base class is unused by this class (it reads ``Vmax``/``Vmax0``)
  and is left at its default.
* Per-state evaluation overrides the control: realize Velocity, write the
  excitation into ``Model.updControls`` and ``Model.setControls`` (which
  marks the controls cache valid), then realize Acceleration. No controller
  is in the per-state model, so nothing recomputes the control behind our
  back. That the excitation reaches the muscle is checked by the test
  through ``activation_rate == (u - a) / tau``.
* Simulation uses a separate model per call in which the coordinate is
  prescribed (``setPrescribedFunction`` + ``setDefaultIsPrescribed(True)``)
  and a ``PrescribedController`` drives the muscle.
"""

from __future__ import annotations

import math
import re
import time
from typing import Any, Mapping, Sequence

import numpy as np

try:  # pragma: no cover - depends on the environment
    import opensim as osim

    AVAILABLE: bool = True
    OPENSIM_VERSION: str | None = str(osim.GetVersion()) if hasattr(osim, "GetVersion") else "unknown"
except Exception:  # ImportError, or a broken binary install
    osim = None
    AVAILABLE = False
    OPENSIM_VERSION = None

__all__ = [
    "AVAILABLE",
    "OPENSIM_VERSION",
    "OpenSimUnavailable",
    "PROPERTY_NAMES",
    "MUSCLE_CLASS",
    "OsimMuscle",
    "simulate",
    "equilibrium",
    "length_function",
    "excitation_function",
    "INTEGRATORS",
]

#: The OpenSim class that is the seed's model (OpenSim 2.x ``Thelen2003Muscle``).
MUSCLE_CLASS = "Thelen2003Muscle_Deprecated"

#: ``thelen.MuscleParams`` field -> OpenSim property name.
PROPERTY_NAMES: dict[str, str] = {
    "max_isometric_force": "max_isometric_force",
    "optimal_fiber_length": "optimal_fiber_length",
    "tendon_slack_length": "tendon_slack_length",
    "pennation_angle_at_optimal": "pennation_angle_at_optimal",
    "activation_time_constant": "activation_time_constant",
    "deactivation_time_constant": "deactivation_time_constant",
    "vmax": "Vmax",
    "vmax0": "Vmax0",
    "fmax_tendon_strain": "FmaxTendonStrain",
    "fmax_muscle_strain": "FmaxMuscleStrain",
    "kshape_active": "KshapeActive",
    "kshape_passive": "KshapePassive",
    "damping": "damping",
    "af": "Af",
    "flen": "Flen",
}

#: Integrator names accepted by :func:`simulate` -> ``Manager.IntegratorMethod_*``.
INTEGRATORS: dict[str, str] = {
    "rk_merson": "IntegratorMethod_RungeKuttaMerson",  # OpenSim's default
    "rk_feldberg": "IntegratorMethod_RungeKuttaFeldberg",
    "rk3": "IntegratorMethod_RungeKutta3",
    "rk2": "IntegratorMethod_RungeKutta2",
    "explicit_euler": "IntegratorMethod_ExplicitEuler",
    "semi_explicit_euler2": "IntegratorMethod_SemiExplicitEuler2",
    "verlet": "IntegratorMethod_Verlet",
    "cpodes": "IntegratorMethod_CPodes",
}

_MUSCLE = "muscle"


class OpenSimUnavailable(RuntimeError):
    """Raised when an entry point is used but ``opensim`` could not be imported."""


def _require() -> None:
    if not AVAILABLE:
        raise OpenSimUnavailable("the opensim Python package (4.6) is not importable")


def _params_dict(params: Any) -> dict[str, float]:
    """A plain ``{field: float}`` of one muscle from a MuscleParams, a dict or None.

    Missing dict fields take ``thelen.DEFAULTS`` (which equal the OpenSim
    constructor's defaults, so an empty dict is OpenSim's default muscle).
    """
    from thelen import DEFAULTS, FIELDS

    if params is None:
        return dict(DEFAULTS)
    if isinstance(params, Mapping):
        unknown = set(params) - set(FIELDS)
        if unknown:
            raise ValueError(f"unknown muscle parameter(s) {sorted(unknown)}")
        out = dict(DEFAULTS)
        out.update({k: float(v) for k, v in params.items()})
        return out
    if getattr(params, "shape", ()) != ():
        raise ValueError("the OpenSim harness takes one muscle at a time (scalar MuscleParams)")
    return {k: float(getattr(params, k)) for k in FIELDS}


def _set_double(obj: Any, name: str, value: float) -> None:
    osim.PropertyHelper.setValueDouble(float(value), obj.updPropertyByName(name))


def _get_double(obj: Any, name: str) -> float:
    return float(osim.PropertyHelper.getValueDouble(obj.getPropertyByName(name)))


def _build_model(p: Mapping[str, float], length_fn: Any = None, excitation_fn: Any = None):
    """The one-coordinate model (see the module docstring); returns (model, coordinate, muscle).

    ``length_fn``: if given, the slider coordinate is prescribed to it.
    ``excitation_fn``: if given, a PrescribedController drives the muscle with it.
    The model is *not* initialized here.
    """
    model = osim.Model()
    model.setName("thelen_harness")
    model.setGravity(osim.Vec3(0.0, 0.0, 0.0))
    body = osim.Body("body", 1.0, osim.Vec3(0.0), osim.Inertia(1.0, 1.0, 1.0))
    model.addBody(body)
    joint = osim.SliderJoint("slider", model.getGround(), body)  # translates along ground x
    model.addJoint(joint)
    coord = joint.updCoordinate()
    coord.setName("mtu_length")
    coord.setRangeMin(-10.0)
    coord.setRangeMax(10.0)
    coord.setDefaultValue(p["tendon_slack_length"] + p["optimal_fiber_length"])
    if length_fn is not None:
        coord.setPrescribedFunction(length_fn)
        coord.setDefaultIsPrescribed(True)

    muscle = osim.Muscle.safeDownCast(osim.OpenSimObject.newInstanceOfType(MUSCLE_CLASS))
    if muscle is None:
        raise OpenSimUnavailable(f"this OpenSim has no {MUSCLE_CLASS}")
    muscle.setName(_MUSCLE)
    muscle.addNewPathPoint("origin", model.getGround(), osim.Vec3(0.0, 0.0, 0.0))
    muscle.addNewPathPoint("insertion", body, osim.Vec3(0.0, 0.0, 0.0))
    _set_double(muscle, "min_control", 0.0)
    _set_double(muscle, "max_control", 1.0)
    for field, prop in PROPERTY_NAMES.items():
        _set_double(muscle, prop, p[field])
    model.addForce(muscle)

    if excitation_fn is not None:
        ctrl = osim.PrescribedController()
        ctrl.setName("excitation")
        ctrl.addActuator(muscle)
        ctrl.prescribeControlForActuator(_MUSCLE, excitation_fn)
        model.addController(ctrl)
    return model, coord, muscle


# ---------------------------------------------------------------------------
# Per-state evaluation
# ---------------------------------------------------------------------------
class OsimMuscle:
    """One ``Thelen2003Muscle_Deprecated`` on a slider, evaluated state by state.

    The model is built and ``initSystem``-ed once; :meth:`set_params`
    rewrites the 15 properties and re-initializes only when they change (a
    re-init costs about half a millisecond). Each :meth:`evaluate` sets, on
    the one working state: time 0, coordinate value = ``mtu_length``
    (constraints not enforced: there are none), coordinate speed =
    ``mtu_speed``, the ``activation`` and ``fiber_length`` state variables,
    and the control (excitation) as described in the module docstring, then
    realizes Acceleration -- needed because the fiber velocity is only
    available as the state derivative ``fiber_length``-dot.

    ``mtu_speed`` matters only at the singular pennation (fiber no longer
    than the muscle width), where OpenSim's fallback uses it.
    """

    def __init__(self, params: Any = None) -> None:
        _require()
        self._p = _params_dict(params)
        self._model, self._coord, self._muscle = _build_model(self._p)
        self._state = self._model.initSystem()
        self._controls = None

    # -- parameters ---------------------------------------------------------
    @property
    def params(self) -> dict[str, float]:
        """The current parameters, as a ``{field: float}`` dict."""
        return dict(self._p)

    def set_params(self, params: Any) -> bool:
        """Set all 15 properties; re-``initSystem`` only if some value changed. Returns whether it did."""
        p = _params_dict(params)
        if p == self._p:
            return False
        for field, prop in PROPERTY_NAMES.items():
            _set_double(self._muscle, prop, p[field])
        self._p = p
        self._state = self._model.initSystem()
        self._controls = None
        return True

    def opensim_properties(self) -> dict[str, float]:
        """The 15 properties as OpenSim holds them now (to check that they were set)."""
        return {field: _get_double(self._muscle, prop) for field, prop in PROPERTY_NAMES.items()}

    # -- geometry -----------------------------------------------------------
    def path_length(self, coordinate_value: float) -> float:
        """OpenSim's muscle-tendon (path) length at a coordinate value (should equal it)."""
        s = self._state
        self._coord.setValue(s, float(coordinate_value), False)
        self._model.realizePosition(s)
        return float(self._muscle.getLength(s))

    # -- evaluation ---------------------------------------------------------
    def evaluate(
        self,
        activation: float,
        fiber_length: float,
        mtu_length: float,
        excitation: float,
        mtu_speed: float = 0.0,
    ) -> dict[str, float]:
        """OpenSim's tendon force (N), fiber velocity (m/s) and activation rate (1/s) at one state."""
        m, s, mus = self._model, self._state, self._muscle
        s.setTime(0.0)
        self._coord.setValue(s, float(mtu_length), False)
        self._coord.setSpeedValue(s, float(mtu_speed))
        mus.setStateVariableValue(s, "activation", float(activation))
        mus.setStateVariableValue(s, "fiber_length", float(fiber_length))
        m.realizeVelocity(s)
        controls = m.updControls(s)
        controls.set(0, float(excitation))
        m.setControls(s, controls)
        m.realizeAcceleration(s)
        return {
            "tendon_force": float(mus.getTendonForce(s)),
            "fiber_velocity": float(mus.getStateVariableDerivativeValue(s, "fiber_length")),
            "activation_rate": float(mus.getStateVariableDerivativeValue(s, "activation")),
        }

    def evaluate_many(
        self,
        activation: Sequence[float],
        fiber_length: Sequence[float],
        mtu_length: Sequence[float],
        excitation: Sequence[float],
        mtu_speed: Sequence[float] | float = 0.0,
    ) -> dict[str, np.ndarray]:
        """:meth:`evaluate` over broadcast 1-D arrays (a Python loop; same parameters for all)."""
        a, lm, lmt, u, v = np.broadcast_arrays(
            *(np.atleast_1d(np.asarray(x, dtype=float)) for x in (activation, fiber_length, mtu_length, excitation, mtu_speed))
        )
        out = {k: np.empty(a.shape) for k in ("tendon_force", "fiber_velocity", "activation_rate")}
        for i in np.ndindex(a.shape):
            r = self.evaluate(a[i], lm[i], lmt[i], u[i], v[i])
            for k in out:
                out[k][i] = r[k]
        return out

    def time_per_state(self, n: int = 2000, repeat: int = 3) -> float:
        """Best-of-``repeat`` wall time of one :meth:`evaluate` from Python, in microseconds."""
        lmt = self._p["tendon_slack_length"] * 1.02 + self._p["optimal_fiber_length"]
        best = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            for i in range(n):
                self.evaluate(0.5, self._p["optimal_fiber_length"], lmt, 0.7 if i & 1 else 0.2)
            best = min(best, (time.perf_counter() - t0) / n)
        return best * 1e6


# ---------------------------------------------------------------------------
# OpenSim functions for the prescribed length and the excitation
# ---------------------------------------------------------------------------
def _is_function(x: Any) -> bool:
    return AVAILABLE and isinstance(x, osim.Function)


def _hold_ends(t: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """Nodes with a zero-slope segment added at each end (1 s long), so linear extrapolation holds."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 1 or np.any(np.diff(t) <= 0):
        raise ValueError("nodes must be 1-D, of equal length, with increasing times")
    return np.concatenate([[t[0] - 1.0], t, [t[-1] + 1.0]]), np.concatenate([[y[0]], y, [y[-1]]])


def _function_through(f: Any, t: Any, y: Any):
    """``f`` with ``addPoint`` for each node."""
    for ti, yi in zip(np.asarray(t, dtype=float), np.asarray(y, dtype=float)):
        f.addPoint(float(ti), float(yi))
    return f


def length_function(spec: Any):
    """An OpenSim ``Function`` of time for the muscle-tendon length (m).

    Accepted ``spec``:

    * a number: ``opensim.Constant``;
    * ``("sine", amplitude, omega, phase, offset)``: ``opensim.Sine``, i.e.
      ``amplitude * sin(omega * t + phase) + offset``;
    * ``("spline", t, y)``: ``opensim.SimmSpline`` through the samples
      (OpenSim's natural cubic spline; OpenSim 4.6 does not wrap a
      ``NaturalCubicSpline`` class). Outside the samples it *extrapolates
      linearly* (measured), so give samples covering the whole simulation;
    * ``("linear", t, y)``: ``opensim.PiecewiseLinearFunction`` through the
      nodes, held constant outside them. OpenSim's function itself
      extrapolates linearly beyond its end nodes (measured); the hold is made
      by adding a node 1 s before the first and 1 s after the last with the
      end values (zero-slope end segments). Its second derivative is zero,
      its first jumps at the nodes; the muscle only reads the speed at the
      singular pennation;
    * an ``opensim.Function``: used as is.
    """
    _require()
    if _is_function(spec):
        return spec
    if np.isscalar(spec):
        return osim.Constant(float(spec))
    kind = spec[0]
    if kind == "constant":
        return osim.Constant(float(spec[1]))
    if kind == "sine":
        _, amp, omega, phase, offset = spec
        return osim.Sine(float(amp), float(omega), float(phase), float(offset))
    if kind == "spline":
        return _function_through(osim.SimmSpline(), *spec[1:3])
    if kind == "linear":
        return _function_through(osim.PiecewiseLinearFunction(), *_hold_ends(*spec[1:3]))
    raise ValueError(f"unknown length function spec {spec!r}")


def excitation_function(spec: Any):
    """An OpenSim ``Function`` of time for the excitation (control), in [0, 1].

    Accepted ``spec``:

    * a number or ``("constant", u)``: ``opensim.Constant``;
    * ``("linear", t, u)``: ``opensim.PiecewiseLinearFunction`` through the
      nodes, held constant outside them (padded as in :func:`length_function`;
      without the padding OpenSim extrapolates linearly, e.g. past 1);
    * ``("steps", t, u)``: ``opensim.PiecewiseConstantFunction`` (it exists
      in 4.6). Its semantics, checked by the tests: ``u(t) = u[i]`` for
      ``t[i] <= t < t[i+1]`` (right-continuous, the left node holds),
      ``u[0]`` before ``t[0]``, ``u[-1]`` from ``t[-1]`` on. The integrator
      has no event handling: its error control simply shrinks the step at a
      jump;
    * ``("pulse", t_on, t_off, amplitude[, baseline=0])``: the steps
      ``baseline`` on ``[.., t_on)``, ``amplitude`` on ``[t_on, t_off)``,
      ``baseline`` from ``t_off`` on;
    * an ``opensim.Function``: used as is.

    OpenSim does not clamp the control to ``[min_control, max_control]`` when
    it comes from a PrescribedController (measured: 1.00625 got through), so
    the excitation is exactly the function's value.
    """
    _require()
    if _is_function(spec):
        return spec
    if np.isscalar(spec):
        return osim.Constant(float(spec))
    kind = spec[0]
    if kind == "constant":
        return osim.Constant(float(spec[1]))
    if kind == "pulse":
        t_on, t_off, amp = (float(x) for x in spec[1:4])
        base = float(spec[4]) if len(spec) > 4 else 0.0
        spec = ("steps", [min(0.0, t_on) - 1.0, t_on, t_off], [base, amp, base])
        kind = "steps"
    if kind == "linear":
        return _function_through(osim.PiecewiseLinearFunction(), *_hold_ends(*spec[1:3]))
    if kind == "steps":
        return _function_through(osim.PiecewiseConstantFunction(), *spec[1:3])
    raise ValueError(f"unknown excitation function spec {spec!r}")


# ---------------------------------------------------------------------------
# Forward simulation
# ---------------------------------------------------------------------------
_STEPS_RE = re.compile(r"number of steps taken / attempted:\s*(\d+)\s*/\s*(\d+)")


def simulate(
    params: Any,
    t_out: Sequence[float],
    excitation: Any,
    mtu_length: Any,
    initial_activation: float,
    initial_fiber_length: float,
    accuracy: float = 1e-10,
    integrator: str = "rk_merson",
    constraint_tolerance: float | None = None,
    t0: float = 0.0,
    count_steps: bool = True,
) -> dict[str, Any]:
    """Integrate the muscle with OpenSim's ``Manager``; sample it at ``t_out``.

    ``excitation``: see :func:`excitation_function`; ``mtu_length``: see
    :func:`length_function` (the slider coordinate is prescribed to it, so
    the muscle-tendon length and speed are the function and its derivative).

    Decisions:

    * A fresh model per call (building + ``initSystem`` is ~1 ms).
    * The initial ``activation`` and ``fiber_length`` are written into the
      state as given; ``equilibrateMuscles`` is *not* called.
    * ``manager.setIntegratorAccuracy(accuracy)``; the constraint tolerance
      (the prescribed motion is a Simbody constraint, so the coordinate is
      integrated and projected) defaults to ``min(accuracy, 1e-12)``:
      with Simbody's default (= accuracy) the coordinate strays from the
      function by up to ~1e-10 m at accuracy 1e-8.
    * The result is recorded by successive ``manager.integrate(t)`` calls,
      one per output time (``t_out`` must be increasing and > ``t0``; a
      leading ``t_out == t0`` is taken from the initial state). Successive
      calls continue the same integrator (its step statistics accumulate),
      so sampling adds interpolation-free stops but no restarts.
    * OpenSim's Info log is switched to Warn for the run (its per-call report
      costs time); if ``count_steps``, the last ``integrate`` call runs at
      Info with a ``StringLogSink`` attached, and the cumulative "steps taken
      / attempted" is parsed from it (the integrator object itself is not
      wrapped in Python). The log level is restored afterwards.

    Returns a dict: ``t``, ``activation``, ``fiber_length``, ``tendon_force``,
    ``mtu_length`` (OpenSim's path length) and ``excitation`` (the control
    OpenSim used), arrays over ``t_out``; ``wall_time`` (s, the integration
    only, model building excluded); ``build_time`` (s); ``steps_taken`` and
    ``steps_attempted`` (int or None).
    """
    _require()
    p = _params_dict(params)
    t_out = np.asarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size == 0 or np.any(np.diff(t_out) <= 0) or t_out[0] < t0:
        raise ValueError("t_out must be a non-empty increasing 1-D array starting at or after t0")
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}; known: {sorted(INTEGRATORS)}")

    tb = time.perf_counter()
    model, coord, muscle = _build_model(p, length_function(mtu_length), excitation_function(excitation))
    state = model.initSystem()
    state.setTime(float(t0))
    muscle.setStateVariableValue(state, "activation", float(initial_activation))
    muscle.setStateVariableValue(state, "fiber_length", float(initial_fiber_length))
    manager = osim.Manager(model)
    manager.setIntegratorMethod(getattr(osim.Manager, INTEGRATORS[integrator]))
    manager.setIntegratorAccuracy(float(accuracy))
    manager.setIntegratorConstraintTolerance(float(min(accuracy, 1e-12) if constraint_tolerance is None else constraint_tolerance))
    build_time = time.perf_counter() - tb

    n = t_out.size
    rec = {k: np.empty(n) for k in ("t", "activation", "fiber_length", "tendon_force", "mtu_length", "excitation")}

    def record(i, s):
        model.realizeDynamics(s)  # tendon force is a Dynamics-stage quantity
        rec["t"][i] = s.getTime()
        rec["activation"][i] = muscle.getStateVariableValue(s, "activation")
        rec["fiber_length"][i] = muscle.getStateVariableValue(s, "fiber_length")
        rec["tendon_force"][i] = muscle.getTendonForce(s)
        rec["mtu_length"][i] = muscle.getLength(s)
        rec["excitation"][i] = muscle.getControl(s)

    old_level = osim.Logger.getLevelString()
    sink = None
    steps = (None, None)
    try:
        osim.Logger.setLevelString("warn")
        tw = time.perf_counter()
        manager.initialize(state)
        i0 = 0
        if t_out[0] == t0:
            record(0, manager.getState())
            i0 = 1
        for i in range(i0, n):
            if count_steps and i == n - 1:
                sink = osim.StringLogSink()
                osim.Logger.addSink(sink)
                osim.Logger.setLevelString("info")
            s = manager.integrate(float(t_out[i]))
            if count_steps and i == n - 1:
                osim.Logger.setLevelString("warn")
            record(i, s)
        wall = time.perf_counter() - tw
        if sink is not None:
            found = _STEPS_RE.findall(sink.getString())
            if found:
                steps = (int(found[-1][0]), int(found[-1][1]))
    finally:
        if sink is not None:
            osim.Logger.removeSink(sink)
        osim.Logger.setLevelString(old_level)
    rec.update(wall_time=wall, build_time=build_time, steps_taken=steps[0], steps_attempted=steps[1])
    return rec


# ---------------------------------------------------------------------------
# OpenSim's own equilibrium
# ---------------------------------------------------------------------------
def equilibrium(params: Any, activation: float, mtu_length: float, repeat: int = 1) -> dict[str, Any]:
    """OpenSim's initial fiber equilibrium (``Model.equilibrateMuscles``) at one state.

    For the Deprecated class this is
    ``ActivationFiberLengthMuscle_Deprecated::computeInitialFiberEquilibrium``,
    which calls the class's ``computeIsometricForce`` (an iterative solve with
    OpenSim's own tolerance -- its fiber velocity residual is *not* zero to
    machine precision, which is why the result also reports it).

    The muscle-tendon speed is zero, the activation is set in the state
    (excitation = activation, irrelevant to the equilibrium). Returns
    ``fiber_length`` (m), ``fiber_velocity`` (OpenSim's fiber velocity at that
    fiber length, m/s: the residual), ``tendon_force`` (N), ``time_per_call``
    (s, best of ``repeat`` calls on a fresh copy of the state, model building
    excluded). Raises ``RuntimeError`` if OpenSim throws or returns a
    non-finite length.
    """
    _require()
    p = _params_dict(params)
    model, coord, muscle = _build_model(p)
    state0 = model.initSystem()
    coord.setValue(state0, float(mtu_length), False)
    coord.setSpeedValue(state0, 0.0)
    muscle.setStateVariableValue(state0, "activation", float(activation))
    muscle.setStateVariableValue(state0, "fiber_length", p["optimal_fiber_length"])
    best = math.inf
    for _ in range(max(1, int(repeat))):
        s = osim.State(state0)
        t0 = time.perf_counter()
        try:
            model.equilibrateMuscles(s)
        except Exception as exc:  # OpenSim raises RuntimeError-like SWIG exceptions
            raise RuntimeError(f"OpenSim equilibrateMuscles failed: {exc}") from exc
        best = min(best, time.perf_counter() - t0)
    lm = float(muscle.getStateVariableValue(s, "fiber_length"))
    if not math.isfinite(lm):
        raise RuntimeError(f"OpenSim equilibrateMuscles returned fiber length {lm}")
    model.realizeVelocity(s)
    controls = model.updControls(s)
    controls.set(0, float(activation))
    model.setControls(s, controls)
    model.realizeAcceleration(s)
    return {
        "fiber_length": lm,
        "fiber_velocity": float(muscle.getStateVariableDerivativeValue(s, "fiber_length")),
        "tendon_force": float(muscle.getTendonForce(s)),
        "time_per_call": best,
    }
