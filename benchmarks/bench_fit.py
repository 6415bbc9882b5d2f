"""thelen.fit, cold: a 3-parameter fit of one muscle to a 1 s trace, in a fresh process.

Run (from the repository root)::

    .venv/bin/python benchmarks/bench_fit.py [--repeat 2]

The gait2392 soleus (opensim2) under excitation pulses (a level per 50 ms,
Signal.steps) and a 2 Hz sinusoidal muscle-tendon length (a natural cubic
spline on a 20 ms grid), 1 s. The "measured" tendon force and fiber length
are the Rust simulate's at rtol 1e-12 on 201 samples; the fit starts from
max_isometric_force, optimal_fiber_length and tendon_slack_length off by
-13%, +8% and -0.8% and frees those three (rtol 1e-8, the default).

Each run is a fresh Python process (``python bench_fit.py --child``), so
the time counts everything a user waits for in a new session: importing
JAX and diffrax, tracing and compiling the simulation with its Jacobian,
and the Levenberg-Marquardt iterations. No compilation cache is kept on
disk. Printed per run: the import time, the fit's wall time, the first
simulation's (compilation included), the number of simulations (each with
its Jacobian), the status and the largest relative error of the fitted
values. The target of issue 9 is a fit under 10 s on this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from _setup import ROOT

SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
FREE = ["max_isometric_force", "optimal_fiber_length", "tendon_slack_length"]
START = dict(max_isometric_force=3100.0, optimal_fiber_length=0.054, tendon_slack_length=0.248)


def child() -> None:
    if os.environ.get("THELEN_BENCH_PYTHON"):
        sys.path.insert(0, os.environ["THELEN_BENCH_PYTHON"])
    t_import = time.perf_counter()
    import numpy as np

    import thelen
    from thelen import Signal

    import jax  # noqa: F401  (timed: what a fresh session pays before its first fit)
    import diffrax  # noqa: F401

    import_s = time.perf_counter() - t_import
    true = thelen.MuscleParams(**SOLEUS)
    t = np.linspace(0.0, 1.0, 201)
    breaks = np.linspace(0.0, 1.0, 21)
    levels = np.array([0.05, 0.8, 0.05, 1.0, 0.2, 0.6, 0.05, 0.05, 0.9, 0.3, 0.05, 0.7, 0.7, 0.05, 1.0, 0.1, 0.4, 0.05, 0.8, 0.2])
    exc = Signal.steps(breaks, np.concatenate([levels[:1], levels]))
    knots = np.linspace(0.0, 1.0, 51)
    mtu = Signal.cubic(knots, 0.30 + 0.01 * np.sin(4 * np.pi * knots))
    truth = thelen.simulate(true, t, exc, mtu, rtol=1e-12)
    start = true.replace(**START)
    t0 = time.perf_counter()
    r = thelen.fit(start, t, exc, mtu, measured={"tendon_force": truth.tendon_force, "fiber_length": truth.fiber_length}, free=FREE)
    fit_s = time.perf_counter() - t0
    err = max(abs(r.values[k] - SOLEUS[k]) / SOLEUS[k] for k in FREE)
    print(json.dumps(dict(import_s=import_s, fit_s=fit_s, first_s=r.first_call_seconds, n_simulations=r.n_simulations,
                          status=r.status, max_rel_error=err, iterations=len(r.cost_history) - 1)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--baseline", metavar="DIR", help="also run the fit with the thelen package in DIR (the python/ folder "
                    "of another checkout, e.g. one exported by `git archive`), in the same conditions, for a before/after")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child()
        return
    try:
        import jax  # noqa: F401
        import diffrax  # noqa: F401
    except ImportError as exc:
        print(f"bench_fit: skipped ({exc}; pip install thelen[jax])")
        return
    print("thelen.fit cold (a fresh process per run): soleus, 3 free parameters, 1 s, 201 samples of tendon force and fiber length")
    print(f"{'thelen':>14} {'import jax':>11} {'fit':>8} {'first sim':>10} {'after':>8} {'sims':>5} {'iters':>6} {'status':>10} {'max rel err':>12}")
    runs = [("this checkout", None)] + ([("baseline", args.baseline)] if args.baseline else [])
    for i in range(args.repeat):
        for label, python in runs:  # alternated, so that both see the same load
            env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
            if python:
                env["THELEN_BENCH_PYTHON"] = python
            out = subprocess.run([sys.executable, __file__, "--child"], capture_output=True, text=True, cwd=ROOT, check=False, env=env)
            if out.returncode != 0:
                print(f"bench_fit: run {i + 1} failed:\n{out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.stdout}")
                return
            d = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"{label:>14} {d['import_s']:>10.2f}s {d['fit_s']:>7.2f}s {d['first_s']:>9.2f}s {d['fit_s'] - d['first_s']:>7.2f}s "
                  f"{d['n_simulations']:>5} {d['iterations']:>6} {d['status']:>10} {d['max_rel_error']:>12.1e}", flush=True)


if __name__ == "__main__":
    main()
