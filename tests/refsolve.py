"""A reference solution: scipy's DOP853 at rtol 1e-12 on the NumPy reference
equations of the parameters' formulation (``thelen.reference`` for
opensim2, ``thelen.reference_opensim4`` for opensim4), restarted at every
knot of the inputs."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

import thelen
from thelen import reference as R
from thelen import reference_opensim4 as R4


def reference_solution(params, t_out, excitation: thelen.Signal, mtu: thelen.Signal, a0, lm0, rtol=1e-12):
    knots = np.union1d(excitation.breakpoints, mtu.breakpoints)
    knots = knots[(knots > t_out[0]) & (knots < t_out[-1])]
    edges = np.concatenate([[t_out[0]], knots, [t_out[-1]]])
    four = params.formulation == "opensim4"
    # the opensim2 fiber never shortens below the muscle width (the opensim4 clamp is in its equations)
    w = 0.0 if four else params.optimal_fiber_length * np.sin(params.pennation_angle_at_optimal)
    derivatives = (lambda *a: R4.derivatives(params.as_dict(), *a)) if four else (lambda *a: R.derivatives(params, *a))
    y = np.array([a0, lm0], dtype=float)
    a_out = np.full(t_out.size, np.nan)
    l_out = np.full(t_out.size, np.nan)
    a_out[0], l_out[0] = y
    nfev = 0
    for ta, tb in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (ta + tb)
        # a step excitation is constant on (ta, tb): its value inside
        u_const = float(excitation(mid)) if excitation.kind in ("steps", "constant") else None

        def rhs(t, yy, u_const=u_const):
            u = u_const if u_const is not None else float(excitation(t))
            with np.errstate(invalid="ignore", divide="ignore"):  # trial stages far outside the trajectory
                da, dl = derivatives(u, yy[0], yy[1], float(mtu(t)), float(mtu.derivative(t)))
            dl = float(dl)
            if yy[1] <= w and dl < 0:
                dl = 0.0
            return [float(da), dl]

        sel = (t_out > ta) & (t_out <= tb)
        te = np.unique(np.concatenate([t_out[sel], [tb]]))
        sol = solve_ivp(rhs, (ta, tb), y, method="DOP853", rtol=rtol, atol=[1e-14, 1e-14], t_eval=te)
        assert sol.success, sol.message
        nfev += sol.nfev
        idx = np.searchsorted(te, t_out[sel])
        a_out[sel] = sol.y[0][idx]
        l_out[sel] = sol.y[1][idx]
        y = sol.y[:, -1].copy()
    return a_out, l_out, nfev
