"""docs/opensim4.md §1 for ``thelen.reference_opensim4``: the 16 parameters, OpenSim 4.6's defaults and
property names, the rules OpenSim 4.6 enforces on them (:func:`validate`), and the SimTK constants.

Part of the slow, literal NumPy transcription of OpenSim 4.x ``Thelen2003Muscle``
(``thelen.reference_opensim4``, which re-exports every name here).
"""

from __future__ import annotations

import math

import numpy as np

# ---------------------------------------------------------------------------
# SimTK constants (double precision)
# ---------------------------------------------------------------------------
EPS = float(np.finfo(float).eps)  # SimTK::Eps = 2^-52
SQRT_EPS = math.sqrt(EPS)  # SimTK::SqrtEps = 1.49e-8
#: SimTK::SignificantReal = Eps^(7/8) = 2.0097183471152322e-14. Checked
#: against OpenSim 4.6 to the bit: a maximum pennation angle equal to this
#: value takes the "straight muscle" branch of the minimum fiber length (it is
#: not > SignificantReal) while the next double up does not, and a time
#: constant equal to it is accepted while the next double down is refused.
SIGNIFICANT_REAL = float(EPS**0.875)

# ---------------------------------------------------------------------------
# docs/opensim4.md §1: parameters, OpenSim 4.6 defaults, in the design order
# ---------------------------------------------------------------------------
DEFAULTS: dict[str, float] = {
    "max_isometric_force": 1000.0,  # F_max, N
    "optimal_fiber_length": 0.1,  # l_o, m
    "tendon_slack_length": 0.2,  # l_s, m
    "pennation_angle_at_optimal": 0.0,  # alpha_o, rad
    "activation_time_constant": 0.015,  # tau_a, s
    "deactivation_time_constant": 0.05,  # tau_d, s
    "max_contraction_velocity": 10.0,  # v_max, l_o/s
    "minimum_activation": 0.01,  # a_min
    "fmax_tendon_strain": 0.04,  # eps_0^T (FmaxTendonStrain)
    "fmax_muscle_strain": 0.6,  # eps_0^M (FmaxMuscleStrain)
    "kshape_active": 0.45,  # gamma (KshapeActive)
    "kshape_passive": 5.0,  # k_PE (KshapePassive)
    "af": 0.25,  # Af
    "flen": 1.4,  # Flen
    "fv_linear_extrap_threshold": 0.95,  # theta
    "maximum_pennation_angle": math.acos(0.1),  # phi_max = 84.26 deg
}
FIELDS: tuple[str, ...] = tuple(DEFAULTS)

#: OpenSim 4.6 property name of each field.
PROPERTY_NAMES: dict[str, str] = {
    "max_isometric_force": "max_isometric_force",
    "optimal_fiber_length": "optimal_fiber_length",
    "tendon_slack_length": "tendon_slack_length",
    "pennation_angle_at_optimal": "pennation_angle_at_optimal",
    "activation_time_constant": "activation_time_constant",
    "deactivation_time_constant": "deactivation_time_constant",
    "max_contraction_velocity": "max_contraction_velocity",
    "minimum_activation": "minimum_activation",
    "fmax_tendon_strain": "FmaxTendonStrain",
    "fmax_muscle_strain": "FmaxMuscleStrain",
    "kshape_active": "KshapeActive",
    "kshape_passive": "KshapePassive",
    "af": "Af",
    "flen": "Flen",
    "fv_linear_extrap_threshold": "fv_linear_extrap_threshold",
    "maximum_pennation_angle": "maximum_pennation_angle",
}


def validate(params) -> None:
    """Raise ``ValueError`` (naming the field and the rule) unless ``params`` is a valid muscle.

    The rules OpenSim 4.6 enforces when the muscle is finalized (each checked
    against the wheel by the tests):

    * fmax_tendon_strain, fmax_muscle_strain, kshape_active, kshape_passive,
      af > 0 (``Thelen2003Muscle::extendFinalizeFromProperties``);
    * flen > 1, then fv_linear_extrap_threshold > 1/flen;
    * minimum_activation >= 0.01 (and min_control >= it, which the harness
      arranges), and < 1 (the activation model);
    * activation/deactivation time constants >= SignificantReal (OpenSim
      refuses anything below it; its message says "greater than zero");
    * optimal_fiber_length > 0, pennation_angle_at_optimal in [0, pi/2),
      maximum_pennation_angle in [0, pi/2] (the pennation model).

    On top of these, every field must be finite, and max_isometric_force,
    tendon_slack_length and max_contraction_velocity must be > 0: OpenSim
    4.6 accepts a zero or negative F_max, l_s or v_max and a NaN in several
    fields without complaint, but the model is meaningless there.
    Arrays are checked elementwise; the message names the first failing rule.
    """
    p = {k: np.asarray(params[k], dtype=float) for k in FIELDS}
    for k in FIELDS:
        if not np.all(np.isfinite(p[k])):
            raise ValueError(f"{k} must be finite")

    def need(ok, field, rule):
        if not np.all(ok):
            raise ValueError(f"{field} must be {rule}")

    for k in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length", "max_contraction_velocity"):
        need(p[k] > 0.0, k, "> 0")
    for k in ("fmax_tendon_strain", "fmax_muscle_strain", "kshape_active", "kshape_passive", "af"):
        need(p[k] > 0.0, k, "> 0")
    need(p["flen"] > 1.0, "flen", "> 1")
    need(p["fv_linear_extrap_threshold"] > 1.0 / p["flen"], "fv_linear_extrap_threshold", "> 1/flen")
    need(p["minimum_activation"] >= 0.01, "minimum_activation", ">= 0.01")
    need(p["minimum_activation"] < 1.0, "minimum_activation", "< 1")
    for k in ("activation_time_constant", "deactivation_time_constant"):
        need(p[k] >= SIGNIFICANT_REAL, k, f">= SignificantReal ({SIGNIFICANT_REAL!r})")
    a0 = p["pennation_angle_at_optimal"]
    need((a0 >= 0.0) & (a0 < math.pi / 2), "pennation_angle_at_optimal", "in [0, pi/2)")
    pm = p["maximum_pennation_angle"]
    need((pm >= 0.0) & (pm <= math.pi / 2), "maximum_pennation_angle", "in [0, pi/2]")

