"""Forward simulation and equilibrium: thelen vs OpenSim 4.6 on the same work.

Run (from the repository root, after ``maturin develop --release``)::

    PYTHONPATH=python:tests .venv/bin/python benchmarks/bench_simulate.py [--quick] [--parts 1,2,3]

``--parts 2`` re-runs only the equilibrium benchmark (e.g. after the
equilibrium solver changes); ``--quick`` is a short run (fewer repeats,
smaller batches, fewer OpenSim runs).

Part 1 -- one muscle (gait2392 soleus) for 1 s, at matched accuracy.
    Inputs, identical for both programs:

    * excitation: pulses, ``thelen.Signal.steps`` / OpenSim
      ``PiecewiseConstantFunction`` (the two differ only *at* a jump
      instant -- thelen holds the left value, OpenSim the right -- which
      changes no trajectory);
    * muscle-tendon length: a 2 Hz, 1 cm sine sampled on knots every
      ``--knot-dt`` s (default 20 ms) and interpolated by the natural cubic
      spline: ``thelen.Signal.cubic`` and OpenSim ``GCVSpline`` of degree 3
      through the same points (with zero error variance GCVSpline is the
      interpolating natural cubic spline; OpenSim's ``SimmSpline`` is *not*:
      it differs by ~4e-5 m). The script measures and prints the
      difference of value and derivative at 10,001 times, and the
      difference between OpenSim's path length during the simulation and
      thelen's signal at every output time.

    Both start from the same state: a0 = u(0), lM0 =
    ``thelen.equilibrium_fiber_length`` at t = 0. Output every 1 ms.

    Reference: scipy ``solve_ivp`` DOP853 at rtol 1e-12, atol 1e-14 (lM:
    1e-14 l0) on ``thelen.reference.derivatives`` (the NumPy transcription),
    restarted at every knot of either input. thelen at rtol 1e-12 is checked
    against it (printed).

    Errors: max over the output times of |lM - lM_ref| / l0 and
    |FT - FT_ref| / max(FT_ref).

    OpenSim: ``tests/opensim_harness.simulate`` (RungeKuttaMerson, its
    default, constraint tolerance min(accuracy, 1e-12)) at accuracies 1e-6,
    1e-8, 1e-10; once with the 1,001 output times (errors, steps) and once
    with only t = 1 s requested (time of the integration alone, no
    per-output stops or records); the faster of the two is its time.
    thelen: ``thelen.simulate`` at rtol 1e-4 .. 1e-10 (and 5e-8, 2e-8), events on (default)
    and off, always with the 1,001 output times; time of the whole Python
    call. Optionally (``--thelen4x``) OpenSim's 4.x ``Thelen2003Muscle`` at
    1e-8 (a different model: time and steps only).

Part 2 -- equilibrium solves: ``thelen.equilibrium_fiber_length`` on a batch
    of (activation, lMT) pairs, threads=1 and all cores, vs OpenSim's
    ``Model.equilibrateMuscles`` (harness ``equilibrium``, best of repeats
    per state, averaged over states).

Part 3 -- a batch of 1,000 muscles (the 92 of gait2392, cycled, with every
    parameter perturbed by up to +-10%, fixed seed) for 1 s, each with its
    own excitation pulses (levels per 50 ms piece, shared piece grid) and
    its own sinusoidal length around an operating point (lMT = lTs (1 +
    strain) + l0 cos(alpha0) (0.9..1.1) + sine, natural cubic spline on a
    shared 20 ms grid). thelen on the whole batch (threads=1, all cores),
    OpenSim on a subset (one model each; per muscle the faster of a run
    sampled at the 101 outputs and one asked for t = 1 s only; mean scaled to 1,000). Also the 92
    unperturbed gait2392 muscles. Errors against thelen at rtol 1e-12 on the
    OpenSim subset.

Every time is the minimum of ``--repeat`` runs (the machine is shared);
OpenSim's of fewer (printed). Nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from _setup import HAVE_OSIM, H  # noqa: E402  (puts python/ and tests/ on sys.path)

import thelen  # noqa: E402
from thelen import Signal  # noqa: E402

# the copy in tests/data/models (tests/data/ATTRIBUTION.md); THELEN_GAIT2392 names another
GAIT2392 = Path(
    os.environ.get(
        "THELEN_GAIT2392",
        Path(__file__).resolve().parents[1] / "tests" / "data" / "models" / "gait2392_thelen2003muscle.osim",
    )
)
SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
NCPU = os.cpu_count() or 1


@contextlib.contextmanager
def quiet():
    """Silence OpenSim's console log (the harness switches it to Info to count steps) at the file-descriptor level."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def osim_sim(*a, **kw):
    with quiet():
        return H.simulate(*a, **kw)


def best_of(fn, repeat: int):
    """(minimum wall time in s, last result) of ``repeat`` calls of ``fn``."""
    best, out = math.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def fmt_t(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:8.1f} us"
    if s < 1.0:
        return f"{s * 1e3:8.2f} ms"
    return f"{s:8.2f} s "


# ---------------------------------------------------------------------------
# Inputs shared by both programs
# ---------------------------------------------------------------------------
def osim_natural_cubic(times, values):
    """OpenSim GCVSpline of degree 3 through the points: the natural cubic spline."""
    f = H.osim.GCVSpline()
    f.setDegree(3)
    for t, y in zip(np.asarray(times, float), np.asarray(values, float)):
        f.addPoint(float(t), float(y))
    return f


def pulses(breaks, levels):
    """Level ``levels[i]`` on (breaks[i], breaks[i+1]): the thelen Signal and the OpenSim spec."""
    breaks, levels = np.asarray(breaks, float), np.asarray(levels, float)
    sig = Signal.steps(breaks, np.concatenate([levels[..., :1], levels], axis=-1))
    spec = ("steps", breaks, np.concatenate([levels, levels[..., -1:]], axis=-1)) if levels.ndim == 1 else None
    return sig, spec


def piece_breaks(*sigs):
    return np.unique(np.concatenate([s.breakpoints for s in sigs]))


# ---------------------------------------------------------------------------
# Reference: scipy DOP853 on thelen.reference.derivatives, knot to knot
# ---------------------------------------------------------------------------
def scipy_reference(params, exc: Signal, mtu: Signal, a0, lm0, t_out, rtol=1e-12, atol=1e-14):
    from scipy.integrate import solve_ivp

    l0 = float(params.optimal_fiber_length)
    brk = piece_breaks(exc, mtu)
    brk = brk[(brk >= t_out[0]) & (brk <= t_out[-1])]
    brk = np.unique(np.concatenate([[t_out[0]], brk, [t_out[-1]]]))
    out = np.empty((2, t_out.size))
    y = np.array([a0, lm0], float)
    out[:, 0] = y
    nfev = 0
    mt, mc = mtu.times, mtu.coef[0]
    for t_a, t_b in zip(brk[:-1], brk[1:]):
        u = float(exc(0.5 * (t_a + t_b)))
        k = int(np.clip(np.searchsorted(mt, 0.5 * (t_a + t_b)) - 1, 0, mt.size - 2))
        c0, c1, c2, c3 = (float(x) for x in mc[k])
        tk = float(mt[k])

        def rhs(t, y, u=u, c0=c0, c1=c1, c2=c2, c3=c3, tk=tk):
            s = t - tk
            lmt = c0 + s * (c1 + s * (c2 + s * c3))
            vmt = c1 + s * (2.0 * c2 + s * 3.0 * c3)
            da, dl = thelen.reference.derivatives(params, u, y[0], y[1], lmt, vmt)
            return [float(da), float(dl)]

        sol = solve_ivp(rhs, (t_a, t_b), y, method="DOP853", rtol=rtol, atol=[atol, atol * l0], dense_output=True)
        if not sol.success:
            raise RuntimeError(sol.message)
        nfev += sol.nfev
        sel = (t_out > t_a) & (t_out <= t_b)
        if sel.any():
            out[:, sel] = sol.sol(t_out[sel])
            out[:, np.flatnonzero(sel)[-1]] = sol.y[:, -1] if t_out[sel][-1] == t_b else out[:, np.flatnonzero(sel)[-1]]
        y = sol.y[:, -1]
    ft = thelen.reference.evaluate(params, out[0], out[1], mtu(t_out))["tendon_force"]
    return {"activation": out[0], "fiber_length": out[1], "tendon_force": ft, "nfev": nfev}


def errors(params_row, ref, lm, ft):
    l0 = float(params_row.optimal_fiber_length)
    return (float(np.max(np.abs(lm - ref["fiber_length"]))) / l0,
            float(np.max(np.abs(ft - ref["tendon_force"]))) / float(np.max(np.abs(ref["tendon_force"]))))


# ---------------------------------------------------------------------------
# The 4.x Thelen2003Muscle, through the harness (optional)
# ---------------------------------------------------------------------------
@contextlib.contextmanager
def thelen4x():
    """Make the harness build OpenSim's 4.x ``Thelen2003Muscle`` (no Vmax0/damping; Vmax = max_contraction_velocity;
    min_control 0.01 = its minimum_activation; the inputs of (1) never go below 0.01)."""
    old_cls, old_props = H.MUSCLE_CLASS, dict(H.PROPERTY_NAMES)
    H.MUSCLE_CLASS = "Thelen2003Muscle"
    H.PROPERTY_NAMES.clear()
    H.PROPERTY_NAMES.update({k: v for k, v in old_props.items() if k not in ("vmax", "vmax0", "damping")})
    H.PROPERTY_NAMES["vmax"] = "max_contraction_velocity"
    old_set = H._set_double

    def set_double(obj, name, value):  # the 4.x class needs min_control >= minimum_activation (0.01)
        old_set(obj, name, max(value, 0.01) if name == "min_control" else value)

    H._set_double = set_double
    try:
        yield
    finally:
        H._set_double = old_set
        H.MUSCLE_CLASS = old_cls
        H.PROPERTY_NAMES.clear()
        H.PROPERTY_NAMES.update(old_props)


# ---------------------------------------------------------------------------
# Part 1
# ---------------------------------------------------------------------------
def part1(args, summary):
    print("\n=== (1) one muscle (gait2392 soleus), 1 s, excitation pulses + sinusoidal lMT (natural cubic spline) ===")
    p = thelen.MuscleParams(**SOLEUS)
    t_out = np.linspace(0.0, 1.0, 1001)
    knots = np.linspace(0.0, 1.0, int(round(1.0 / args.knot_dt)) + 1)
    lmt_k = 0.30 + 0.01 * np.sin(4 * np.pi * knots)
    mtu = Signal.cubic(knots, lmt_k)
    breaks = np.array([0.0, 0.1, 0.2, 0.35, 0.4, 0.55, 0.7, 0.72, 0.85, 1.0])
    levels = np.array([0.05, 0.8, 0.05, 1.0, 0.2, 0.6, 0.05, 0.9, 0.01])
    exc, exc_spec = pulses(breaks, levels)
    a0 = float(exc(0.0))
    lm0 = float(thelen.equilibrium_fiber_length(p, a0, float(mtu(0.0))))
    print(f"inputs: {knots.size} spline knots ({args.knot_dt * 1e3:g} ms), {breaks.size - 2} excitation jumps, "
          f"a0 = {a0}, lM0 = {lm0:.12g} m (thelen equilibrium), output every 1 ms ({t_out.size} times)")

    # the same lMT(t) in both programs
    if HAVE_OSIM:
        f = osim_natural_cubic(knots, lmt_k)
        tt = np.linspace(0.0, 1.0, 10001)
        fo = np.array([f.calcValue(H.osim.Vector(1, float(x))) for x in tt])
        do = np.array([f.calcDerivative(H.osim.StdVectorInt([0]), H.osim.Vector(1, float(x))) for x in tt])
        print(f"check: OpenSim GCVSpline(3) vs thelen Signal.cubic at 10,001 times: max |dlMT| = {np.max(np.abs(fo - mtu(tt))):.2e} m, "
              f"max |d lMT'| = {np.max(np.abs(do - mtu.derivative(tt))):.2e} m/s")

    # reference
    tr0 = time.perf_counter()
    ref = scipy_reference(p, exc, mtu, a0, lm0, t_out)
    tr = time.perf_counter() - tr0
    tight = thelen.simulate(p, t_out, exc, mtu, a0, lm0, rtol=1e-12)
    e_tight = errors(p, ref, tight.fiber_length, tight.tendon_force)
    print(f"reference: scipy DOP853 rtol 1e-12 on thelen.reference.derivatives, {ref['nfev']} evaluations, {tr:.1f} s; "
          f"thelen rtol 1e-12 vs it: lM err {e_tight[0]:.2e} l0, FT err {e_tight[1]:.2e} of peak "
          f"(peak FT {np.max(ref['tendon_force']):.1f} N)")

    rows = []  # (who, setting, time, steps, rejected, fev, events, segments, err_l, err_f)
    # thelen
    # decades, and (events on) steps between 1e-7 and 1e-8, where OpenSim(1e-8)'s error falls, to match it closely
    for ev in (True, False):
        for rt in ([1e-4, 1e-5, 1e-6, 1e-7, 5e-8, 2e-8, 1e-8, 1e-9, 1e-10] if ev else [10.0 ** -k for k in range(4, 11)]):

            def run(rt=rt, ev=ev):
                return thelen.simulate(p, t_out, exc, mtu, a0, lm0, rtol=rt, events=ev)

            tm, r = best_of(run, args.repeat)
            el, ef = errors(p, ref, r.fiber_length, r.tendon_force)
            st = {k2: int(v) for k2, v in r.stats.items()}
            rows.append(("thelen", f"rtol {rt:g}, events {'on' if ev else 'off'}", tm, st["n_accepted"], st["n_rejected"],
                         st["n_fev"], st["n_events"], st["n_segments"], el, ef))
    # OpenSim
    osim_rows = {}
    if HAVE_OSIM:
        accs = (1e-6, 1e-8) if args.quick else (1e-6, 1e-8, 1e-10)
        for acc in accs:
            reps = args.osim_repeat if acc > 1e-10 else max(1, args.osim_repeat // 2)
            runs = [osim_sim(p, t_out, exc_spec, osim_natural_cubic(knots, lmt_k), a0, lm0, accuracy=acc, count_steps=(i == 0))
                    for i in range(reps)]
            r = runs[0]
            t_sampled = min(x["wall_time"] for x in runs)
            t_end = min(osim_sim(p, [1.0], exc_spec, osim_natural_cubic(knots, lmt_k), a0, lm0, accuracy=acc,
                                   count_steps=False)["wall_time"] for _ in range(reps))
            el, ef = errors(p, ref, r["fiber_length"], r["tendon_force"])
            dl = float(np.max(np.abs(r["mtu_length"] - mtu(t_out))))
            inside = ~np.isin(t_out, breaks)
            du = float(np.max(np.abs(r["excitation"][inside] - exc(t_out[inside]))))
            rows.append(("OpenSim", f"accuracy {acc:g}", min(t_sampled, t_end), r["steps_taken"],
                         (r["steps_attempted"] or 0) - (r["steps_taken"] or 0), None, None, None, el, ef))
            osim_rows[acc] = rows[-1]
            print(f"OpenSim {acc:g}: time with 1,001 outputs {fmt_t(t_sampled)}, with t=1 only {fmt_t(t_end)} (min of {reps}); "
                  f"its path length vs thelen's lMT at the outputs: max {dl:.1e} m; excitation (off the jump instants): max {du:.1e}")
        if args.thelen4x:
            with thelen4x():
                runs = [osim_sim(p, [1.0], exc_spec, osim_natural_cubic(knots, lmt_k), a0, lm0, accuracy=1e-8,
                                   count_steps=(i == 0)) for i in range(args.osim_repeat)]
            rows.append(("OpenSim 4.x Thelen2003Muscle", "accuracy 1e-08 (other model)", min(x["wall_time"] for x in runs),
                         runs[0]["steps_taken"], (runs[0]["steps_attempted"] or 0) - (runs[0]["steps_taken"] or 0),
                         None, None, None, math.nan, math.nan))

    print(f"\n{'program':10s} {'setting':24s} {'time':>11s} {'steps':>6s} {'rej':>5s} {'fev':>6s} {'events':>6s} {'segs':>5s} "
          f"{'err lM/l0':>10s} {'err FT/peak':>11s} {'OpenSim(1e-8)/this':>19s}")
    o8 = osim_rows.get(1e-8)
    for r in rows:
        ratio = f"{o8[2] / r[2]:19.0f}" if o8 else f"{'-':>19s}"
        cells = [f"{x:6d}" if isinstance(x, int) else f"{'-':>6s}" for x in (r[3], r[4], r[5], r[6], r[7])]
        print(f"{r[0][:10]:10s} {r[1]:24s} {fmt_t(r[2]):>11s} {cells[0]} {cells[1][1:]:>5s} {cells[2]} {cells[3]} {cells[4][1:]:>5s} "
              f"{r[8]:10.2e} {r[9]:11.2e} {ratio}")
    if o8:
        ok = [r for r in rows if r[0] == "thelen" and "events on" in r[1] and r[8] <= o8[8] and r[9] <= o8[9]]
        if ok:
            best = min(ok, key=lambda r: r[2])
            ratio = o8[2] / best[2]
            print(f"\n(1) fastest thelen run (events on) with both errors <= OpenSim(1e-8)'s ({o8[8]:.1e}, {o8[9]:.1e}): "
                  f"{best[1]}, {fmt_t(best[2]).strip()} vs OpenSim {fmt_t(o8[2]).strip()}: {ratio:.0f}x (target >= 1000x)")
            summary["(1) one muscle 1 s, OpenSim(1e-8) / thelen at <= its error"] = f"{ratio:.0f}x ({best[1]}: {fmt_t(best[2]).strip()})"
        else:
            print("\n(1) no thelen run reached OpenSim(1e-8)'s errors")
    # where the time goes: the fixed cost of a call
    tfix, _ = best_of(lambda: thelen.simulate(p, [0.0, 1.0], 0.5, 0.3, 0.5, 0.05, rtol=1e-4), args.repeat)
    t2, r2 = best_of(lambda: thelen.simulate(p, [0.0, 1.0], exc, mtu, a0, lm0, rtol=1e-6), args.repeat)
    print(f"fixed cost: a trivial 1-muscle call (constant inputs, 2 output times, rtol 1e-4) takes {fmt_t(tfix).strip()}; "
          f"part (1) at rtol 1e-6 with 2 output times instead of 1,001: {fmt_t(t2).strip()} ({int(r2.stats['n_fev'])} fev)")


# ---------------------------------------------------------------------------
# Part 2
# ---------------------------------------------------------------------------
def part2(args, summary):
    print("\n=== (2) equilibrium fiber length ===")
    p = thelen.MuscleParams(**SOLEUS)
    rng = np.random.default_rng(args.seed)
    n = args.n_eq
    a = rng.uniform(0.0, 1.0, n)
    l0, lts, al = SOLEUS["optimal_fiber_length"], SOLEUS["tendon_slack_length"], SOLEUS["pennation_angle_at_optimal"]
    lmt = lts * (1.0 + rng.uniform(0.0, 0.04, n)) + l0 * math.cos(al) * rng.uniform(0.7, 1.3, n)
    res = {}
    for th in (1, NCPU):
        tm, lm = best_of(lambda th=th: thelen.equilibrium_fiber_length(p, a, lmt, threads=th), args.batch_repeat)
        res[th] = tm / n
    print(f"thelen equilibrium_fiber_length on {n:,} (a, lMT) pairs (soleus; a in [0,1], lMT = lTs(1+[0,4%]) + l0 cos(alpha0)[0.7,1.3]), "
          f"min of {args.batch_repeat}:")
    for th, t in res.items():
        print(f"  threads={th}: {t * 1e9:9.1f} ns/solve")
    if not HAVE_OSIM:
        return
    k = args.n_eq_osim
    times, dls = [], []
    for i in range(k):
        try:
            r = H.equilibrium(p, float(a[i]), float(lmt[i]), repeat=args.osim_eq_repeat)
        except RuntimeError:
            continue
        times.append(r["time_per_call"])
        dls.append(abs(r["fiber_length"] - lm[i]) / l0)
    to = float(np.mean(times))
    print(f"OpenSim equilibrateMuscles: {len(times)} of {k} states solved, mean over states of the best of {args.osim_eq_repeat} calls: "
          f"{to * 1e6:.2f} us/solve; |lM_OpenSim - lM_thelen| / l0: median {np.median(dls):.1e}, max {np.max(dls):.1e}")
    print(f"\n{'':28s} {'ns/solve':>10s} {'OpenSim/this':>13s}")
    for th, t in res.items():
        print(f"{'thelen threads=' + str(th):28s} {t * 1e9:10.1f} {to / t:13.0f}")
    print(f"{'OpenSim':28s} {to * 1e9:10.1f} {1:13.0f}")
    summary["(2) equilibrium, OpenSim / thelen"] = (f"{to / res[1]:.0f}x threads=1, {to / res[NCPU]:.0f}x threads={NCPU} "
                                                   f"(thelen {res[1] * 1e9:.0f} / {res[NCPU] * 1e9:.0f} ns, OpenSim {to * 1e6:.1f} us)")


# ---------------------------------------------------------------------------
# Part 3
# ---------------------------------------------------------------------------
def gait_batch(n, seed, perturb=0.10):
    """n muscles: gait2392's 92 cycled, every parameter scaled by U(1-perturb, 1+perturb) (n == 92, perturb 0: as read)."""
    from thelen.io.osim import read_osim

    model = read_osim(GAIT2392, formulation="opensim2")  # this benchmark times the opensim2 model
    base = model.params()
    rng = np.random.default_rng(seed)
    idx = np.arange(n) % base.size
    vals = {}
    for f, v in base.as_dict().items():
        x = np.asarray(v, float)[idx] * (rng.uniform(1 - perturb, 1 + perturb, n) if perturb else 1.0)
        vals[f] = x
    vals["pennation_angle_at_optimal"] = np.minimum(vals["pennation_angle_at_optimal"], 1.4)
    vals["flen"] = np.maximum(vals["flen"], 1.01)
    names = [model.names[i] for i in idx]
    return thelen.MuscleParams(**vals), names


def batch_inputs(params, seed, knot_dt=0.02, piece_dt=0.05):
    n = params.size
    rng = np.random.default_rng(seed + 1)
    l0, lts, al = (np.asarray(getattr(params, f)) for f in ("optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal"))
    knots = np.linspace(0.0, 1.0, int(round(1.0 / knot_dt)) + 1)
    op = lts * (1.0 + rng.uniform(0.0, 0.03, n)) + l0 * np.cos(al) * rng.uniform(0.9, 1.1, n)
    amp = l0 * rng.uniform(0.05, 0.2, n)
    w = 2 * np.pi * rng.uniform(0.5, 3.0, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    lmt_k = op[:, None] + amp[:, None] * np.sin(w[:, None] * knots[None, :] + ph[:, None])
    mtu = Signal.cubic(knots, lmt_k)
    breaks = np.linspace(0.0, 1.0, int(round(1.0 / piece_dt)) + 1)
    on = rng.uniform(size=(n, breaks.size - 1)) < 0.35
    levels = np.where(on, rng.uniform(0.3, 1.0, on.shape), rng.uniform(0.01, 0.05, on.shape))
    exc, _ = pulses(breaks, levels)
    return exc, mtu, knots, lmt_k, breaks, levels


def part3(args, summary):
    print("\n=== (3) batches: 1,000 perturbed gait2392 muscles, and the 92 gait2392 muscles, 1 s ===")
    n = args.n_batch
    params, names = gait_batch(n, args.seed)
    exc, mtu, knots, lmt_k, breaks, levels = batch_inputs(params, args.seed)
    t_out = np.linspace(0.0, 1.0, 101)
    t_out_fine = np.linspace(0.0, 1.0, 1001)
    rows = []
    results = {}
    for rt in args.batch_rtols:
        for th in (1, NCPU):
            tm, r = best_of(lambda rt=rt, th=th: thelen.simulate(params, t_out, exc, mtu, rtol=rt, threads=th, on_failure="return"), args.batch_repeat)
            rows.append((f"thelen {n} muscles", f"rtol {rt:g}, threads={th}, 101 outputs", tm, r))
            results[(rt, th)] = (tm, r)
    rt0 = args.batch_rtols[0]
    tm, r = best_of(lambda: thelen.simulate(params, t_out_fine, exc, mtu, rtol=rt0, threads=NCPU, on_failure="return"), args.batch_repeat)
    rows.append((f"thelen {n} muscles", f"rtol {rt0:g}, threads={NCPU}, 1001 outputs", tm, r))
    tm, r = best_of(lambda: thelen.simulate(params, [0.0, 1.0], exc, mtu, rtol=rt0, threads=NCPU, on_failure="return"), args.batch_repeat)
    rows.append((f"thelen {n} muscles", f"rtol {rt0:g}, threads={NCPU}, 2 outputs", tm, r))

    # the 92 gait2392 muscles as read
    p92, _ = gait_batch(92, args.seed, perturb=0.0)
    e92, m92, *_ = batch_inputs(p92, args.seed)
    for rt in args.batch_rtols:
        for th in (1, NCPU):
            tm, r = best_of(lambda rt=rt, th=th: thelen.simulate(p92, t_out, e92, m92, rtol=rt, threads=th, on_failure="return"), args.repeat)
            rows.append(("thelen 92 gait2392", f"rtol {rt:g}, threads={th}, 101 outputs", tm, r))

    # OpenSim on a subset, and the errors there
    k = min(args.n_batch_osim, n) if HAVE_OSIM else 0
    sub = np.linspace(0, n - 1, k).astype(int) if k else np.array([], int)
    o_times, o_steps, o_err, t_err = [], [], [], {rt: [] for rt in args.batch_rtols}
    for i in sub:
        pi = thelen.MuscleParams(**{f: float(np.asarray(v)[i]) for f, v in params.as_dict().items()})
        ei, _ = pulses(breaks, levels[i])
        mi = Signal.cubic(knots, lmt_k[i])
        spec = ("steps", breaks, np.concatenate([levels[i], levels[i, -1:]]))
        ref = thelen.simulate(pi, t_out, ei, mi, rtol=1e-12)
        a0 = float(ref.activation[0])
        lm0 = float(ref.fiber_length[0])
        refd = {"fiber_length": ref.fiber_length, "tendon_force": ref.tendon_force}
        runs = [osim_sim(pi, t_out[1:], spec, osim_natural_cubic(knots, lmt_k[i]), a0, lm0, accuracy=1e-8, count_steps=(j == 0))
                for j in range(args.osim_batch_repeat)]
        t_end = min(osim_sim(pi, [1.0], spec, osim_natural_cubic(knots, lmt_k[i]), a0, lm0, accuracy=1e-8,
                             count_steps=False)["wall_time"] for _ in range(args.osim_batch_repeat))
        o_times.append(min(t_end, min(x["wall_time"] for x in runs)))  # as in (1): the faster of sampled / end only
        o_steps.append(runs[0]["steps_taken"] or 0)
        o_err.append(errors(pi, {k2: v[1:] for k2, v in refd.items()}, runs[0]["fiber_length"], runs[0]["tendon_force"]))
        for rt in args.batch_rtols:
            rr = results[(rt, 1)][1]
            t_err[rt].append(errors(pi, refd, rr.fiber_length[i], rr.tendon_force[i]))

    print(f"{'what':20s} {'setting':38s} {'time':>11s} {'steps/muscle':>13s} {'fev/muscle':>11s} {'segs':>5s} {'evts':>5s} {'failed':>7s}")
    for who, setting, tm, r in rows:
        st = r.stats
        nf = sum(s != "success" for s in r.status)
        print(f"{who:20s} {setting:38s} {fmt_t(tm):>11s} {st['n_accepted'].mean():13.1f} {st['n_fev'].mean():11.1f} "
              f"{st['n_segments'].mean():5.0f} {st['n_events'].mean():5.1f} {nf:7d}")
    if k:
        to1 = float(np.mean(o_times))
        to_n = to1 * n
        oe = np.max(np.array(o_err), axis=0)
        print(f"{'OpenSim (scaled)':20s} {f'accuracy 1e-8, {k} muscles x {n // max(k, 1)}':38s} {fmt_t(to_n):>11s} "
              f"{np.mean(o_steps):13.1f} {'-':>11s}   (mean {fmt_t(to1).strip()} per muscle, min of {args.osim_batch_repeat})")
        print(f"\nerrors on the {k} OpenSim muscles vs thelen rtol 1e-12 (max over muscles and the 101 outputs): "
              f"OpenSim 1e-8: lM {oe[0]:.2e} l0, FT {oe[1]:.2e} of peak")
        for rt in args.batch_rtols:
            te = np.max(np.array(t_err[rt]), axis=0)
            print(f"  thelen rtol {rt:g}: lM {te[0]:.2e} l0, FT {te[1]:.2e} of peak")
        print(f"\n{'thelen run (1,000 muscles)':40s} {'time':>11s} {'OpenSim(1e-8)/this':>19s} {'errors <= OpenSim':>18s}")
        for (rt, th), (tm, _r) in results.items():
            te = np.max(np.array(t_err[rt]), axis=0)
            ok = te[0] <= oe[0] and te[1] <= oe[1]
            print(f"{f'rtol {rt:g}, threads={th}':40s} {fmt_t(tm):>11s} {to_n / tm:19.0f} {'yes' if ok else 'no':>18s}")
        good = [(tm, rt, th) for (rt, th), (tm, r) in results.items()
                if all(e <= o for e, o in zip(np.max(np.array(t_err[rt]), axis=0), oe))]
        if good:
            tm, rt, th = min(good)
            summary["(3) 1,000 muscles, OpenSim(1e-8, scaled) / thelen at <= its error"] = f"{to_n / tm:.0f}x (rtol {rt:g}, threads={th}: {fmt_t(tm).strip()})"
    t92 = {(s.split(',')[0], s.split(',')[1].strip()): tm for who, s, tm, r in rows if who.startswith("thelen 92")}
    summary["(3) 92 gait2392 muscles 1 s (target < 20 ms)"] = ", ".join(f"{a}, {b}: {fmt_t(v).strip()}" for (a, b), v in t92.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short run")
    ap.add_argument("--parts", default="1,2,3", help="comma-separated parts to run (1, 2, 3)")
    ap.add_argument("--repeat", type=int, default=15, help="runs per thelen figure; the minimum is reported")
    ap.add_argument("--batch-repeat", type=int, default=5, help="runs per figure of the 1,000-muscle batch and of (2)")
    ap.add_argument("--osim-repeat", type=int, default=3, help="runs per OpenSim figure in (1)")
    ap.add_argument("--knot-dt", type=float, default=0.02, help="spacing of the lMT spline knots in (1), s")
    ap.add_argument("--n-eq", type=int, default=1_000_000)
    ap.add_argument("--n-eq-osim", type=int, default=100)
    ap.add_argument("--osim-eq-repeat", type=int, default=10)
    ap.add_argument("--n-batch", type=int, default=1000)
    ap.add_argument("--n-batch-osim", type=int, default=12)
    ap.add_argument("--osim-batch-repeat", type=int, default=2)
    ap.add_argument("--batch-rtols", default="1e-6,1e-7,5e-8,4e-8,3e-8,2e-8,1e-8")
    ap.add_argument("--thelen4x", action="store_true", help="also time OpenSim's 4.x Thelen2003Muscle in (1)")
    ap.add_argument("--seed", type=int, default=2392)
    args = ap.parse_args()
    if args.quick:
        args.repeat, args.batch_repeat, args.osim_repeat, args.n_eq, args.n_eq_osim, args.osim_eq_repeat = 3, 2, 1, 100_000, 10, 5
        args.n_batch_osim, args.osim_batch_repeat = 3, 1
    args.batch_rtols = [float(x) for x in args.batch_rtols.split(",")]
    parts = {int(x) for x in args.parts.split(",")}
    print(f"thelen {thelen.__version__}; OpenSim {H.OPENSIM_VERSION if HAVE_OSIM else 'not available'}; {NCPU} logical CPUs; "
          f"{time.strftime('%Y-%m-%d %H:%M')}; thelen times: min of {args.repeat} runs (1,000-muscle batch and equilibrium: of {args.batch_repeat})")
    summary = {}
    if 1 in parts:
        part1(args, summary)
    if 2 in parts:
        part2(args, summary)
    if 3 in parts:
        part3(args, summary)
    print("\n=== summary ===")
    for k, v in summary.items():
        print(f"{k}: {v}")


if __name__ == "__main__":
    main()
