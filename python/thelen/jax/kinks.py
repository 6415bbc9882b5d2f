"""The model's kinks in a diffrax integration: no accepted step straddles one.

The right-hand side of the muscle (``opensim2.rates`` / ``opensim4.rates`` / ``opensim3.rates``)
is continuous but only piecewise smooth in the state: its formulas change
where one of the switching functions g_k (the core's, ``simulate::switches_of``
in ``crates/thelen/src/simulate.rs`` and ``crates/thelen/src/opensim4/lanes.rs``;
docs/model.md and docs/opensim4.md list the kinks) crosses zero. Two pieces
keep every accepted step on one smooth piece, as the core's event location
does:

* :class:`KinkSolver` wraps a Runge-Kutta solver. The integrated state is
  (a, l, g_0 .. g_9, c): after each step it writes the switching functions
  at the step's end into the state (taken from the last stage of a
  first-same-as-last solver: no extra evaluation; they carry no gradient),
  with c the secant estimate of where in the step a switching function
  crossed zero (a fraction of the step; 2 for none), and it freezes the branches
  of each step (the ``side`` argument of ``rates``) to the side of every
  kink that the state at the step's start is on, so that every stage of a
  step, including those at its two ends, evaluates one smooth branch. A
  step that ends on a kink (|g_k| <= SWITCH_TOL after starting off it) has
  landed there: the next step takes the other side (as the core: the
  trajectory crosses), and the first-same-as-last stage is evaluated anew
  whenever a side changes, so that its derivative is the new branch's.
  A switching function within SWITCH_TOL of zero has no side of its own
  (the state is on the kink to that tolerance): the side stays as it was.
  After a jump of the inputs (an excitation step) the switching functions
  in the state are stale (u - a jumps with u): the step evaluates them
  anew at its start.
* :class:`KinkController` wraps the error controller. When a step that the
  error control would accept takes a switching function from one side to
  the other (beyond SWITCH_TOL), it rejects the step and proposes one
  ending at the solver's secant estimate of the crossing (linear in g
  between the step's two ends); a step that falls short is accepted and the
  next one aims between its end and the far end of the bracket (regula
  falsi, with the Illinois halving when steps fall short again), one that
  overshoots is rejected and shortened again, until a step ends within
  SWITCH_TOL of the kink (measured: about 4 attempts per crossing). Steps rejected by
  the error control are also clipped to the crossing. After a landing the
  next step is proposed no shorter than the one the error control had
  wanted before the kink intervened (so a kink does not make the step size
  grow back from a tiny landing step). Steps shorter than a few ulp of t
  are never rejected for a crossing (the crossing is then inside that
  ulp-sized step).

All times chosen here are stop_gradient-ed, as diffrax's own controller's
are: the solution is differentiated on its grid (discretize, then
differentiate). Since the right-hand side is continuous at a kink, the
sensitivity has no jump there, and a grid with a step end on the kink
gives the sensitivity of the exact solution up to the tolerance: no stage
of any step evaluates the Jacobian of the wrong branch.
"""

from __future__ import annotations

from typing import Any, Callable

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["KinkSolver", "KinkController", "SWITCH_TOL", "N_STATES"]

#: |g| at or below this (in each switching function's natural units) has no side: as the core's
#: ``SWITCH_TOL`` (crates/thelen/src/simulate.rs).
SWITCH_TOL = 1e-10
#: The integrated states ahead of the switching functions: activation, fiber length.
N_STATES = 2


def switches_of(y):
    """The switching functions in an integrated state (a, l, g_0 .. g_9, crossing)."""
    return y[N_STATES:-1]


def crossing_of(y):
    """Where the step that ended in this state crossed a kink, as a fraction of the step (> 1: none)."""
    return y[-1]


def sides(g):
    """The side of each switching function: -1, +1, or 0 within SWITCH_TOL of zero (or not a number)."""
    return jnp.where(jnp.abs(g) > SWITCH_TOL, jnp.sign(g), 0.0)


class KinkSolver(diffrax.AbstractAdaptiveSolver):
    """A Runge-Kutta ``solver`` stepping the state (a, l, g) with the branches frozen per step.

    The term's vector field is called with the step's sides as its ``args`` and returns (da/dt,
    dl/dt, g): the tail of its value is not a derivative but the switching functions themselves, so
    that the last stage of a first-same-as-last solver (Tsit5, Dopri5, Kvaerno5), the vector field
    at the step's end, carries them (no extra evaluation); the states' tail is overwritten with them
    after each step. ``switches(t, y2)`` computes them for the other solvers."""

    solver: diffrax.AbstractAdaptiveSolver
    switches: Callable[[Any, Any], Any] = eqx.field(static=True)

    @property
    def stage_times(self):
        """The stages' times as fractions of the step (0 first), or None where the solver has no tableau."""
        tab = getattr(self.solver, "tableau", None)
        c = getattr(tab, "c", None)
        if c is None:
            return None
        return np.concatenate([[0.0], np.asarray(c, dtype=float)])

    @property
    def fsal(self) -> bool:
        """Whether the inner solver keeps its last stage (first same as last) as its state."""
        return bool(getattr(getattr(self.solver, "tableau", None), "fsal", False))

    @property
    def term_structure(self):
        return self.solver.term_structure

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    @property
    def term_compatible_contr_kwargs(self):
        return self.solver.term_compatible_contr_kwargs

    def order(self, terms):
        return self.solver.order(terms)

    def strong_order(self, terms):
        return self.solver.strong_order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        side = sides(switches_of(y0))
        return self.solver.init(terms, t0, t1, y0, side), side, jnp.asarray(False)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner, side, fresh = solver_state
        # after a jump of the inputs the switching functions in the state are stale (u - a jumps with u)
        g0 = jax.lax.cond(eqxi.unvmap_any(made_jump), lambda: jax.lax.stop_gradient(self.switches(t0, y0[:N_STATES])),
                          lambda: switches_of(y0))
        s0 = sides(g0)
        side = jnp.where(s0 != 0.0, s0, side)
        y1, y_error, dense_info, inner, result = self.solver.step(terms, t0, t1, y0, side, inner, made_jump | fresh)
        if self.fsal:  # the last stage is the vector field at (t1, y1), whose tail is g there
            g1 = switches_of(inner[1])
        else:
            g1 = self.switches(t1, y1[:N_STATES])
        g1 = jax.lax.stop_gradient(g1)
        s1 = sides(g1)
        # a crossing (beyond SWITCH_TOL on both sides): the secant estimate of where, as a fraction of the step
        cross = (s0 != 0.0) & (s1 == -s0)
        frac = jnp.min(jnp.where(cross, g0 / jnp.where(cross, g0 - g1, 1.0), 2.0))
        # ... also at the stages (the tails of their increments are h g there): a switching function
        # that crosses and comes back within a step would otherwise leave the whole step on the
        # frozen branch past its kink
        c = self.stage_times
        if c is not None and isinstance(dense_info, dict) and "k" in dense_info:
            h = t1 - t0
            gs = jax.lax.stop_gradient(switches_of(dense_info["k"].T).T) / jnp.where(h > 0, h, 1.0)  # (stages, n)
            ci = jnp.asarray(c, dtype=g0.dtype)[:, None]
            # the inner stages only: those at the step's end see the end's state to its local error,
            # and its crossing is the end's (a decision on that difference would hang on roundoff)
            at = (s0 != 0.0) & (sides(gs) == -s0) & (ci > 0.0) & (ci < 1.0)  # (stages, n)
            f_stage = ci * g0 / jnp.where(at, g0 - gs, 1.0)
            frac = jnp.minimum(frac, jnp.min(jnp.where(at, f_stage, 2.0)))
        y1 = jnp.concatenate([y1[:N_STATES], g1, frac[None]])
        if y_error is not None:
            y_error = jnp.concatenate([y_error[:N_STATES], jnp.zeros(y1.shape[0] - N_STATES, dtype=y1.dtype)])
        landed = (s0 != 0.0) & (s1 == 0.0)
        new_side = jnp.where(s1 != 0.0, s1, jnp.where(landed, -s0, side))
        return y1, y_error, dense_info, (inner, new_side, jnp.any(new_side != side)), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


class _KinkState(eqx.Module):
    inner: Any
    h_free: Any  # the step the error control wanted when a kink first shortened it (0: none pending)
    t_far: Any  # the far end of the bracket of the kink being located (inf: none) ...
    g_far: Any  # ... the switching functions there ...
    n_short: Any  # ... and how many steps have fallen short of it since (Illinois)


class KinkController(diffrax.AbstractAdaptiveStepSizeController):
    """Wraps an adaptive ``controller`` (diffrax.PIDController): steps that cross a kink are rejected
    and re-proposed to end on it (see the module docstring). Reads the switching functions from the
    states (a, l, g) that :class:`KinkSolver` writes."""

    controller: diffrax.AbstractAdaptiveStepSizeController

    @property  # type: ignore[misc]
    def rtol(self):  # a property over diffrax's abstract field, as its ClipStepSizeController has
        return self.controller.rtol

    @property  # type: ignore[misc]
    def atol(self):  # a property over diffrax's abstract field, as its ClipStepSizeController
        return self.controller.atol

    @property  # type: ignore[misc]
    def norm(self):  # as rtol
        return self.controller.norm

    def wrap(self, direction):
        return KinkController(self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t1, inner = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        dtype = jnp.result_type(t0)
        zero = jnp.zeros((), dtype=dtype)
        return t1, _KinkState(inner, zero, zero + jnp.inf, jnp.zeros_like(switches_of(y0)), jnp.zeros((), dtype=jnp.int32))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        st = controller_state
        keep, next_t0, next_t1, made_jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, st.inner)
        g0 = jax.lax.stop_gradient(switches_of(y0))
        g1 = jax.lax.stop_gradient(switches_of(y1_candidate))
        s0, s1 = sides(g0), sides(g1)
        h = t1 - t0
        tiny = h <= 8.0 * jnp.finfo(jnp.result_type(t0)).eps * jnp.maximum(jnp.abs(t1), 1.0)
        frac = jax.lax.stop_gradient(crossing_of(y1_candidate))
        any_cross = (frac <= 1.0) & ~tiny
        t_kink = jax.lax.stop_gradient(t0 + jnp.clip(frac, 0.0, 1.0) * h)
        t_kink = jnp.maximum(t_kink, jnp.nextafter(t0, jnp.inf))
        # an acceptable step across a kink: rejected, redone to end at the crossing; a rejected one: clipped to it
        reject_kink = keep & any_cross
        h_free = jnp.where(reject_kink & (st.h_free == 0.0), h, st.h_free)
        inner = jax.tree_util.tree_map(lambda old, new: jnp.where(reject_kink, old, new), st.inner, inner)
        keep = keep & ~any_cross
        next_t0 = jnp.where(reject_kink, t0, next_t0)
        next_t1 = jnp.where(any_cross, jnp.minimum(jnp.where(reject_kink, t_kink, next_t1), t_kink), next_t1)
        # a step accepted short of the kink being located: aim between its end and the bracket's far end
        # (regula falsi with the Illinois halving of the far value each time a step falls short again)
        g_far = st.g_far * jnp.where(st.n_short > 0, 0.5 ** st.n_short.astype(g1.dtype), 1.0)
        aim_k = keep & jnp.isfinite(st.t_far) & (st.t_far > t1) & (s1 != 0.0) & (sides(st.g_far) == -s1)
        aiming = jnp.any(aim_k)
        frac_far = jnp.min(jnp.where(aim_k, g1 / jnp.where(aim_k, g1 - g_far, 1.0), 1.0))
        aim = jax.lax.stop_gradient(t1 + jnp.clip(frac_far, 0.0, 1.0) * jnp.where(aiming, st.t_far - t1, 0.0))
        next_t1 = jnp.where(aiming, jnp.minimum(next_t1, jnp.maximum(aim, jnp.nextafter(t1, jnp.inf))), next_t1)
        # an accepted step that landed on a kink: the next one as long as the error control wanted
        landed = keep & (h_free > 0.0) & jnp.any((s0 != 0.0) & (s1 == 0.0))
        next_t1 = jnp.where(landed, jnp.maximum(next_t1, next_t0 + h_free), next_t1)
        h_free = jnp.where(keep & (landed | ~jnp.any(s1 == 0.0)) & ~aiming, 0.0, h_free)
        # the bracket: set by a crossing attempt, kept while aiming, dropped otherwise on acceptance
        t_far = jnp.where(any_cross, t1, jnp.where(keep & ~aiming, jnp.inf, st.t_far))
        g_far_new = jnp.where(any_cross, g1, st.g_far)
        n_short = jnp.where(any_cross | (keep & ~aiming), 0, st.n_short + jnp.where(aiming, 1, 0)).astype(jnp.int32)
        return keep, next_t0, next_t1, made_jump, _KinkState(inner, h_free, t_far, g_far_new, n_short), result
