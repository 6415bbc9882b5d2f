"""The opensim4 formulation (OpenSim 3.x/4.x Thelen2003Muscle): thelen vs
OpenSim 4.6's own ``Thelen2003Muscle`` on the same work, in the same run.

Run (from the repository root, after ``make setup``)::

    .venv/bin/python benchmarks/bench_opensim4.py [--quick]

(1) state derivatives: ``thelen.derivatives`` of an opensim4 soleus on
    1,000,000 random states (threads=1 and all cores), the opensim2 model on
    the same states beside it, and OpenSim 4.6: set the state, override the
    control, realize Acceleration, read the two state derivatives and the
    tendon force (one Python loop iteration per state), on 3,000 states.
(2) one muscle 1 s at equal or better error: the inputs of
    ``bench_simulate.py`` (1): excitation pulses, a 2 Hz, 1 cm sine on 20 ms
    knots (natural cubic spline, OpenSim's GCVSpline of degree 3 through the
    same points), output every 1 ms, from the same initial state (thelen's
    exact equilibrium). Reference: scipy DOP853 rtol 1e-12 on
    ``thelen.reference_opensim4`` knot to knot (``tests/refsolve.py``).
    OpenSim 4.6 Thelen2003Muscle at accuracy 1e-6, 1e-8, 1e-10 (its default
    RungeKuttaMerson); its time is the faster of a run sampled at the 1,001
    outputs (recording activation, fiber length and tendon force) and one
    asked for t = 1 s only. thelen returns the same three quantities
    (``outputs=["tendon_force"]``), and, in a second series, all 44. The ratio
    is OpenSim(1e-8)'s time over the fastest thelen run whose errors in fiber
    length and tendon force are both at most OpenSim(1e-8)'s.
(3) the 92 gait2392 muscles, read from the model file (opensim4: it is a
    4.x file), for 1 s, each with its own excitation pulses and sinusoidal
    length (as ``bench_simulate.py`` (3)), on all cores, rtol 1e-6 and 1e-8.

Every time is the minimum of ``--repeat`` runs (the machine is shared).
Nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import numpy as np

from _setup import ROOT  # noqa: E402  (puts python/ and tests/ on sys.path)

import thelen  # noqa: E402
from thelen import Signal  # noqa: E402
from thelen.io import read_osim  # noqa: E402

import opensim4_harness as H4  # noqa: E402
from refsolve import reference_solution  # noqa: E402

SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
GAIT2392 = ROOT / "tests" / "data" / "models" / "gait2392_thelen2003muscle.osim"
NCPU = os.cpu_count() or 1


def best_of(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def fmt(s):
    return f"{s * 1e6:.1f} us" if s < 1e-3 else (f"{s * 1e3:.2f} ms" if s < 1 else f"{s:.2f} s")


def part1(args):
    print("=== (1) state derivatives, opensim4 soleus ===")
    rng = np.random.default_rng(1)
    p4 = thelen.MuscleParams4(**SOLEUS)
    p2 = thelen.MuscleParams(**SOLEUS)
    n = 1_000_000 if not args.quick else 200_000
    a, lm, lmt, u, v = H4.random_states4(rng, p4.as_dict(), n)
    ok = thelen.reference_opensim4.evaluate(p4.as_dict(), a, lm, lmt, excitation=u, mtu_speed=v)["tendon_length"] >= 0
    a, lm, lmt, u, v = (x[ok] for x in (a, lm, lmt, u, v))
    n = a.size
    a2 = np.clip(a, 0.0, 1.0)
    u2 = np.clip(u, 0.0, 1.0)
    lm2 = np.maximum(lm, 0.025)
    lmt2 = np.maximum(lmt, lm2)
    ok2 = thelen.reference.evaluate(p2, a2, lm2, lmt2, u2)["tendon_length"] >= 0
    rows = {}
    for th in (1, NCPU):
        rows[f"opensim4 derivatives, threads={th}"] = best_of(lambda th=th: thelen.derivatives(p4, u, a, lm, lmt, v, threads=th), args.repeat)[0] / n
        k2 = int(ok2.sum())
        rows[f"opensim2 derivatives, threads={th}"] = best_of(
            lambda th=th: thelen.derivatives(p2, u2[ok2], a2[ok2], lm2[ok2], lmt2[ok2], v[ok2], threads=th), args.repeat)[0] / k2
    osim = None
    if H4.AVAILABLE:
        m = H4.OsimMuscle4(p4.as_dict())
        model, mus = m._model, m.muscle
        k = 3000 if not args.quick else 500

        def loop():
            for i in range(k):
                s = m._set_state(a[i], lm[i], lmt[i], v[i])
                model.realizeVelocity(s)
                c = model.updControls(s)
                c.set(0, float(u[i]))
                model.setControls(s, c)
                model.realizeAcceleration(s)
                mus.getTendonForce(s)
                mus.getStateVariableDerivativeValue(s, "activation")
                mus.getStateVariableDerivativeValue(s, "fiber_length")

        osim = best_of(loop, max(1, min(args.repeat, 3)))[0] / k
        rows["OpenSim 4.6 Thelen2003Muscle (Python loop)"] = osim
    print(f"{'what':44s} {'ns/state':>10s} {'OpenSim/this':>13s}")
    for name, t in rows.items():
        print(f"{name:44s} {t * 1e9:10.1f} {osim / t if osim else float('nan'):13.0f}")
    try:
        out = subprocess.run(["cargo", "run", "--release", "-q", "-p", "thelen", "--example", "hotloop", "--", "opensim4"],
                             cwd=ROOT, capture_output=True, text=True, timeout=600).stdout
        print("pure Rust loop (examples/hotloop.rs opensim4, 1 thread):", " | ".join(x for x in out.splitlines() if "ns" in x))
    except (OSError, subprocess.SubprocessError) as e:  # pragma: no cover
        print("(cargo not available for the pure Rust loop:", e, ")")
    t1 = rows["opensim4 derivatives, threads=1"]
    print(f"(target: <= 50 ns/state on one core) opensim4 threads=1: {t1 * 1e9:.1f} ns, "
          f"{'met' if t1 <= 50e-9 else 'MISSED'}; opensim2 on the same machine: {rows['opensim2 derivatives, threads=1'] * 1e9:.1f} ns")


def osim_natural_cubic(times, values):
    f = H4.osim.GCVSpline()
    f.setDegree(3)
    for t, y in zip(np.asarray(times, float), np.asarray(values, float)):
        f.addPoint(float(t), float(y))
    return f


def part2(args):
    print("\n=== (2) one opensim4 muscle (gait2392 soleus), 1 s, pulses + sine lMT, at equal or better error ===")
    p = thelen.MuscleParams4(**SOLEUS)
    t_out = np.linspace(0.0, 1.0, 1001)
    knots = np.linspace(0.0, 1.0, 51)
    lmt_k = 0.30 + 0.01 * np.sin(4 * np.pi * knots)
    mtu = Signal.cubic(knots, lmt_k)
    breaks = np.array([0.0, 0.1, 0.2, 0.35, 0.4, 0.55, 0.7, 0.72, 0.85, 1.0])
    levels = np.array([0.05, 0.8, 0.05, 1.0, 0.2, 0.6, 0.05, 0.9, 0.01])
    exc = Signal.steps(breaks, np.concatenate([levels[:1], levels]))
    exc_spec = ("steps", breaks, np.concatenate([levels, levels[-1:]]))
    a0 = float(exc(0.0))
    lm0 = float(thelen.equilibrium_fiber_length(p, a0, float(mtu(0.0))))
    a_ref, l_ref, nfev = reference_solution(p, t_out, exc, mtu, a0, lm0)
    ft_ref = thelen.evaluate(p, a_ref, l_ref, mtu(t_out), mtu_speed=mtu.derivative(t_out)).tendon_force

    def errs(lm, ft):
        return float(np.max(np.abs(lm - l_ref))) / 0.05, float(np.max(np.abs(ft - ft_ref))) / float(ft_ref.max())

    rows = []
    # thelen asked for what the OpenSim run records (activation, fiber length, tendon force), and for all 44 quantities
    for outputs, label in ((["tendon_force"], ""), (None, ", all outputs")):
        for rt in (1e-5, 1e-6, 1e-7, 5e-8, 2e-8, 1e-8, 5e-9, 1e-9, 1e-10):
            tm, r = best_of(lambda rt=rt, o=outputs: thelen.simulate(p, t_out, exc, mtu, a0, lm0, rtol=rt, outputs=o), args.repeat)
            rows.append(("thelen", f"rtol {rt:g}{label}", tm, int(r.stats["n_fev"]), *errs(r.fiber_length, r.tendon_force)))
    o8 = None
    if H4.AVAILABLE:
        for acc in ((1e-6, 1e-8) if args.quick else (1e-6, 1e-8, 1e-10)):
            reps = max(1, args.osim_repeat if acc > 1e-10 else args.osim_repeat // 2)
            full = [H4.simulate4(p.as_dict(), t_out, exc_spec, osim_natural_cubic(knots, lmt_k), (a0, lm0), accuracy=acc) for _ in range(reps)]
            end = [H4.simulate4(p.as_dict(), [0.0, 1.0], exc_spec, osim_natural_cubic(knots, lmt_k), (a0, lm0), accuracy=acc) for _ in range(reps)]
            tm = min(min(x["wall_time"] for x in full), min(x["wall_time"] for x in end))
            rows.append(("OpenSim 4.6", f"accuracy {acc:g}", tm, -1, *errs(full[0]["fiber_length"], full[0]["tendon_force"])))
            if acc == 1e-8:
                o8 = rows[-1]
    print(f"reference: scipy DOP853 rtol 1e-12 on thelen.reference_opensim4 ({nfev} evaluations); peak tendon force {ft_ref.max():.1f} N")
    print(f"{'program':12s} {'setting':30s} {'time':>10s} {'fev':>7s} {'err lM/l0':>10s} {'err FT/peak':>11s} {'OpenSim(1e-8)/this':>19s}")
    for r in rows:
        ratio = f"{o8[2] / r[2]:19.0f}" if o8 else f"{'-':>19s}"
        print(f"{r[0]:12s} {r[1]:30s} {fmt(r[2]):>10s} {r[3] if r[3] >= 0 else '-':>7} {r[4]:10.2e} {r[5]:11.2e} {ratio}")
    if o8:
        for label, pick in (("activation, fiber length, tendon force (as OpenSim records)", lambda r: "all" not in r[1]),
                            ("all 44 quantities", lambda r: "all" in r[1])):
            ok = [r for r in rows if r[0] == "thelen" and pick(r) and r[4] <= o8[4] and r[5] <= o8[5]]
            if ok:
                best = min(ok, key=lambda r: r[2])
                print(f"(2) {label}: fastest thelen run with both errors <= OpenSim(1e-8)'s ({o8[4]:.1e}, {o8[5]:.1e}): "
                      f"{best[1]}, {fmt(best[2])} vs OpenSim {fmt(o8[2])}: {o8[2] / best[2]:.0f}x (target >= 300x)")
            else:
                print(f"(2) {label}: no thelen run reached OpenSim(1e-8)'s errors")


def part3(args):
    print("\n=== (3) the 92 gait2392 muscles (opensim4, from the 4.x model file), 1 s, all cores ===")
    model = read_osim(GAIT2392)
    names = list(model.muscles)
    params = model.params(names)
    assert params.formulation == "opensim4", params.formulation
    n = len(names)
    rng = np.random.default_rng(7)
    t_out = np.linspace(0.0, 1.0, 101)
    breaks = np.arange(0.0, 1.0001, 0.05)
    levels = rng.uniform(0.02, 1.0, (n, breaks.size - 1))
    exc = Signal.steps(breaks, np.concatenate([levels[:, :1], levels], axis=1))
    knots = np.arange(0.0, 1.0001, 0.02)
    l0 = np.asarray(params.optimal_fiber_length)
    lts = np.asarray(params.tendon_slack_length)
    ca = np.cos(np.asarray(params.pennation_angle_at_optimal))
    base = lts * (1.0 + rng.uniform(0.0, 0.03, n)) + l0 * ca * rng.uniform(0.9, 1.1, n)
    amp = l0 * rng.uniform(0.02, 0.1, n)
    hz = rng.uniform(0.5, 3.0, n)
    lmt = Signal.cubic(knots, base[:, None] + amp[:, None] * np.sin(2 * np.pi * hz[:, None] * knots[None, :]))
    for rt in (1e-6, 1e-8):
        tm, r = best_of(lambda rt=rt: thelen.simulate(params, t_out, exc, lmt, rtol=rt, on_failure="return"), args.repeat)
        ok = sum(s == "success" for s in r.status)
        print(f"rtol {rt:g}: {fmt(tm)} for {n} muscles ({ok} succeeded, {int(r.stats['n_fev'].sum())} evaluations) "
              f"(target < 20 ms: {'met' if tm < 0.02 else 'MISSED'}; at rtol 1e-6 on all cores < 5 ms: "
              f"{('met' if tm < 0.005 else 'MISSED') if rt == 1e-6 else '-'})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", default="1,2,3")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--osim-repeat", type=int, default=3)
    args = ap.parse_args()
    if args.quick:
        args.repeat = min(args.repeat, 3)
        args.osim_repeat = 1
    parts = {int(x) for x in args.parts.split(",")}
    print(f"thelen {thelen.__version__}, {NCPU} cores, OpenSim 4.6 {'available' if H4.AVAILABLE else 'NOT installed (OpenSim columns skipped)'}")
    for k, f in ((1, part1), (2, part2), (3, part3)):
        if k in parts:
            f(args)


if __name__ == "__main__":
    main()
