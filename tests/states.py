"""Random muscles and states that reach every branch of every curve.

Shared by the tests that hold the Rust core to the NumPy reference.
"""

from __future__ import annotations

import numpy as np

import thelen

RANGES = {
    "max_isometric_force": (100.0, 5000.0),
    "optimal_fiber_length": (0.02, 0.3),
    "tendon_slack_length": (0.01, 0.5),
    "pennation_angle_at_optimal": (0.0, 0.5),
    "activation_time_constant": (0.005, 0.02),
    "deactivation_time_constant": (0.02, 0.08),
    "vmax": (5.0, 15.0),
    "vmax0": (2.0, 8.0),
    "fmax_tendon_strain": (0.02, 0.1),
    "fmax_muscle_strain": (0.4, 0.8),
    "kshape_active": (0.3, 0.7),
    "kshape_passive": (2.0, 6.0),
    "damping": (0.0, 0.1),
    "af": (0.1, 0.5),
    "flen": (1.3, 2.0),
}


def random_params(rng: np.random.Generator, n: int) -> thelen.MuscleParams:
    vals = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in RANGES.items()}
    vals["pennation_angle_at_optimal"][: n // 10] = 0.0  # some unpennated muscles
    return thelen.MuscleParams(**vals)


def random_states(rng: np.random.Generator, params: thelen.MuscleParams):
    """(activation, fiber_length, mtu_length, excitation, mtu_speed), shape params.shape."""
    n = params.size
    l0 = params.optimal_fiber_length
    lts = params.tendon_slack_length
    a = rng.uniform(0.0, 1.0, n)
    pick = rng.uniform(size=n)
    a[pick < 0.03] = 0.0
    a[(pick >= 0.03) & (pick < 0.06)] = 1.0
    a[(pick >= 0.06) & (pick < 0.09)] = rng.uniform(0.0, 2e-6, int(((pick >= 0.06) & (pick < 0.09)).sum()))
    norm_lm = rng.uniform(0.3, 2.2, n)
    lm = norm_lm * l0
    w = l0 * np.sin(params.pennation_angle_at_optimal)
    singular = rng.uniform(size=n) < 0.01
    lm = np.where(singular & (w > 0), w * rng.uniform(0.5, 1.0, n), np.maximum(lm, 1.001 * w))
    cos_alpha = np.sqrt(np.maximum(0.0, 1.0 - (w / lm) ** 2))
    strain = rng.uniform(-0.05, 0.12, n)
    lmt = lts * (1.0 + strain) + lm * cos_alpha
    u = rng.uniform(0.0, 1.0, n)
    eq = rng.uniform(size=n) < 0.03
    u[eq] = a[eq]  # u == a exactly: the activation rate's switch
    vmt = rng.uniform(-0.5, 0.5, n)
    return a, lm, lmt, u, vmt


# Natural scale of each quantity: the floor of the relative tolerance.
def scales(params: thelen.MuscleParams, out: dict) -> dict:
    f0 = params.max_isometric_force
    l0 = params.optimal_fiber_length
    vmax = params.vmax * l0
    return {
        "norm_fiber_length": 1.0,
        "pennation_angle": 1.0,
        "cos_pennation": 1.0,
        "tendon_length": params.tendon_slack_length,
        "tendon_strain": 1.0,
        "norm_tendon_force": 1.0,
        "tendon_force": f0,
        "active_force_length": 1.0,
        "passive_force_length": 1.0,
        "active_fiber_force": f0,
        "passive_fiber_force": f0,
        "contractile_force": f0,
        "force_velocity": 1.0,
        "max_contraction_velocity": vmax,
        "norm_fiber_velocity": 1.0,
        "fiber_velocity": vmax,
        "activation_rate": 1.0 / params.activation_time_constant,
    }
