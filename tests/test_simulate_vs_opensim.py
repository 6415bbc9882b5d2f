"""thelen's trajectory against OpenSim 4.6's Thelen2003Muscle_Deprecated (the
same formulation) on the same problem: a slider whose coordinate is
prescribed to the muscle-tendon length, excitation from a
PrescribedController, OpenSim integrated at accuracy 1e-10."""

from __future__ import annotations

import numpy as np
import pytest

import thelen

pytest.importorskip("opensim", reason="OpenSim 4.6 Python bindings are not installed (pip install opensim==4.6)")
import opensim_harness as H  # noqa: E402

P = thelen.MuscleParams(
    max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363
)


@pytest.mark.parametrize("case", ["pulses", "ramp"])
def test_trajectory_matches_opensim(case):
    t_out = np.linspace(0.0, 0.5, 101)
    # OpenSim: an exact sine; thelen: its natural cubic spline on 2 ms knots
    # (interpolation error < 1e-10 m, 3e-10 relative; the sine's second derivative is 0 at both ends)
    amp, omega, offset = 0.012, 2 * np.pi * 3, 0.295
    knots = np.linspace(0.0, 0.5, 251)
    lmt = offset + amp * np.sin(omega * knots)
    if case == "pulses":
        ut, uv = [0.0, 0.1, 0.2, 0.35, 0.5], [0.05, 0.05, 0.9, 0.1, 0.6]
        # ControlLinear steps: node i+1 holds on (t_i, t_i+1]; OpenSim's
        # PiecewiseConstantFunction holds node i on [t_i, t_i+1): shift by one
        exc_thelen, exc_osim = thelen.Signal.steps(ut, uv), ("steps", ut, uv[1:] + uv[-1:])
    else:
        ut, uv = [0.0, 0.2, 0.5], [0.02, 1.0, 0.3]
        exc_thelen, exc_osim = thelen.Signal.linear(ut, uv), ("linear", ut, uv)
    a0 = float(exc_thelen(0.0))
    lm0 = float(thelen.equilibrium_fiber_length(P, a0, lmt[0]))
    ours = thelen.simulate(P, t_out, exc_thelen, thelen.Signal.cubic(knots, lmt), initial_activation=a0, initial_fiber_length=lm0, rtol=1e-11)
    theirs = H.simulate(P, t_out, exc_osim, ("sine", amp, omega, 0.0, offset), a0, lm0, accuracy=1e-10, count_steps=False)
    exact = offset + amp * np.sin(omega * t_out)
    np.testing.assert_allclose(theirs["mtu_length"], exact, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.mtu_length, exact, rtol=0, atol=1e-10)  # the spline's error
    np.testing.assert_allclose(ours.fiber_length, theirs["fiber_length"], rtol=1e-6)
    np.testing.assert_allclose(ours.tendon_force, theirs["tendon_force"], rtol=1e-6)
    np.testing.assert_allclose(ours.activation, theirs["activation"], rtol=1e-6, atol=1e-9)
