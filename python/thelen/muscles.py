"""``thelen.Muscles``: N muscles advanced one fixed step at a time, for
co-simulation with a multibody engine (MuJoCo, your own), a controller or a
learning loop that owns the clock.

Each ``step(dt, excitation, mtu_length, mtu_speed)`` takes the inputs at
the current time t (what an engine knows there: the excitation it applies,
each tendon's length and lengthening speed) and advances every muscle to
t + dt with

* the excitation held over the step (a zero-order hold), and
* the muscle-tendon length following ``mtu_length + mtu_speed (s - t)``, a
  linear ramp at the given speed,

adaptively inside the step (the project's Dormand-Prince 5(4), its events
and domain checks: ``crates/thelen/src/stepper.rs``), then returns the
quantities asked for (``tendon_force`` by default) at t + dt. Each muscle's
step size carries over from one call to the next, so a sequence of steps is
``thelen.simulate`` of the piecewise-linear length through the same knots
(and the excitation as steps), equal to it within the tolerance.

A step is all or nothing: when a muscle fails, no state changes, a
``SimulationError`` (or ``InputError`` for a bad input) names the muscle and
why (its ``index``), and later steps are refused until ``set_state`` or
``reset``.
"""

from __future__ import annotations

import math
from typing import Any, Sequence, TypedDict

import numpy as np
from numpy.typing import NDArray

from . import _core
from ._broadcast import as_params, check_threads, column, param_columns
from ._numeric import real_array, refuse_bool, shown_value
from .errors import InputError
from .simulation import SIM_OUTPUTS_OF, check_options, equilibrium_fiber_length
from .params import OPENSIM4_FAMILY

__all__ = ["Muscles"]

#: The activation a set starts from when none is given (OpenSim 4.x's
#: ``default_activation`` of a Thelen2003Muscle), at least opensim4's a_min.
DEFAULT_ACTIVATION = 0.01


class _Options(TypedDict):
    """The stepping options, checked, as the core's ``Stepper`` takes them."""

    rtol: float
    atol: float
    h_max: float
    max_steps: int
    events: bool
    threads: int | None


class Muscles:
    """N muscles of one formulation (a ``MuscleParams``, ``MuscleParams4``,
    ``MuscleParams3`` or ``MuscleParams30`` of scalars: one muscle; of (N,)
    arrays: N), their states and the time.

    Parameters
    ----------
    params : MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30
    activation : float or (N,), optional
        The initial activation (default 0.01, OpenSim 4.x's default
        activation; for opensim4, opensim3 and opensim3.0 at least
        ``minimum_activation``).
    fiber_length : float or (N,), optional
        The initial fiber length, m. Default: the isometric equilibrium at
        ``activation`` and ``mtu_length`` (which must then be given).
    mtu_length : float or (N,), optional
        The muscle-tendon length for the default initial fiber length, and
        for ``reset()``.
    time : float
        The initial time, s.
    rtol, atol, h_max, max_steps, events
        As in ``thelen.simulate`` (applied inside each step).
    threads : int, optional
        Worker threads. Default: a set of up to 256 muscles is stepped on
        the calling thread (a step of them is too short to share: 92
        muscles at 1 ms measured 50 ms per simulated second alone, 57 ms on
        two cores), a larger one on all cores.
    outputs : sequence of str
        The quantities ``step`` returns, in this order (names of
        ``SIM_OUTPUTS`` / ``SIM_OUTPUTS_OPENSIM4``); default
        ``("tendon_force",)``.
    names : sequence of str, optional
        Muscle names (kept, and for messages).

    >>> import thelen
    >>> soleus = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05,
    ...                               tendon_slack_length=0.25, pennation_angle_at_optimal=0.43633231)
    >>> m = thelen.Muscles(soleus, activation=0.2, mtu_length=0.30)
    >>> for _ in range(100):  # 0.1 s at 1 ms, full excitation, a lengthening unit
    ...     force = m.step(0.001, 1.0, 0.30 + 0.02 * m.time, 0.02)
    >>> print(f"t = {m.time:.3f} s, tendon force {force[0]:.1f} N, activation {m.activation[0]:.3f}")
    t = 0.100 s, tendon force 3206.1 N, activation 0.984
    """

    def __init__(
        self,
        params: Any,
        activation: Any = None,
        fiber_length: Any = None,
        *,
        mtu_length: Any = None,
        time: float = 0.0,
        rtol: float = 1e-8,
        atol: float | None = None,
        h_max: float | None = None,
        max_steps: int = 1_000_000,
        events: bool = True,
        outputs: Sequence[str] = ("tendon_force",),
        threads: int | None = None,
        names: Sequence[str] | None = None,
    ) -> None:
        params = as_params(params)
        if len(params.shape) > 1:
            raise ValueError(f"params: a set of muscles must have fields of shape (N,), got {params.shape}")
        self._single = not params.shape
        n = 1 if self._single else params.shape[0]
        if names is not None and len(names) != n:
            raise ValueError(f"names: {len(names)} names for {n} muscles")
        rtol, atol, h_max_f, max_steps, events = check_options(rtol, atol, h_max, max_steps, events)
        if isinstance(outputs, str):
            outputs = (outputs,)
        known = SIM_OUTPUTS_OF[params.formulation]
        unknown = [k for k in outputs if k not in known]
        if unknown or not outputs:
            raise ValueError(f"outputs: {unknown or 'none'} are not quantities of a {params.formulation} muscle; they are {', '.join(known)}")
        if isinstance(time, (bool, np.bool_)) or not (isinstance(time, (int, float, np.floating, np.integer)) and math.isfinite(time)):
            raise InputError(f"time must be a finite number (s), got {shown_value(time)}", field="time", expected="a finite number (s)")
        self.params = params
        self.names = list(names) if names is not None else None
        self.outputs = tuple(outputs)
        self._options = _Options(rtol=float(rtol), atol=float(atol), h_max=h_max_f, max_steps=int(max_steps), events=bool(events),
                                 threads=check_threads(threads))
        self._mtu_length = mtu_length
        if activation is None:
            activation = DEFAULT_ACTIVATION
            if params.formulation in OPENSIM4_FAMILY:
                activation = np.maximum(DEFAULT_ACTIVATION, params._values["minimum_activation"])
        self._activation0 = activation
        self._time0 = float(time)
        a = self._column("activation", activation, n)
        lm = self._initial_fiber_length(a, fiber_length, mtu_length, n)
        self._start(a, lm, float(time))

    # -- stepping ------------------------------------------------------------------
    def step(self, dt: float, excitation: Any, mtu_length: Any, mtu_speed: Any = 0.0,
             out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Advance every muscle by ``dt`` (s) under the inputs at the current
        time (scalars, or one value per muscle); returns the ``outputs`` at
        the new time: shape (N,) for one quantity, (Q, N) for several, written
        into ``out`` (a float64 array of that shape) when given."""
        return self._core.step(dt, excitation, mtu_length, mtu_speed, out)

    # -- state -------------------------------------------------------------------------
    def __len__(self) -> int:
        return 1 if self._single else int(self.params.shape[0])

    @property
    def formulation(self) -> str:
        return self.params.formulation

    @property
    def time(self) -> float:
        """The time of the states, s."""
        return self._core.time

    @property
    def activation(self) -> np.ndarray:
        """Each muscle's activation, shape (N,) (a copy)."""
        return self._core.activation

    @property
    def fiber_length(self) -> np.ndarray:
        """Each muscle's fiber length, m, shape (N,) (a copy)."""
        return self._core.fiber_length

    @property
    def failure(self) -> str | None:
        """Why stepping stopped (a message), or None."""
        return self._core.failure

    @property
    def last_stats(self) -> dict[str, int]:
        """The work of the last step, summed over the muscles (n_fev, ...)."""
        return self._core.last_stats

    def set_state(self, activation: Any = None, fiber_length: Any = None, time: float | None = None) -> None:
        """New states (each default: unchanged) and time: a fresh start (step sizes chosen anew, a failure forgotten)."""
        n = len(self)
        a = self._core.activation if activation is None else self._column("activation", activation, n)
        lm = self._core.fiber_length if fiber_length is None else self._column("fiber_length", fiber_length, n)
        t = self._core.time if time is None else time
        if isinstance(t, (bool, np.bool_)) or not (isinstance(t, (int, float, np.floating, np.integer)) and math.isfinite(t)):
            raise InputError(f"time must be a finite number (s), got {shown_value(t)}", field="time", expected="a finite number (s)")
        self._core.set_state(a, lm, float(t))

    def reset(self, mtu_length: Any = None, activation: Any = None, time: float | None = None) -> None:
        """Back to the isometric equilibrium at ``activation`` (default: the
        initial one) and ``mtu_length`` (default: the constructor's), at
        ``time`` (default: the initial time)."""
        n = len(self)
        a = self._column("activation", self._activation0 if activation is None else activation, n)
        mtu = self._mtu_length if mtu_length is None else mtu_length
        if mtu is None:
            raise ValueError("mtu_length: reset() needs the muscle-tendon length of the equilibrium (none was given to Muscles)")
        lm = self._initial_fiber_length(a, None, mtu, n)
        self._core.set_state(a, lm, self._time0 if time is None else float(time))

    def copy(self) -> "Muscles":
        """An independent copy that continues exactly as this one would (states, time, step sizes, failure)."""
        new = object.__new__(Muscles)
        new.__dict__.update(self.__dict__)
        new._core = self._core.copy()
        new.step = new._core.step  # type: ignore[method-assign]
        return new

    __copy__ = copy

    def __deepcopy__(self, memo: dict) -> "Muscles":
        return self.copy()

    def __getstate__(self) -> dict:
        if self._core.failure is not None:
            raise ValueError(f"cannot pickle a set of muscles whose stepping failed ({self._core.failure}); set_state or reset first")
        d = {k: v for k, v in self.__dict__.items() if k not in ("_core", "step")}
        d["_state"] = (self._core.activation, self._core.fiber_length, self._core.time, self._core.h_next)
        return d

    def __setstate__(self, d: dict) -> None:
        a, lm, t, h = d.pop("_state")
        self.__dict__.update(d)
        self._start(a, lm, float(t))
        self._core.set_h_next(h)

    def _start(self, activation: np.ndarray, fiber_length: np.ndarray, time: float) -> None:
        """The core's stepper for these states at ``time``, and the instance's ``step`` bound to it."""
        params, n = self.params, len(self)
        shape = () if self._single else params.shape
        o = self._options
        known = SIM_OUTPUTS_OF[params.formulation]
        self._core = _core.Stepper(
            params.formulation, param_columns(params, shape), n, activation, fiber_length, time, o["rtol"], o["atol"],
            column(np.asarray(o["atol"] * params._values["optimal_fiber_length"]), shape), o["h_max"], o["max_steps"],
            o["events"], [known.index(k) for k in self.outputs], o["threads"],
        )
        # the lean path: the instance's step is the core's own (the method below documents it)
        self.step = self._core.step  # type: ignore[method-assign]

    def __repr__(self) -> str:
        return f"Muscles({len(self)} {self.formulation} muscle(s) at t = {self.time!r} s, outputs {list(self.outputs)})"

    # -- helpers -------------------------------------------------------------------------
    @staticmethod
    def _column(name: str, x: Any, n: int) -> np.ndarray:
        refuse_bool(name, x)
        arr = real_array(name, x, f"a real number or {n} of them")  # InputError for 10**400, strings, None, complex
        if arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, n)):
            raise ValueError(f"{name}: expected a scalar or {n} values, got shape {arr.shape}")
        return np.ascontiguousarray(np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (n,)), dtype=np.float64)

    def _initial_fiber_length(self, a: np.ndarray, fiber_length: Any, mtu_length: Any, n: int) -> np.ndarray:
        if fiber_length is not None:
            return self._column("fiber_length", fiber_length, n)
        if mtu_length is None:
            raise ValueError("fiber_length: give the initial fiber length, or mtu_length to start at the isometric equilibrium")
        lmt = self._column("mtu_length", mtu_length, n)
        p = self.params if not self._single else self.params
        eq = equilibrium_fiber_length(p, a if not self._single else a[0], lmt if not self._single else lmt[0])
        return self._column("fiber_length", eq, n)
