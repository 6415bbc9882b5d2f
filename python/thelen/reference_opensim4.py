"""A slow, literal NumPy transcription of OpenSim 4.x ``Thelen2003Muscle`` ("opensim4").

Source: ``docs/opensim4.md``, the OpenSim 3.x/4.x formulation of the Thelen
2003 muscle exactly as OpenSim 4.6 computes it (D. G. Thelen, J Biomech Eng
125:70-77, 2003, with OpenSim's changes: exact tendon constants, the
activation clamped inside the model, no damping, linear
extrapolations of the force-velocity inverse with analytic slopes, a minimum
fiber length and a unilateral fiber clamp). Each function is one equation
or one numbered step of that document, in its order, so the two read side
by side; the functions are in four files along the document's sections:

* ``reference_opensim4_params``: the SimTK constants, §1 parameters;
* ``reference_opensim4_curves``: §2 activation, §3 pennation, §4 tendon,
  §5 fiber force-length (and the fiber's stiffness), §6 force-velocity;
* this module: §3-§6 put together, the muscle at one instant
  (:func:`evaluate`, :func:`derivatives`);
* ``reference_opensim4_equilibrium``: §7 initial equilibrium.

Every public name of the four is importable from here
(``thelen.reference_opensim4.NAME``), as tests and docs use them.

Nothing here is optimised: it is meant to be checked against the document by
eye and against OpenSim 4.6 by ``tests/test_reference_opensim4.py``.

The arithmetic follows OpenSim's order of operations where that is cheap to
do, and every transcendental function is the C library's (as in
``thelen.reference``), so most outputs agree with OpenSim bit for bit.

All curve functions take NumPy arrays (or scalars) and broadcast. Parameters
are a plain dict of the 16 fields of :data:`DEFAULTS` (scalars or arrays).
"""

from __future__ import annotations

import numpy as np

from .reference_opensim4_curves import (E3, FTOE, KTOE, ForceVelocityInverseError, activation_rate,
                                        active_force_length, active_force_length_slope, arcsin, clamp_activation, cos,
                                        effective_time_constant, exp, expm1, fiber_potential_energy,
                                        fiber_velocity_from_force, fiber_velocity_from_force_slope,
                                        force_velocity_inverse, minimum_fiber_length, parallelogram_height,
                                        passive_force_length, passive_force_length_slope, pennation_angle,
                                        pennation_angular_velocity, sin, tan, tendon_force_length,
                                        tendon_force_length_slope, tendon_linear_stiffness, tendon_potential_energy,
                                        tendon_toe_strain)
from .reference_opensim4_curves import _a, _dcos_dl, _fiber_stiffness, _p  # §5 and the parameters' arrays, for evaluate
from .reference_opensim4_equilibrium import (EQUILIBRIUM_MAX_ITERATIONS, FV_INVERSE_MAX_ITERATIONS,
                                             equilibrium_opensim, equilibrium_tolerance)
from .reference_opensim4_params import DEFAULTS, EPS, FIELDS, PROPERTY_NAMES, SIGNIFICANT_REAL, SQRT_EPS, validate

__all__ = [
    "DEFAULTS", "FIELDS", "PROPERTY_NAMES", "OUTPUTS", "validate", "evaluate", "derivatives", "equilibrium_opensim",
    "equilibrium_tolerance", "EQUILIBRIUM_MAX_ITERATIONS", "FV_INVERSE_MAX_ITERATIONS", "exp", "expm1", "sin",
    "cos", "tan", "arcsin", "clamp_activation", "effective_time_constant", "activation_rate",
    "parallelogram_height", "minimum_fiber_length", "pennation_angle", "pennation_angular_velocity", "KTOE", "FTOE",
    "E3", "tendon_toe_strain", "tendon_linear_stiffness", "tendon_force_length", "tendon_force_length_slope",
    "tendon_potential_energy", "active_force_length", "active_force_length_slope", "passive_force_length",
    "passive_force_length_slope", "fiber_potential_energy", "fiber_velocity_from_force",
    "fiber_velocity_from_force_slope", "ForceVelocityInverseError", "force_velocity_inverse", "EPS", "SQRT_EPS",
    "SIGNIFICANT_REAL",
]

#: The outputs of :func:`evaluate`, in order (``activation_rate`` only with an excitation).
OUTPUTS: tuple[str, ...] = (
    "clamped_activation",
    "clamped_fiber_length",
    "norm_fiber_length",
    "fiber_length_along_tendon",
    "pennation_angle",
    "cos_pennation",
    "tendon_length",
    "tendon_strain",
    "norm_tendon_force",
    "tendon_force",
    "active_force_length",
    "passive_force_length",
    "force_velocity",
    "fiber_force",
    "active_fiber_force",
    "passive_fiber_force",
    "fiber_force_along_tendon",
    "active_fiber_force_along_tendon",
    "passive_fiber_force_along_tendon",
    "max_contraction_velocity",
    "norm_fiber_velocity",
    "fiber_velocity",
    "fiber_velocity_along_tendon",
    "pennation_angular_velocity",
    "tendon_velocity",
    "fiber_stiffness",
    "fiber_stiffness_along_tendon",
    "tendon_stiffness",
    "muscle_stiffness",
    "fiber_potential_energy",
    "tendon_potential_energy",
    "muscle_potential_energy",
    "fiber_active_power",
    "fiber_passive_power",
    "tendon_power",
    "muscle_power",
    "at_minimum_length",
    "fiber_clamped",
    "activation_rate",
)


# ---------------------------------------------------------------------------
# docs/opensim4.md §3-§6: the muscle at one instant
# ---------------------------------------------------------------------------
def _series_stiffness(k_fiber, k_tendon):
    """§5: k_f k_T / (k_f + k_T), set to 0 when the product is 0 (or not a number) or the sum is tiny."""
    prod = k_fiber * k_tendon
    tot = k_fiber + k_tendon
    ok = (np.abs(prod) > 0.0) & (np.abs(tot) > SIGNIFICANT_REAL)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, prod / np.where(ok, tot, 1.0), 0.0)


def evaluate(params, activation, fiber_length, mtu_length, excitation=None, mtu_speed=0.0):
    """Every quantity of docs/opensim4.md at one instant, as a dict of arrays (order: :data:`OUTPUTS`).

    ``activation`` and ``fiber_length`` are the states (any finite value; the
    model clamps them), ``mtu_length`` and ``mtu_speed`` the path's length and
    lengthening speed, ``excitation`` the control (not clamped). Without an
    excitation ``activation_rate`` is absent (as in ``thelen.reference``).
    """
    f0 = _p(params, "max_isometric_force")
    l0 = _p(params, "optimal_fiber_length")
    lts = _p(params, "tendon_slack_length")
    a0 = _p(params, "pennation_angle_at_optimal")
    pm = _p(params, "maximum_pennation_angle")
    vmax = _p(params, "max_contraction_velocity")
    af, flen, theta = _p(params, "af"), _p(params, "flen"), _p(params, "fv_linear_extrap_threshold")
    a_state = _a(activation)
    l_state = _a(fiber_length)
    lmt = _a(mtu_length)
    vmt = _a(mtu_speed)

    # §2: the clamped activation, used everywhere below
    a = clamp_activation(a_state, _p(params, "minimum_activation"))
    # §3: the fiber-length state is clamped to l_min before anything else uses it
    h = parallelogram_height(l0, a0)
    lmin = minimum_fiber_length(l0, a0, pm)
    lm = np.maximum(lmin, l_state)
    norm_lm = lm / l0
    phi = pennation_angle(lm, l0, a0, pm)
    cos_phi = cos(phi)
    sin_phi = sin(phi)
    lt = lmt - lm * cos_phi  # §3: l_T = l_MT - l cos(phi)
    strain = lt / lts - 1.0  # §3: eps_T = l_T / l_s - 1
    # §4, §5: the multipliers
    fse = tendon_force_length(strain, _p(params, "fmax_tendon_strain"))
    fal = active_force_length(norm_lm, _p(params, "kshape_active"))
    fpe = passive_force_length(norm_lm, _p(params, "fmax_muscle_strain"), _p(params, "kshape_passive"))
    # §6: F = f_SE / cos(phi) - f_PE (= a_bar f_AL f_V), f_V = F / (a_bar f_AL), then v(F)
    afalfv = (fse / cos_phi) - fpe
    fv = afalfv / (a * fal)
    dlce_n = fiber_velocity_from_force(afalfv, a, fal, af, flen, theta)
    dlce = dlce_n * vmax * l0
    dphi = pennation_angular_velocity(lm, dlce, phi, a0)
    dlce_at = dlce * cos_phi - lm * sin_phi * dphi  # §3: v cos(phi) - l sin(phi) dphi/dt
    # §3: the unilateral fiber clamp: state l <= l_min and still shortening
    clamped = (l_state <= lmin) & (dlce_n <= 0.0)
    dlce = np.where(clamped, 0.0, dlce)
    dlce_at = np.where(clamped, 0.0, dlce_at)
    dlce_n = np.where(clamped, 0.0, dlce_n)
    dphi = np.where(clamped, 0.0, dphi)
    fv = np.where(clamped, 1.0, fv)
    dtl = vmt - dlce * cos_phi + lm * sin_phi * dphi  # §3: v_T = v_MT - v cos(phi) + l sin(phi) dphi/dt

    # §5: forces (0 fiber and active force under the clamp)
    active = np.where(clamped, 0.0, (a * fal * fv) * f0)
    fiber = np.where(clamped, 0.0, (a * fal * fv + fpe) * f0)
    passive = fpe * f0
    tendon = fse * f0
    # §5: stiffnesses (all 0 under the clamp)
    k_fiber = _fiber_stiffness(a, fv, norm_lm, params)
    with np.errstate(invalid="ignore"):  # 0 * inf at phi = 90 deg under the clamp, discarded below
        k_fiber_at = (k_fiber * cos_phi + fiber * _dcos_dl(lm, h)) * cos_phi
    k_tendon = tendon_force_length_slope(strain, _p(params, "fmax_tendon_strain")) * (f0 / lts)
    k_fiber = np.where(clamped, 0.0, k_fiber)
    k_fiber_at = np.where(clamped, 0.0, k_fiber_at)
    k_tendon = np.where(clamped, 0.0, k_tendon)
    k_muscle = _series_stiffness(k_fiber_at, k_tendon)
    # energies and powers as OpenSim 4.6 reports them (see fiber_potential_energy)
    pe_fiber = fiber_potential_energy(lm, _p(params, "fmax_muscle_strain"), _p(params, "kshape_passive"), f0, l0)
    pe_tendon = tendon_potential_energy(strain, _p(params, "fmax_tendon_strain"), f0, lts)

    out = {
        "clamped_activation": a,
        "clamped_fiber_length": lm,
        "norm_fiber_length": norm_lm,
        "fiber_length_along_tendon": lm * cos_phi,
        "pennation_angle": phi,
        "cos_pennation": cos_phi,
        "tendon_length": lt,
        "tendon_strain": strain,
        "norm_tendon_force": fse,
        "tendon_force": tendon,
        "active_force_length": fal,
        "passive_force_length": fpe,
        "force_velocity": fv,
        "fiber_force": fiber,
        "active_fiber_force": active,
        "passive_fiber_force": passive,
        "fiber_force_along_tendon": fiber * cos_phi,
        "active_fiber_force_along_tendon": active * cos_phi,
        "passive_fiber_force_along_tendon": passive * cos_phi,
        "max_contraction_velocity": vmax * l0,
        "norm_fiber_velocity": dlce_n,
        "fiber_velocity": dlce,
        "fiber_velocity_along_tendon": dlce_at,
        "pennation_angular_velocity": dphi,
        "tendon_velocity": dtl,
        "fiber_stiffness": k_fiber,
        "fiber_stiffness_along_tendon": k_fiber_at,
        "tendon_stiffness": k_tendon,
        "muscle_stiffness": k_muscle,
        "fiber_potential_energy": pe_fiber,
        "tendon_potential_energy": pe_tendon,
        "muscle_potential_energy": pe_fiber + pe_tendon,
        "fiber_active_power": -active * dlce,
        "fiber_passive_power": -passive * dlce,
        "tendon_power": -tendon * dtl,
        "muscle_power": -tendon * vmt,
        "at_minimum_length": np.where(l_state <= lmin, 1.0, 0.0),
        "fiber_clamped": np.where(clamped, 1.0, 0.0),
    }
    if excitation is not None:
        out["activation_rate"] = activation_rate(
            excitation, a_state, _p(params, "activation_time_constant"), _p(params, "deactivation_time_constant"),
            _p(params, "minimum_activation"),
        )
    shape = np.broadcast_shapes(*(np.shape(v) for v in out.values()))
    return {k: np.broadcast_to(v, shape).copy() for k, v in out.items()}


def derivatives(params, excitation, activation, fiber_length, mtu_length, mtu_speed=0.0):
    """The state derivatives (da/dt, dl/dt) an integrator calls (§2 and §6, with the fiber clamp)."""
    out = evaluate(params, activation, fiber_length, mtu_length, excitation=excitation, mtu_speed=mtu_speed)
    return out["activation_rate"], out["fiber_velocity"]
