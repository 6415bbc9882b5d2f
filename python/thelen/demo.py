"""The bundled demo of ``thelen demo``: gait2392's soleus_r for 1 s."""

from __future__ import annotations

import numpy as np

from .params import MuscleParams
from .signal import Signal

__all__ = ["DEMO_NAME", "DEMO_PARAMS", "DEMO_EXCITATION_NODES", "DEMO_MTU", "demo_inputs"]

#: The demo muscle: gait2392's soleus_r (opensim2 constants otherwise).
DEMO_NAME = "soleus_r"
DEMO_PARAMS: dict[str, float] = {
    "max_isometric_force": 3549.0,
    "optimal_fiber_length": 0.05,
    "tendon_slack_length": 0.25,
    "pennation_angle_at_optimal": 0.43633231,
}
#: Demo excitation, OpenSim ControlLinear nodes with use_steps=true (node i+1
#: holds on (t_i, t_i+1]): 0.05 baseline, full on (0.1, 0.3] s, half on (0.5, 0.7] s.
DEMO_EXCITATION_NODES = ((0.0, 0.1, 0.3, 0.5, 0.7, 1.0), (0.05, 0.05, 1.0, 0.05, 0.5, 0.05))
#: Demo muscle-tendon length: 0.30 m - 10 mm cos(2 pi 2 t) (at rest at t = 0, so that the isometric
#: start is steady), sampled every 10 ms, natural cubic spline.
DEMO_MTU = {"mean": 0.30, "amplitude": 0.010, "frequency": 2.0, "samples": 101}


def demo_inputs() -> tuple[MuscleParams, np.ndarray, Signal, Signal]:
    """(params, output times, excitation, muscle-tendon length) of ``thelen demo``: 1 s, 1 ms output."""
    params = MuscleParams(**DEMO_PARAMS)
    excitation = Signal.steps(*DEMO_EXCITATION_NODES)
    tk = np.linspace(0.0, 1.0, int(DEMO_MTU["samples"]))
    mtu = Signal.cubic(tk, DEMO_MTU["mean"] - DEMO_MTU["amplitude"] * np.cos(2 * np.pi * DEMO_MTU["frequency"] * tk))
    return params, np.linspace(0.0, 1.0, 1001), excitation, mtu
