"""thelen.jax.simulate (diffrax, jit + vmap) beside the Rust batch: muscle-seconds per second.

Run (from the repository root)::

    .venv/bin/python benchmarks/bench_jax.py [--sizes 1,100,10000] [--rtol 1e-6] [--solver tsit5]

N soleus-like opensim2 muscles (every parameter of the gait2392 soleus
scaled by U(0.9, 1.1), fixed seed), 1 s each, under their own excitation
pulses (a level per 50 ms piece on a shared grid, Signal.steps) and their
own 2 Hz sinusoidal length (a natural cubic spline on a shared 20 ms grid),
output every 10 ms, tendon force asked for. thelen.jax: one jitted function
of the batch (compilation timed separately and excluded), the muscles
``jax.vmap``-ed; thelen (Rust): ``thelen.simulate`` on the same batch, all
cores, at the same rtol. Best of ``--repeat`` runs. The ratio column is
Rust's speed over JAX's (both measured here, in this run). On a machine
where JAX sees a GPU the same script runs the same code there (no changes);
the device is printed.
"""

from __future__ import annotations

import argparse
import time

from _setup import ROOT  # noqa: F401  (puts python/ and tests/ on sys.path)

import numpy as np

import thelen
from thelen import Signal

SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)


def batch(n, seed=1):
    rng = np.random.default_rng(seed)
    base = thelen.MuscleParams(**SOLEUS).as_dict()
    vals = {k: v * rng.uniform(0.9, 1.1, n) for k, v in base.items()}
    vals["pennation_angle_at_optimal"] = np.minimum(vals["pennation_angle_at_optimal"], 1.4)
    vals["flen"] = np.maximum(vals["flen"], 1.01)
    p = thelen.MuscleParams(**vals)
    knots = np.linspace(0.0, 1.0, 51)
    lts, l0, al = vals["tendon_slack_length"], vals["optimal_fiber_length"], vals["pennation_angle_at_optimal"]
    op = lts * (1.0 + rng.uniform(0.0, 0.03, n)) + l0 * np.cos(al) * rng.uniform(0.9, 1.1, n)
    lmt = op[:, None] + 0.01 * np.sin(4 * np.pi * knots[None, :] + rng.uniform(0, 2 * np.pi, n)[:, None])
    breaks = np.linspace(0.0, 1.0, 21)
    on = rng.uniform(size=(n, 20)) < 0.35
    levels = np.where(on, rng.uniform(0.3, 1.0, on.shape), rng.uniform(0.01, 0.05, on.shape))
    steps = np.concatenate([levels[:, :1], levels], axis=1)
    return p, breaks, steps, knots, lmt


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,100,10000")
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--solver", default="tsit5")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    try:
        import jax
        import jax.numpy as jnp
        import thelen.jax as tj
    except ImportError as exc:
        print(f"bench_jax: skipped ({exc})")
        return
    jax.config.update("jax_enable_x64", True)  # a script of its own: float64 for the whole run
    print(f"JAX {jax.__version__} on {jax.devices()[0].platform} ({jax.devices()[0].device_kind}); rtol {args.rtol:g}, {args.solver}")
    t_out = np.linspace(0.0, 1.0, 101)
    print(f"{'muscles':>8} {'jax compile':>12} {'jax run':>10} {'jax musc-s/s':>13} {'rust run':>10} {'rust musc-s/s':>14} {'rust/jax':>9} {'max |dF|/F0':>12}")
    for n in (int(s) for s in args.sizes.split(",")):
        p, breaks, steps, knots, lmt = batch(n)
        exc = Signal.steps(breaks, steps)
        mtu = Signal.cubic(knots, lmt)
        pj = tj.as_jax(p)

        @jax.jit
        def run(pj, steps, lmt, breaks=breaks, knots=knots):
            e = tj.Signal("steps", jnp.asarray(breaks), steps)
            m = tj.Signal("cubic", jnp.asarray(knots), lmt)
            r = tj.simulate(pj, t_out, e, m, rtol=args.rtol, solver=args.solver, on_failure="return", outputs=["tendon_force"])
            return r.tendon_force, r.result_code

        t0 = time.perf_counter()
        jax.block_until_ready(run(pj, jnp.asarray(steps), jnp.asarray(lmt)))
        compile_s = time.perf_counter() - t0
        tj_s, (ft, code) = best_of(lambda run=run, pj=pj, steps=steps, lmt=lmt: jax.block_until_ready(run(pj, jnp.asarray(steps), jnp.asarray(lmt))),
                                   args.repeat)
        rs_s, ref = best_of(lambda p=p, exc=exc, mtu=mtu: thelen.simulate(p, t_out, exc, mtu, rtol=args.rtol, outputs=["tendon_force"]),
                            args.repeat)
        err = float(np.max(np.abs(np.asarray(ft) - ref.tendon_force) / p.max_isometric_force[:, None]))
        ok = "" if int(np.max(np.asarray(code))) == 0 else "  (some failed)"
        print(f"{n:>8} {compile_s:>11.2f}s {tj_s:>9.3f}s {n / tj_s:>13.1f} {rs_s:>9.4f}s {n / rs_s:>14.1f} {tj_s / rs_s:>9.1f} {err:>12.2e}{ok}", flush=True)


if __name__ == "__main__":
    main()
