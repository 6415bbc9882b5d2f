"""Evaluating many states from Python: the core vs the NumPy reference vs OpenSim.

Run (from the repository root, after ``maturin develop --release``)::

    PYTHONPATH=python:tests .venv/bin/python benchmarks/bench_evaluate.py [--quick] [--rust]

What is timed, on the same random states (``tests/states.py``: every branch
of every curve, incl. a = 0, a = 1, u == a, the singular pennation):

* ``thelen.derivatives`` and ``thelen.evaluate`` on N states (default
  1,000,000), with ``threads=1`` and with all cores;
* ``thelen.reference.derivatives`` / ``evaluate`` (the literal NumPy
  transcription) on a subset (default 100,000 states), scaled per state;
* OpenSim 4.6 ``Thelen2003Muscle_Deprecated`` through
  ``tests/opensim_harness.OsimMuscle.evaluate_many`` (set the state, override
  the control, realize Acceleration, read tendon force, fiber velocity and
  activation rate: one Python loop iteration per state) on a subset (default
  5,000 states), scaled per state.

Two parameter sets: one realistic muscle (gait2392 soleus: F0 3549 N, l0
0.05 m, lTs 0.25 m, alpha0 0.4363 rad) shared by all states, and random
per-state parameters (15 columns of N values; OpenSim is not timed there,
since every state would need a re-``initSystem``).

Every figure is the best (minimum) of ``--repeat`` runs: the machine is
shared, so the minimum is the least disturbed run. The script prints ns per
state and ratios; it never asserts a timing. ``--rust`` also runs the pure
Rust loop ``cargo run --release -p thelen --example hotloop`` and prints its
output (three runs of derivatives_many on 1e6 states, one thread).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import numpy as np

from _setup import HAVE_OSIM, ROOT, H  # noqa: E402  (puts python/ and tests/ on sys.path)

import thelen  # noqa: E402
import states as S  # noqa: E402  (tests/states.py)

SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)


def best_of(fn, repeat: int) -> float:
    """Minimum wall time (s) of ``repeat`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def make_states(rng, params_n: thelen.MuscleParams):
    return S.random_states(rng, params_n)


def per_state_params(params: thelen.MuscleParams, n: int) -> thelen.MuscleParams:
    return thelen.MuscleParams(**{k: np.full(n, v) for k, v in params.as_dict().items()})


def take(params: thelen.MuscleParams, k: int) -> thelen.MuscleParams:
    if params.shape == ():
        return params
    return thelen.MuscleParams(**{f: v[:k] for f, v in params.as_dict().items()})


def bench_case(label, params, st, n_ref, n_osim, repeat, ncpu, rows):
    a, lm, lmt, u, v = st
    n = a.size
    sub = lambda x, k: x[:k]  # noqa: E731
    times = {}
    # -- the core ------------------------------------------------------------
    for th in (1, ncpu):
        times[f"derivatives, threads={th}"] = best_of(lambda th=th: thelen.derivatives(params, u, a, lm, lmt, v, threads=th), repeat) / n
        times[f"evaluate, threads={th}"] = best_of(lambda th=th: thelen.evaluate(params, a, lm, lmt, u, v, threads=th), repeat) / n
    # -- the NumPy reference -------------------------------------------------
    pr = take(params, n_ref)
    ra = [sub(x, n_ref) for x in (a, lm, lmt, u, v)]
    rrep = max(1, min(repeat, 3))
    times["reference.derivatives"] = best_of(lambda: thelen.reference.derivatives(pr, ra[3], ra[0], ra[1], ra[2], ra[4]), rrep) / n_ref
    times["reference.evaluate"] = best_of(lambda: thelen.reference.evaluate(pr, ra[0], ra[1], ra[2], ra[3], ra[4]), rrep) / n_ref
    # agreement core vs reference on the subset (a sanity check, not a test)
    da_c, dl_c = thelen.derivatives(pr, ra[3], ra[0], ra[1], ra[2], ra[4])
    da_r, dl_r = thelen.reference.derivatives(pr, ra[3], ra[0], ra[1], ra[2], ra[4])
    agree = {"core vs reference, max |d fiber_velocity| (m/s)": float(np.nanmax(np.abs(dl_c - dl_r)))}
    # -- OpenSim -------------------------------------------------------------
    if HAVE_OSIM and params.shape == () and n_osim > 0:
        om = H.OsimMuscle(params)
        oa = [sub(x, n_osim) for x in (a, lm, lmt, u, v)]
        res = {}

        def run():
            res.update(om.evaluate_many(oa[0], oa[1], oa[2], oa[3], oa[4]))

        times["OpenSim evaluate_many"] = best_of(run, max(1, min(repeat, 3))) / n_osim
        da_c, dl_c = thelen.derivatives(params, oa[3], oa[0], oa[1], oa[2], oa[4])
        ok = np.isfinite(dl_c) & np.isfinite(res["fiber_velocity"])
        agree["core vs OpenSim, max |d fiber_velocity| (m/s)"] = float(np.max(np.abs(dl_c[ok] - res["fiber_velocity"][ok])))
        agree["core vs OpenSim, max |d activation_rate| (1/s)"] = float(np.max(np.abs(da_c - res["activation_rate"])))
        agree["core vs OpenSim, states compared"] = f"{int(ok.sum())} of {n_osim}"
    for k, t in times.items():
        rows.append((label, k, t))
    return times, agree


def print_table(label, times, agree, n, n_ref, n_osim):
    core1 = times["derivatives, threads=1"]
    ref = times["reference.derivatives"]
    osm = times.get("OpenSim evaluate_many")
    print(f"\n== {label} ==  (core on {n:,} states, reference on {n_ref:,}, OpenSim on {n_osim:,}; best of runs)")
    print(f"{'what':36s} {'ns/state':>12s} {'reference/this':>15s} {'OpenSim/this':>13s}")
    for k, t in times.items():
        r1 = ref / t if "evaluate" not in k or "reference" in k or "OpenSim" in k else times["reference.evaluate"] / t
        r2 = f"{osm / t:13.0f}" if osm else f"{'-':>13s}"
        print(f"{k:36s} {t * 1e9:12.1f} {r1:15.1f} {r2}")
    print(f"{'(target: derivatives <= 50 ns/state on one core)':36s}  threads=1: {core1 * 1e9:.1f} ns -> "
          f"{'met' if core1 <= 50e-9 else 'MISSED'}")
    for k, v in agree.items():
        print(f"  {k}: {v if isinstance(v, str) else f'{v:.3g}'}")


def per_call_overhead(params, repeat):
    """us per call of thelen.derivatives / evaluate on a single state (the fixed cost of a call)."""
    args = (0.5, 0.05, 0.30, 0.7, 0.0)
    k = 2000

    def loop_d():
        for _ in range(k):
            thelen.derivatives(params, args[3], args[0], args[1], args[2], args[4])

    def loop_e():
        for _ in range(k):
            thelen.evaluate(params, args[0], args[1], args[2], args[3], args[4])

    return best_of(loop_d, repeat) / k, best_of(loop_e, repeat) / k


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1e5 core states, 2e4 reference, 500 OpenSim, 3 repeats")
    ap.add_argument("--n", type=int, default=1_000_000, help="states for the core")
    ap.add_argument("--n-ref", type=int, default=100_000, help="states for the NumPy reference")
    ap.add_argument("--n-osim", type=int, default=5_000, help="states for OpenSim (0: skip)")
    ap.add_argument("--repeat", type=int, default=7, help="runs per figure; the minimum is reported")
    ap.add_argument("--rust", action="store_true", help="also run the pure-Rust hotloop example")
    ap.add_argument("--seed", type=int, default=2003)
    args = ap.parse_args()
    if args.quick:
        args.n, args.n_ref, args.n_osim, args.repeat = 100_000, 20_000, 500, 3
    ncpu = os.cpu_count() or 1
    print(f"thelen {thelen.__version__}; OpenSim {H.OPENSIM_VERSION if HAVE_OSIM else 'not available'}; "
          f"{ncpu} logical CPUs; numpy {np.__version__}; {time.strftime('%Y-%m-%d %H:%M')}")
    print(f"every figure: minimum of {args.repeat} runs (reference and OpenSim: of {max(1, min(args.repeat, 3))})")
    rng = np.random.default_rng(args.seed)
    rows = []

    soleus = thelen.MuscleParams(**SOLEUS)
    st = make_states(rng, per_state_params(soleus, args.n))
    t1, ag1 = bench_case("soleus", soleus, st, args.n_ref, args.n_osim, args.repeat, ncpu, rows)
    print_table("one muscle (gait2392 soleus), random states", t1, ag1, args.n, args.n_ref, args.n_osim)

    rp = S.random_params(rng, args.n)
    st2 = make_states(rng, rp)
    t2, ag2 = bench_case("random", rp, st2, args.n_ref, 0, args.repeat, ncpu, rows)
    print_table("random per-state parameters, random states", t2, ag2, args.n, args.n_ref, 0)

    d1, e1 = per_call_overhead(soleus, args.repeat)
    print(f"\nper-call cost, one state (Python wrapper + FFI): derivatives {d1 * 1e6:.2f} us, evaluate {e1 * 1e6:.2f} us")

    if args.rust:
        print("\npure Rust (crates/thelen/examples/hotloop.rs: derivatives_many, 1e6 states, one thread, 3 runs):")
        env = dict(os.environ)
        env.setdefault("CARGO_TARGET_DIR", str(ROOT / "target"))
        out = subprocess.run(["cargo", "run", "--release", "-q", "-p", "thelen", "--example", "hotloop"],
                             cwd=ROOT, env=env, capture_output=True, text=True)
        lines = out.stdout.strip().splitlines()
        print("  " + "\n  ".join(lines[:-1] if len(lines) > 1 else lines or [out.stderr.strip()[-500:]]))


if __name__ == "__main__":
    main()
