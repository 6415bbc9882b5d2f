"""Forward simulation in JAX on diffrax: differentiable with respect to parameters, initial
state and the knot values of the inputs.

The states (activation, fiber length) are integrated with an adaptive
Runge-Kutta method of diffrax (``"tsit5"`` by default, ``"dopri5"`` the
core's own method, ``"kvaerno5"`` an L-stable implicit one for the stiff
regime of low activation and a stiff tendon) under a PI step-size controller
with the core's tolerances (``rtol``; ``atol`` on the activation and
``atol * optimal_fiber_length`` on the fiber length).

Discontinuities (a decision, measured in ``tests/test_jax_simulate.py``):

* Inputs: every knot of either signal (an excitation step, a kink of a
  linear length, a knot of a cubic one) is a jump time of diffrax's
  ``ClipStepSizeController``: a step ends just before it and the next starts
  just after, so no step straddles a jump of the inputs or of their slope.
* The model's kinks (docs/model.md and docs/opensim4.md list them) are
  located as the core locates them (``crates/thelen/src/simulate.rs``): no
  accepted step straddles one, to SWITCH_TOL (1e-10) in the switching
  functions' natural units. ``thelen.jax.kinks`` does it with two wrappers
  of diffrax's pieces: the solver freezes each step's branches to the side
  of every kink its start is on (``opensim2.rates``/``opensim4.rates``/
  ``opensim3.rates`` with ``side``), so that every stage of a step, those at its ends included,
  evaluates one smooth branch; the step-size controller rejects a step
  that takes a switching function across zero and re-proposes it to end at
  the crossing (secant, then regula falsi), so the next step starts on the
  kink, on the new side. The alternative, diffrax's events with a restart
  per kink, was not taken: it ends the solve at each event (a Python loop
  of solves of unknown count cannot run under ``jit``/``vmap``).
  Measured on the benchmark scenarios (0.3 s of the soleus, against the
  core with events on at rtol 1e-12), at rtol 1e-10: before (the kinks
  left to the error controller, which had to run 10x tighter than asked
  because its error estimate across a kink is unreliable) 5.7e-9..1.8e-8
  of the peak tendon force in 727..840 steps; now, at the plain rtol,
  5.9e-10..9.1e-10 in 502..561 steps (tsit5, dopri5, both formulations).
  A crossing is looked for at the step's end and at its stages (a
  switching function that crossed and came back within one step would
  otherwise leave the step on a frozen branch past its kink: on one of
  bench_jax's 10,000 random muscles at rtol 1e-6 that had cost 0.11 F0).
  The cost of a crossing is about 4 step attempts.

OpenSim 3.x's formulations (``"opensim3"``, ``"opensim3.0"``) integrate
their own activation rule (``thelen.jax.opensim3``); the clamps of the
excitation it adds are kinks in time, not in the state, left to the input
signals' knots and the step-size control as the core leaves them. Measured
on a 0.3 s soleus scenario with the excitation at 0 for 0.1 s, then above 1
and below 0 (``tests/test_jax_opensim3.py``), at rtol 1e-10 against the
core at 1e-12: fiber length 5e-11, activation 3e-10, tendon force 2e-10 to
6e-10 of its peak, in 560-590 steps (tsit5).

Gradients: reverse mode (``jax.grad``, ``jax.vjp``) by diffrax's recursive
checkpointing (default, ``mode="reverse"``); forward mode (``jax.jvp``,
``jax.jacfwd``) needs ``mode="forward"``. Both differentiate the discrete
solution (discretize-then-optimize; every time the controllers choose is
``stop_gradient``-ed). Since the right-hand side is continuous at a kink
the exact sensitivity has no jump there, and with every kink a step end no
stage uses the Jacobian of the wrong branch, so both agree with central
differences of the core to 1e-7 at rtol 1e-10 (tested to 1e-5). Forward
and reverse mode agree to 1e-9 across kinks (tested; measured 2e-10) when
reverse mode replays exactly the forward pass's steps: the step decisions
(accept or reject, landed or not) are thresholds, and a recomputation
compiled differently by XLA can round across one and take other steps
(that, not the kinks, was what left the two ~1e-5 apart before). So
reverse mode keeps a checkpoint at every step, up to ``checkpoints``
steps (default ``min(max_steps, 10_000)``; about 4 KB per step and muscle
while differentiating); beyond them it recomputes between checkpoints and
the agreement may fall to the tolerance's.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, Literal, Sequence

import diffrax
import optimistix
import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, kinks, opensim2, opensim4
from ._formulations import module_of
from ._params import MuscleParams4, as_jax
from .equilibrium import equilibrium_fiber_length
from .signal import Signal, as_signal

__all__ = ["simulate", "SimulationResult", "SIM_OUTPUTS", "SIM_OUTPUTS_OPENSIM4", "SOLVERS"]

_INPUTS = ("activation", "fiber_length", "excitation", "mtu_length", "mtu_speed")
SIM_OUTPUTS: tuple[str, ...] = _INPUTS + opensim2.OUTPUTS
SIM_OUTPUTS_OPENSIM4: tuple[str, ...] = _INPUTS + opensim4.OUTPUTS
#: Reverse mode's default number of checkpoints (one per step up to this many; see the module docstring).
CHECKPOINTS = 10_000
SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8, "kvaerno5": diffrax.Kvaerno5}


@jax.tree_util.register_pytree_node_class
class SimulationResult:
    """Trajectories (a pytree): ``t`` (T,), per quantity (T,) or (N, T) (``result[name]`` or
    ``result.name``); ``n_steps``, ``n_accepted``, ``n_rejected`` per muscle; ``result_code``
    (diffrax's, 0 = success) per muscle; ``success`` and ``status`` (strings) on concrete results.
    After a failure a muscle's values are NaN from the first output time it did not reach."""

    def __init__(self, t, data, n_steps, n_accepted, n_rejected, result_code):
        self.t = t
        self.data = data
        self.n_steps = n_steps
        self.n_accepted = n_accepted
        self.n_rejected = n_rejected
        self.result_code = result_code

    def tree_flatten(self):
        return (self.t, self.data, self.n_steps, self.n_accepted, self.n_rejected, self.result_code), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(*children)

    def __getitem__(self, name):
        return self.data[name]

    def __getattr__(self, name):
        if name.startswith("__") or name == "data":
            raise AttributeError(name)
        try:
            return self.data[name]
        except KeyError:
            raise AttributeError(f"SimulationResult has no quantity {name!r}; quantities are {', '.join(self.data)}") from None

    def __iter__(self):
        return iter(self.data)

    def keys(self):
        return self.data.keys()

    @property
    def success(self) -> bool:
        return bool(np.all(np.asarray(self.result_code) == 0))

    @property
    def status(self) -> list[str]:
        codes = np.atleast_1d(np.asarray(self.result_code))
        return ["success" if c == 0 else f"failed: {_RESULT_TEXT.get(int(c), 'diffrax result code ' + str(int(c)))}" for c in codes]


def _result_texts() -> dict[int, str]:
    """diffrax's result codes (diffrax.RESULTS), in words (its own names)."""
    try:
        return {int(item._value): name.replace("_", " ") for name, item in diffrax.RESULTS._name_to_item.items()}
    except Exception:  # pragma: no cover - another diffrax layout
        return {}


_RESULT_TEXT = _result_texts()


def _simulate_one(p, t, exc: Signal, mtu: Signal, a0, l0, rtol, atol, solver, max_steps, mode, jumps, checkpoints):
    """One muscle: states at t and every quantity there (a dict), plus the solver's statistics."""
    module = module_of(p)  # the activation rule is the formulation's (opensim3, opensim3.0: thelen.jax.opensim3)
    exc, mtu = exc.prepared(), mtu.prepared()  # the pieces' coefficients once, not at every stage

    def rhs(time, y, side):
        lmt, vmt = mtu.value_and_derivative(time)
        da, dl, g = module.rates(p, exc(time), y[0], y[1], lmt, vmt, side=side)
        return jnp.concatenate([jnp.stack([da, dl]), jax.lax.stop_gradient(g), jnp.zeros(1)])  # the tail: see kinks.KinkSolver

    def switches(time, y2):
        lmt, vmt = mtu.value_and_derivative(time)
        return module.rates(p, exc(time), y2[0], y2[1], lmt, vmt)[2]

    g0 = jax.lax.stop_gradient(switches(t[0], jnp.stack([a0, l0])))
    y0 = jnp.concatenate([jnp.stack([a0, l0]), g0, jnp.full(1, 2.0)])  # (a, l, g, crossing): see kinks.KinkSolver
    scale = jnp.concatenate([jnp.stack([jnp.asarray(atol, dtype=jnp.float64), atol * p.optimal_fiber_length]),
                             jnp.ones(module.N_SWITCHES + 1)])
    norm = _states_norm
    pid = diffrax.PIDController(rtol=rtol, atol=scale, pcoeff=0.3, icoeff=0.4, norm=norm)
    controller = kinks.KinkController(pid)  # type: ignore[call-arg, arg-type]  # diffrax's fields, read through properties
    if jumps is not None:
        controller = diffrax.ClipStepSizeController(controller, jump_ts=jumps)
    # the stage loop as diffrax picks it for a bare solver under each adjoint (it cannot see through the wrapper)
    scan_kind: Literal["lax", "bounded"] = "lax" if mode == "forward" else "bounded"
    if solver == "kvaerno5":
        inner = diffrax.Kvaerno5(scan_kind=scan_kind, root_finder=diffrax.VeryChord(rtol=rtol, atol=scale, norm=norm))  # type: ignore[arg-type]  # per-state atol
    else:
        inner = SOLVERS[solver](scan_kind=scan_kind)
    # reverse mode: a checkpoint at every step up to `checkpoints` (see the module docstring)
    adjoint = diffrax.ForwardMode() if mode == "forward" else diffrax.RecursiveCheckpointAdjoint(checkpoints)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rhs), kinks.KinkSolver(inner, switches), t0=t[0], t1=t[-1], dt0=None, y0=y0,
        args=None, saveat=diffrax.SaveAt(ts=t, fn=_states), stepsize_controller=controller,
        max_steps=max_steps, adjoint=adjoint, throw=False,
    )
    ys = jnp.where(jnp.isfinite(sol.ys), sol.ys, jnp.nan)
    a, lm = ys[:, 0], ys[:, 1]
    u, lmt, vmt = exc(t), mtu(t), mtu.derivative(t)
    out = module.evaluate(p, a, lm, lmt, u, vmt)
    data = OrderedDict([("activation", a), ("fiber_length", lm), ("excitation", u), ("mtu_length", lmt), ("mtu_speed", vmt)])
    data.update(out)
    st = sol.stats
    return data, st["num_steps"], st["num_accepted_steps"], st["num_rejected_steps"], jnp.asarray(sol.result._value)


def _states(t, y, args):
    """What is saved at the output times: the two states (not the switching functions)."""
    return y[: kinks.N_STATES]


def _states_norm(x):
    """The error norm over the two states only (the switching functions carry no error)."""
    return optimistix.rms_norm(x[: kinks.N_STATES])


def simulate(
    params: Any,
    t: Any,
    excitation: Any,
    mtu_length: Any,
    initial_activation: Any = None,
    initial_fiber_length: Any = None,
    rtol: float = 1e-8,
    atol: float | None = None,
    *,
    solver: str = "tsit5",
    max_steps: int = 100_000,
    mode: str = "reverse",
    checkpoints: int | None = None,
    on_failure: str = "raise",
    outputs: Sequence[str] | None = None,
) -> SimulationResult:
    """Simulate one muscle or N muscles (as ``thelen.simulate``; the muscles are ``jax.vmap``-ed).

    ``params``: ``thelen.MuscleParams``/``MuscleParams4``/``MuscleParams3``/``MuscleParams30`` or their JAX pytrees; ``excitation``,
    ``mtu_length``: ``thelen.Signal``, ``thelen.jax.Signal`` (values may be traced), constants, or
    samples on ``t``; ``initial_activation``: default the excitation at t[0];
    ``initial_fiber_length``: default the equilibrium (differentiable, ``thelen.jax.equilibrium``).
    ``solver``: ``"tsit5"``, ``"dopri5"``, ``"dopri8"`` or ``"kvaerno5"``; ``mode``: ``"reverse"``
    or ``"forward"`` (for ``jax.jvp``/``jacfwd``); ``checkpoints``: reverse mode's (see the module
    docstring; default ``min(max_steps, CHECKPOINTS)``). ``on_failure="raise"`` raises SimulationError
    on a concrete failed result (under ``jit`` see ``result_code``).
    """
    _checks.require_x64()
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(map(repr, SOLVERS))}, got {solver!r}")
    if mode not in ("reverse", "forward"):
        raise ValueError(f"mode must be 'reverse' or 'forward', got {mode!r}")
    if on_failure not in ("raise", "return"):
        raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
    if not (isinstance(rtol, (int, float)) and 1e-13 <= rtol <= 0.1):
        raise ValueError(f"rtol must be a number in [1e-13, 0.1], got {rtol!r}")
    atol = rtol / 100 if atol is None else atol
    if not (isinstance(atol, (int, float)) and math.isfinite(atol) and 0 < atol <= 0.1):
        raise ValueError(f"atol must be a number in (0, 0.1], got {atol!r}")
    if not (isinstance(max_steps, int) and not isinstance(max_steps, bool) and max_steps >= 1):
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if checkpoints is None:
        checkpoints = min(max_steps, CHECKPOINTS)
    if not (isinstance(checkpoints, int) and not isinstance(checkpoints, bool) and 1 <= checkpoints <= max_steps):
        raise ValueError(f"checkpoints must be an integer in [1, max_steps], got {checkpoints!r}")
    p = as_jax(params)
    t_concrete = _checks.is_concrete(t)
    if t_concrete:
        from ..simulation import _check_t

        t = _check_t(np.asarray(t, dtype=float))
    t = jnp.asarray(t, dtype=jnp.float64)
    exc, n_exc = as_signal(excitation, t if t_concrete else None, "excitation")
    mtu, n_mtu = as_signal(mtu_length, t if t_concrete else None, "mtu_length")
    pshape = jnp.shape(p.optimal_fiber_length)
    if len(pshape) > 1:
        raise ValueError(f"params: a set of muscles must have fields of shape (N,), got {pshape}")
    counts = {c for c in (pshape[0] if pshape else None, n_exc, n_mtu) if c is not None}
    if len(counts) > 1:
        raise ValueError(f"params and signals disagree on the number of muscles: {sorted(counts)}")
    n = counts.pop() if counts else None
    all_outputs = SIM_OUTPUTS_OPENSIM4 if isinstance(p, MuscleParams4) else SIM_OUTPUTS
    if outputs is not None:
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        unknown = [k for k in outputs if k not in all_outputs]
        if unknown:
            raise ValueError(f"outputs: {unknown} are not quantities of a {p.formulation} simulation; they are {', '.join(all_outputs)}")
    knots = [s.times for s in (exc, mtu) if s.times is not None]
    jumps = jax.lax.stop_gradient(jnp.sort(jnp.concatenate(knots))) if knots else None

    def one(p, exc_values, mtu_values, a0, l0):
        e = Signal(exc.kind, exc.times, exc_values)
        m = Signal(mtu.kind, mtu.times, mtu_values)
        a0 = e(t[0]) if a0 is None else jnp.asarray(a0, dtype=jnp.float64)
        if l0 is None:
            l0 = equilibrium_fiber_length(p, a0, m(t[0]))
        return _simulate_one(p, t, e, m, a0, jnp.asarray(l0, dtype=jnp.float64), rtol, atol, solver, max_steps, mode, jumps, checkpoints)

    if n is None:
        data, ns, na, nr, code = one(p, exc.values, mtu.values, initial_activation, initial_fiber_length)
    else:
        p_n = type(p)(*(jnp.broadcast_to(jnp.asarray(v, dtype=jnp.float64), (n,)) for v in p))
        ia = None if initial_activation is None else jnp.broadcast_to(jnp.asarray(initial_activation, dtype=jnp.float64), (n,))
        il = None if initial_fiber_length is None else jnp.broadcast_to(jnp.asarray(initial_fiber_length, dtype=jnp.float64), (n,))
        in_axes = (0, 0 if n_exc is not None else None, 0 if n_mtu is not None else None, None if ia is None else 0, None if il is None else 0)
        data, ns, na, nr, code = jax.vmap(one, in_axes=in_axes)(p_n, exc.values, mtu.values, ia, il)
    if outputs is not None:
        keep = {"activation", "fiber_length", *outputs}
        data = OrderedDict((k, v) for k, v in data.items() if k in keep)
    result = SimulationResult(t, data, ns, na, nr, code)
    if on_failure == "raise" and _checks.is_concrete(code) and not result.success:
        from ..errors import SimulationError

        err = SimulationError(f"simulation failed: {'; '.join(s for s in result.status if s != 'success')}")
        err.result = result
        raise err
    return result
