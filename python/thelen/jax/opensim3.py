"""The ``"opensim3"`` and ``"opensim3.0"`` muscles at one instant in JAX: docs/opensim3.md.

OpenSim 3.x computed the fiber, the tendon, every curve and every clamp as
OpenSim 4.6 does, so these are ``thelen.jax.opensim4`` with what differs
replaced, in the vocabulary of ``crates/thelen/src/opensim3`` and
``thelen.reference_opensim3`` (the literal oracle):

* the activation rule, one function per rule (docs/opensim3.md §2):
  :func:`activation_rate_31` (3.1-3.3: the 4.x rule at the excitation
  clamped to [a_min, 1], :func:`clamped_excitation_31`) and
  :func:`activation_rate_30` (3.0: the rescaled activation
  a_hat = (a_bar - a_min)/(1 - a_min) against the excitation clamped to
  [0, 1], the deactivation time constant multiplied by 0.5 + 1.5 a_hat);
* the series stiffness without OpenSim 4.5.1's guard (:func:`series_stiffness`, §3).

The parameters are ``thelen.jax.MuscleParams3`` / ``MuscleParams30``
(opensim4's fields; subclasses of ``thelen.jax.MuscleParams4``, so the
isometric equilibrium, which depends on the fiber alone, is opensim4's);
the rule follows the params' ``formulation``.

Kinks (for ``rates`` and ``thelen.jax.kinks``): opensim4's ten switching
functions, in the core's order (``crates/thelen/src/opensim3/lanes.rs``).
3.1-3.3's lanes are 4.x's at the clamped excitation, so their switching
function 6 is u_c - a_bar; 3.0's is u_c - a_hat (the sign that picks the
time constant). The clamps of the excitation (at a_min, 0 or 1) are kinks
in time, not in the state: as in the core, they are left to the step-size
control as any kink of an input signal (a knot of a steps or linear
excitation is a step end anyway). The initial state of a simulation is as
``thelen.simulate``'s: the excitation at t[0] as given (not clamped) and
thelen's isometric equilibrium; OpenSim 3.x's own initialisation
(``method="opensim"``, which writes the clamped activation back) is not
part of the JAX twin.
"""

from __future__ import annotations

from collections import OrderedDict

import jax.numpy as jnp

from . import opensim4
from .opensim4 import _pick, clamp_activation, isometric_residual, minimum_fiber_length

__all__ = [
    "OUTPUTS", "N_SWITCHES", "RULES", "clamped_excitation_31", "activation_rate_31", "activation_rate_30",
    "series_stiffness", "evaluate", "derivatives", "rates", "isometric_residual", "minimum_fiber_length",
]

#: The quantities of ``evaluate``: opensim4's.
OUTPUTS: tuple[str, ...] = opensim4.OUTPUTS
#: The switching functions of ``rates``: opensim4's (number 6 is the rule's).
N_SWITCHES = opensim4.N_SWITCHES
_ACTIVATION_SWITCH = 6


# §2 ---------------------------------------------------------------------------
def clamped_excitation_31(excitation, minimum_activation):
    """§2 (3.1-3.3): u_c = clamp(u, a_min, 1)."""
    u = excitation
    return jnp.where(u < minimum_activation, minimum_activation, jnp.where(u > 1.0, 1.0, u))


def activation_rate_31(excitation, activation, activation_time_constant, deactivation_time_constant, minimum_activation):
    """§2 (3.1-3.3): the 4.x rule (``opensim4.activation_rate``) at u_c = clamp(u, a_min, 1)."""
    u_c = clamped_excitation_31(excitation, minimum_activation)
    return opensim4.activation_rate(u_c, activation, activation_time_constant, deactivation_time_constant, minimum_activation)


def _rate_30(u, a_bar, activation_time_constant, deactivation_time_constant, minimum_activation, active=None):
    """3.0's rate at the clamped activation a_bar; ``active`` (u_c > a_hat) may be given frozen."""
    u_c = jnp.where(u < 0.0, 0.0, jnp.where(u > 1.0, 1.0, u))  # u_c = clamp(u, 0, 1)
    a_hat = (a_bar - minimum_activation) / (1.0 - minimum_activation)
    s = 0.5 + 1.5 * a_hat
    d = u_c - a_hat
    act = u_c > a_hat if active is None else active
    tau = jnp.where(act, activation_time_constant * s, deactivation_time_constant * s)  # deactivation multiplied
    return d / tau, d


def activation_rate_30(excitation, activation, activation_time_constant, deactivation_time_constant, minimum_activation):
    """§2 (3.0): (u_c - a_hat) / tau, u_c = clamp(u, 0, 1), a_hat = (a_bar - a_min)/(1 - a_min),
    tau = tau_a (0.5 + 1.5 a_hat) if u_c > a_hat else tau_d (0.5 + 1.5 a_hat)."""
    a_bar = clamp_activation(activation, minimum_activation)
    return _rate_30(excitation, a_bar, activation_time_constant, deactivation_time_constant, minimum_activation)[0]


#: The activation rule of each formulation.
RULES = {"opensim3": activation_rate_31, "opensim3.0": activation_rate_30}


# §3 ---------------------------------------------------------------------------
def series_stiffness(k_fiber_along, k_tendon):
    """§3: k_f k_T / (k_f + k_T) as 3.x computed it (no 4.5.1 guard); 0 where the sum is exactly 0."""
    s = k_fiber_along + k_tendon
    zero = s == 0.0
    return jnp.where(zero, 0.0, k_fiber_along * k_tendon / jnp.where(zero, 1.0, s))


def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0):
    """Every quantity at one instant (``OUTPUTS`` order): ``opensim4.evaluate``'s, with the
    muscle stiffness of :func:`series_stiffness` and the activation rate of the params' rule."""
    p = params
    out = opensim4.evaluate(p, activation, fiber_length, mtu_length, None, mtu_speed)
    out["muscle_stiffness"] = series_stiffness(out["fiber_stiffness_along_tendon"], out["tendon_stiffness"])
    if excitation is not None:
        rate = RULES[p.formulation](jnp.asarray(excitation, dtype=jnp.float64), jnp.asarray(activation, dtype=jnp.float64),
                                    p.activation_time_constant, p.deactivation_time_constant, p.minimum_activation)
        out["activation_rate"] = rate
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in out.values()))
    return OrderedDict((k, jnp.broadcast_to(v, shape)) for k, v in out.items())


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0):
    """The state derivatives (da/dt by the params' rule, dl/dt as opensim4's)."""
    out = evaluate(params, activation, fiber_length, mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    return out["activation_rate"], out["fiber_velocity"]


def rates(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0, side=None):
    """(da/dt, dl/dt, g) as ``opensim4.rates``, with the params' rule: 3.1-3.3 are 4.x at the clamped
    excitation (g_6 = u_c - a_bar); 3.0 replaces the activation rate and g_6 by u_c - a_hat."""
    p = params
    u = jnp.asarray(excitation, dtype=jnp.float64)
    amin = p.minimum_activation
    if p.formulation == "opensim3":
        return opensim4.rates(p, clamped_excitation_31(u, amin), activation, fiber_length, mtu_length, mtu_speed, side=side)
    _, dl, g = opensim4.rates(p, u, activation, fiber_length, mtu_length, mtu_speed, side=side)
    a_state = jnp.asarray(activation, dtype=jnp.float64)
    # the activation clamp as opensim4.rates freezes it (kinks 7, 8)
    a_bar = jnp.where(_pick(side, 8, a_state > 1.0), 1.0, jnp.where(~_pick(side, 7, ~(a_state < amin)), amin, a_state))
    if side is None:
        da, d = _rate_30(u, a_bar, p.activation_time_constant, p.deactivation_time_constant, amin)
    else:
        u_c = jnp.where(u < 0.0, 0.0, jnp.where(u > 1.0, 1.0, u))
        d = u_c - (a_bar - amin) / (1.0 - amin)
        da, d = _rate_30(u, a_bar, p.activation_time_constant, p.deactivation_time_constant, amin,
                         active=_pick(side, _ACTIVATION_SWITCH, d > 0.0))
    return da, dl, g.at[..., _ACTIVATION_SWITCH].set(d)
