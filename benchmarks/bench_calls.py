"""Where users feel it: input knots, small calls, and the co-simulation stepper.

Run (from the repository root, after ``make setup``)::

    .venv/bin/python benchmarks/bench_calls.py [--quick]

(1) knots: 1 s of the soleus (opensim2) with excitation steps and a cubic
    muscle-tendon length of 1,001 / 10,001 / 100,001 knots, rtol 1e-8, 101
    outputs. Baseline in the same run: the same spline with every knot a
    forced step end (the signal handed to the core as a linear-kind signal
    of the same cubic pieces, which is what every cubic was before). Also
    ``Signal.cubic`` itself (the spline now solved in Rust).
(2) small calls: a trivial ``simulate`` (one muscle, constants, 2 output
    times), a scalar ``evaluate``, ``threads=1`` against the default, each
    beside ``np.empty(1)`` (the cost of the cheapest NumPy call, as a unit);
    then the trivial ``simulate``'s core call alone, its arguments packed as
    ``simulate`` packs them, and the Python checks and result objects around it.
(3) ``thelen.Muscles.step``: one muscle stepped at 1 ms (its overhead per
    call over the core's work, and the time per call), and the 92 gait2392
    muscles stepped at 1 ms for 1 s against ``simulate`` of the same
    piecewise-linear inputs (the lockstep batch): CPU time on one thread, the
    two alternated, and wall time on all cores.

Every time is the minimum of ``--repeat`` runs (the machine is shared); in
(2) of 20 x ``--repeat`` runs of 250 calls each (a few ms), so that the
minimum is one that the machine's other work did not interrupt.
Nothing here asserts a timing; the work bounds are in tests/test_knots.py
and tests/test_muscles.py.
"""

from __future__ import annotations

import argparse
import os
import time

# part (3) measures CPU time: no idle BLAS threads spinning in it
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from _setup import ROOT  # noqa: F401  (puts python/ on sys.path)

import thelen  # noqa: E402
from thelen import simulation  # noqa: E402
from thelen.io import read_osim  # noqa: E402

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.43633231)
GAIT2392 = ROOT / "tests" / "data" / "models" / "gait2392_thelen2003muscle.osim"


def best(fn, repeat, inner=1):
    b = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        b = min(b, (time.perf_counter() - t0) / inner)
    return b


def cpu(fn):
    """The CPU time of one call of ``fn`` (all of the process's threads), s."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def part1(args):
    print("=== (1) cubic knots: 1 s of the soleus, rtol 1e-8 ===")
    u = thelen.Signal.steps([0.0, 0.2, 0.5, 1.0], [0.05, 0.05, 1.0, 0.05])
    t = np.linspace(0.0, 1.0, 101)
    print(f"{'knots':>8s} {'spline':>9s} {'simulate':>10s} {'evals':>8s} | {'forced knots':>12s} {'evals':>8s} {'speedup':>8s}")
    rows = []
    for k in (1_001, 10_001) + (() if args.quick else (100_001,)):
        kn = np.linspace(0.0, 1.0, k)
        y = 0.295 + 0.01 * np.sin(2 * np.pi * kn)
        ts = best(lambda kn=kn, y=y: thelen.Signal.cubic(kn, y), args.repeat)
        lmt = thelen.Signal.cubic(kn, y)
        now = best(lambda lmt=lmt: thelen.simulate(SOLEUS, t, u, lmt), args.repeat)
        r = thelen.simulate(SOLEUS, t, u, lmt)
        # the baseline: the same pieces, every knot a step end (kind 1, as every cubic was)
        forced = thelen.Signal("cubic", lmt.times, lmt.values, lmt.coef)
        packed = simulation._signal_arg(forced, "mtu_length", t, 1, 1e-300, None)
        forced._packed = (("mtu_length", 1e-300, None), (1,) + packed[1:])
        then = best(lambda forced=forced: thelen.simulate(SOLEUS, t, u, forced), max(1, args.repeat // 2))
        rf = thelen.simulate(SOLEUS, t, u, forced)
        rows.append((k, now, int(r.stats["n_fev"])))
        print(f"{k:8d} {ts * 1e3:7.2f}ms {now * 1e3:8.2f}ms {int(r.stats['n_fev']):8d} | {then * 1e3:10.2f}ms "
              f"{int(rf.stats['n_fev']):8d} {then / now:7.0f}x")
    (k0, t0, _), (k1, t1, _) = rows[0], rows[-1]
    print(f"time ratio {k1:,} / {k0:,} knots: {t1 / t0:.2f} (knots x{(k1 - 1) / (k0 - 1):.0f}; linear in K would be at most that)")


def part2(args):
    print("\n=== (2) small calls ===")
    t = np.array([0.0, 1e-3])
    unit = best(lambda: np.empty(1), 20 * args.repeat, 1_000)
    cases = [
        ("trivial simulate (target <= 8 us)", lambda: thelen.simulate(SOLEUS, t, 0.5, 0.3)),
        ("trivial simulate, threads=1", lambda: thelen.simulate(SOLEUS, t, 0.5, 0.3, threads=1)),
        ("scalar evaluate (target <= 2 us)", lambda: thelen.evaluate(SOLEUS, 0.5, 0.05, 0.3, 0.8)),
        ("scalar evaluate, opensim4", lambda: thelen.evaluate(S4, 0.5, 0.05, 0.3, 0.8)),
    ]
    times = {}
    for name, fn in cases:
        x = times[name] = best(fn, 20 * args.repeat, 250)
        print(f"{name:40s} {x * 1e6:8.2f} us  ({x / unit:5.1f} x np.empty(1) = {unit * 1e6:.2f} us)")
    # where the trivial simulate's time goes: the core call alone, its arguments packed as
    # simulate packs them (one muscle's fields as one array, floats), and the Python around it
    pv, l_opt = simulation._one_muscle(SOLEUS)
    core = best(lambda: thelen._core.simulate("opensim2", pv, 1, t, 0.5, 0.3, np.nan, np.nan, 1e-8, 1e-10, 1e-10 * l_opt,
                                              np.inf, 1_000_000, True, None, None), 20 * args.repeat, 250)
    total = times["trivial simulate (target <= 8 us)"]
    print(f"{'trivial simulate: the core call alone':40s} {core * 1e6:8.2f} us  (integration and packing in Rust; "
          f"{(total - core) * 1e6:.2f} us of Python checks and result objects)")


S4 = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                          pennation_angle_at_optimal=0.43633231)


def part3(args):
    print("\n=== (3) thelen.Muscles.step ===")
    m = thelen.Muscles(S4, activation=0.2, mtu_length=0.30)
    out = np.empty(1)
    per = best(lambda: m.step(0.001, 0.5, 0.30, 0.0, out), args.repeat, 20_000)
    print(f"{'one muscle, 1 ms step, out= (target overhead <= 3 us)':58s} {per * 1e6:6.2f} us per call")
    model = read_osim(GAIT2392)
    names = list(model.muscles)
    p = model.params(names)
    n = len(names)
    dt, steps = 1e-3, 1000
    tk = np.arange(steps + 1) * dt
    rng = np.random.default_rng(0)
    l0, lts = np.asarray(p.optimal_fiber_length), np.asarray(p.tendon_slack_length)
    base = lts * 1.01 + l0 * np.cos(np.asarray(p.pennation_angle_at_optimal))
    lk = base[:, None] + l0[:, None] * 0.05 * np.sin(2 * np.pi * 2 * tk + rng.uniform(0, 6, (n, 1)))
    uk = np.where((tk[:-1] > 0.2) & (tk[:-1] < 0.5), 0.8, 0.05) * np.ones((n, 1))
    speed = np.diff(lk, axis=1) / dt

    def stepped():
        ms = thelen.Muscles(p, activation=0.05, mtu_length=lk[:, 0], rtol=1e-6)
        o = np.empty(n)
        for k in range(steps):
            ms.step(dt, uk[:, k], lk[:, k], speed[:, k], o)

    exc = thelen.Signal.steps(tk, np.concatenate([uk[:, :1], uk], axis=1))
    lin = thelen.Signal.linear(tk, lk)

    def simulated(threads=None):
        thelen.simulate(p, tk, exc, lin, initial_activation=0.05, rtol=1e-6, outputs=["tendon_force"], threads=threads)

    # CPU time, the two alternated (a shared machine's load changes from one run to the next)
    ts, t1 = np.inf, np.inf
    for _ in range(max(2, args.repeat)):
        ts = min(ts, cpu(stepped))
        t1 = min(t1, cpu(lambda: simulated(1)))
    tb = best(simulated, max(1, args.repeat // 2))
    print(f"{n} gait2392 muscles, 1 s at 1 ms, rtol 1e-6: stepped {ts * 1e3:.1f} ms CPU ({ts / steps * 1e6:.1f} us per step, "
          f"{ts / steps / n * 1e6:.2f} us per muscle-step, on the calling thread); simulate of the same inputs (the lockstep "
          f"batch) {t1 * 1e3:.1f} ms CPU on 1 thread (ratio {ts / t1:.2f}); {tb * 1e3:.1f} ms wall on all cores (ratio {ts / tb:.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer knots and repeats")
    args = ap.parse_args()
    if args.quick:
        args.repeat = 2
    part1(args)
    part2(args)
    part3(args)


if __name__ == "__main__":
    main()
