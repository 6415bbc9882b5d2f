"""The cases of ``make fuzz`` (docs/reliability.md): random, adversarial
inputs for every public entry point, each with its oracle.

A case is a function ``case(rng) -> int`` that makes one call (or one
vectorized call) with inputs drawn from ``rng`` and returns how many inputs
it checked; it raises ``Finding`` when the promise does not hold: a result
that is a success with a non-finite quantity, an equilibrium ``evaluate``
refuses, an exception that is not one of the documented types (a panic, an
OverflowError, a NumPy warning...). Hangs are the watchdog's (``run.py``).
"""

# ruff: noqa: B023  (each lambda is called at once, inside its loop iteration)
from __future__ import annotations

import math
import tempfile
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np

import thelen
from thelen import errors
from thelen.params import FIELD_INFO, FIELD_INFO_OPENSIM4

DATA = Path(__file__).resolve().parent.parent / "data"

#: What a public function may raise for bad input: thelen's typed errors and the builtin bases they
#: document (a ValueError/TypeError for a malformed argument, MemoryError before any work).
ALLOWED = (errors.ThelenError, ValueError, TypeError, MemoryError)


class Finding(Exception):
    """A broken promise: what was called, with what, and what came back."""


def _odd(rng: np.random.Generator) -> float:
    return float(rng.choice([0.0, -0.0, 5e-324, 1e-310, 2.2250738585072014e-308, 1e-300, 1e-16, 1e300, 1.7976931348623157e308,
                             -1.0, math.inf, -math.inf, math.nan, 1.0, 0.5, 1e-9, 1e-8]))


def _loguniform(rng: np.random.Generator, lo: float = -320.0, hi: float = 308.0) -> float:
    return float(10.0 ** rng.uniform(lo, hi))


def _value(rng: np.random.Generator, default: float) -> float:
    r = rng.random()
    if r < 0.55:
        return default
    if r < 0.75:
        return default * float(rng.uniform(0.3, 3.0)) if default else float(rng.uniform(0.0, 1.0))
    if r < 0.9:
        return _loguniform(rng)
    return _odd(rng)


def params(rng: np.random.Generator, formulation: str | None = None) -> Any:
    """Parameters of either formulation, most fields default, some extreme; the constructor may refuse."""
    f = formulation or str(rng.choice(["opensim2", "opensim4"]))
    info = FIELD_INFO if f == "opensim2" else FIELD_INFO_OPENSIM4
    kw = {k: _value(rng, v.default) for k, v in info.items()}
    cls = thelen.MuscleParams if f == "opensim2" else thelen.MuscleParams4
    return cls(**kw)


def _state(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    def lengths(scale: float) -> np.ndarray:
        x = scale * np.exp(rng.normal(0.0, 1.0, n))
        wild = rng.random(n) < 0.1
        x[wild] = 10.0 ** rng.uniform(-320, 308, int(wild.sum()))
        return x

    a = rng.uniform(-0.2, 1.2, n)
    a[rng.random(n) < 0.05] = np.nan
    return {"activation": a, "fiber_length": lengths(0.1), "mtu_length": lengths(0.3),
            "excitation": rng.uniform(-0.2, 1.2, n), "mtu_speed": rng.normal(0, 1, n) * 10.0 ** rng.uniform(-3, 3, n)}


def _allowed(call: Callable[[], Any], what: str) -> tuple[bool, Any]:
    """(True, result) or (False, the allowed exception); a Finding for any other exception or a warning."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            warnings.filterwarnings("ignore", message=".*OpenSim's initialisation did not converge.*")
            return True, call()
    except ALLOWED as e:
        return False, e
    except BaseException as e:  # a panic (pyo3's PanicException is a BaseException), OverflowError, a warning...
        if isinstance(e, (KeyboardInterrupt, SystemExit)):
            raise
        raise Finding(f"{what}: {type(e).__module__}.{type(e).__name__}: {e}") from e


def _finite(q: Any, what: str, formulation: str) -> None:
    for k in q:
        v = np.asarray(q[k])
        bad = ~np.isfinite(v)
        if formulation == "opensim2" and k in ("contractile_force", "force_velocity"):
            bad &= np.asarray(q["cos_pennation"]) != 0  # undefined at pennation pi/2 (docs/model.md)
        if formulation == "opensim4" and k in ("fiber_stiffness_along_tendon", "muscle_stiffness"):
            continue  # infinite at pennation pi/2 (docs/reliability.md §2), which evaluate checks itself
        if k == "activation_rate" and "excitation" not in what:
            continue
        if bad.any():
            raise Finding(f"{what}: {k} is not finite ({v[bad].ravel()[:3]}) in a result reported as a success")


def case_params(rng: np.random.Generator) -> int:
    _allowed(lambda: params(rng), "MuscleParams(...)")
    return 1


def case_evaluate(rng: np.random.Generator) -> int:
    ok, p = _allowed(lambda: params(rng), "params")
    if not ok:
        return 1
    n = int(rng.integers(1, 200))
    s = _state(rng, n)
    ok, out = _allowed(lambda: thelen.evaluate(p, s["activation"], s["fiber_length"], s["mtu_length"], excitation=s["excitation"],
                                               mtu_speed=s["mtu_speed"]), "evaluate")
    if ok:
        _finite(out, f"evaluate({p!r}, with excitation)", p.formulation)
    # one state at a time: evaluate and derivatives accept the same states
    for i in range(min(n, 5)):
        a, lm, lmt, u, v = (float(s[k][i]) for k in ("activation", "fiber_length", "mtu_length", "excitation", "mtu_speed"))
        ok_e, e = _allowed(lambda: thelen.evaluate(p, a, lm, lmt, excitation=u, mtu_speed=v), "evaluate")
        ok_d, d = _allowed(lambda: thelen.derivatives(p, u, a, lm, lmt, mtu_speed=v), "derivatives")
        # one domain: derivatives accept a state iff evaluate does, except where evaluate refuses a quantity that
        # derivatives do not report (a tendon force or an energy beyond the float64 range: the field is that quantity)
        states = ("activation", "fiber_length", "mtu_length", "excitation", "mtu_speed")
        if ok_d and not ok_e and getattr(e, "field", None) not in states:
            continue
        if ok_e != ok_d:
            raise Finding(f"evaluate and derivatives disagree on the domain at {p!r}, a={a!r}, lM={lm!r}, lMT={lmt!r}, u={u!r}: "
                          f"evaluate {'accepts' if ok_e else repr(e)}, derivatives {'accept' if ok_d else repr(d)}")
        if ok_d and not all(np.isfinite(x) for x in d):
            raise Finding(f"derivatives: non-finite {d} at {p!r}, a={a!r}, lM={lm!r}, lMT={lmt!r}")
    return n


def case_equilibrium(rng: np.random.Generator) -> int:
    ok, p = _allowed(lambda: params(rng), "params")
    if not ok:
        return 1
    n = int(rng.integers(1, 50))
    s = _state(rng, n)
    a = np.clip(s["activation"], 0, 1) if p.formulation == "opensim2" and rng.random() < 0.8 else s["activation"]
    method = "opensim" if p.formulation == "opensim4" and rng.random() < 0.3 else "exact"
    for i in range(n):
        ok, lm = _allowed(lambda: thelen.equilibrium_fiber_length(p, float(a[i]), float(s["mtu_length"][i]), method=method),
                          "equilibrium_fiber_length")
        if ok:
            ok_e, e = _allowed(lambda: thelen.evaluate(p, float(a[i]), float(lm), float(s["mtu_length"][i])), "evaluate")
            if not ok_e:
                raise Finding(f"equilibrium_fiber_length({p!r}, {a[i]!r}, {s['mtu_length'][i]!r}, method={method!r}) = {lm!r}, "
                              f"which evaluate refuses: {e}")
            _finite(e, "evaluate at an equilibrium", p.formulation)
    return n


def case_simulate(rng: np.random.Generator) -> int:
    ok, p = _allowed(lambda: params(rng), "params")
    if not ok:
        return 1
    k = int(rng.integers(1, 4))
    if k > 1:
        ok, p = _allowed(lambda: p.stack([p] * k), "stack")
        if not ok:
            return 1
    t = np.linspace(0.0, float(rng.choice([0.01, 0.05, 0.2])), int(rng.integers(2, 12)))
    lmt = _loguniform(rng, -2, 1) if rng.random() < 0.8 else _odd(rng)
    u = thelen.Signal.steps([0.0, t[-1] / 2, t[-1]], [float(rng.uniform(0, 1)), float(rng.uniform(0, 1)), 0.5])
    ok, r = _allowed(lambda: thelen.simulate(p, t, u, lmt, max_steps=20_000, on_failure="return"), "simulate")
    if ok:
        if r.success:
            _finite(r, f"simulate({p!r}, mtu_length={lmt!r})", p.formulation)
        elif not all(isinstance(s, str) and s for s in r.status):
            raise Finding(f"simulate: a failure without a status: {r.status}")
    return k


def case_muscles(rng: np.random.Generator) -> int:
    ok, p = _allowed(lambda: params(rng), "params")
    if not ok:
        return 1
    lmt = _loguniform(rng, -2, 1) if rng.random() < 0.8 else _odd(rng)
    ok, m = _allowed(lambda: thelen.Muscles(p, mtu_length=lmt, max_steps=20_000, outputs=("tendon_force", "fiber_length")),
                     "Muscles")
    if not ok:
        return 1
    for _ in range(int(rng.integers(1, 6))):
        dt = float(rng.choice([1e-3, 1e-2, _loguniform(rng, -9, 0), _odd(rng)]))
        a0, l0 = m.activation, m.fiber_length
        ok, out = _allowed(lambda: m.step(dt, float(rng.uniform(-0.1, 1.1)), lmt), f"Muscles.step({dt!r})")
        if ok and not np.isfinite(out).all():
            raise Finding(f"Muscles.step({dt!r}) of {p!r} at mtu_length {lmt!r}: non-finite outputs {out}")
        if not ok:
            if not (np.array_equal(a0, m.activation, equal_nan=True) and np.array_equal(l0, m.fiber_length, equal_nan=True)):
                raise Finding(f"a failed Muscles.step({dt!r}) changed the state")
            break
    for bad in (True, "0.001", None, 10**400, complex(1, 1)):
        _allowed(lambda: m.step(bad, 0.5, lmt), "Muscles.step(odd dt)")
        _allowed(lambda: m.set_state(activation=bad), "Muscles.set_state(odd)")
    return 1


def case_curves(rng: np.random.Generator) -> int:
    from thelen import curves

    n = int(rng.integers(1, 500))
    x = 10.0 ** rng.uniform(-320, 308, n) * rng.choice([-1, 1], n)
    for f in (curves.active_force_length, curves.passive_force_length, curves.tendon_force_length, curves.force_velocity):
        ok, y = _allowed(lambda: f(x), f.__name__)
        if ok and np.isnan(y).any():
            raise Finding(f"{f.__name__}: NaN for finite input {x[np.isnan(y)][:3]}")
    return 4 * n


def case_sampling(rng: np.random.Generator) -> int:
    from thelen import sampling

    ns = [1, 3, 10**30, 2**63, -1, 0, 2.5, True]
    n = ns[int(rng.integers(0, len(ns)))]
    spreads = [0.1, "±10%", "1:2", (0.0, 1e308), "x", -1.0, (5e-324, 1e-310)]
    spread = {str(rng.choice(list(FIELD_INFO))): spreads[int(rng.integers(0, len(spreads)))]}
    _allowed(lambda: sampling.uniform(thelen.MuscleParams(), spread, n, rng=1), "sampling.uniform")
    _allowed(lambda: sampling.normal(thelen.MuscleParams(), spread, n, rng=1), "sampling.normal")
    return 2


def _mutate(raw: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(raw)
    for _ in range(int(rng.integers(1, 8))):
        op = rng.integers(0, 5)
        i = int(rng.integers(0, max(1, len(b))))
        if op == 0 and b:
            b[i % len(b)] = int(rng.integers(0, 256))
        elif op == 1 and b:
            del b[i % len(b): i % len(b) + int(rng.integers(1, 20))]
        elif op == 2:
            b[i:i] = bytes(rng.choice([b"\t", b"\n", b"=", b"nan", b"1e999", b"endheader\n", b"\x00", b"\r", b" "]))
        elif op == 3:
            lines = bytes(b).split(b"\n")
            j = int(rng.integers(0, len(lines)))
            lines.insert(j, lines[j])
            b = bytearray(b"\n".join(lines))
        else:
            b = b[: int(rng.integers(0, len(b) + 1))]
    return bytes(b)


_SOURCES = sorted([*DATA.glob("*.sto"), *DATA.glob("*.mot"), *DATA.glob("*.xml"), *DATA.glob("*.osim")])


def case_files(rng: np.random.Generator) -> int:
    from thelen.io import read_controls, read_osim, read_sto, write_sto

    src = _SOURCES[int(rng.integers(0, len(_SOURCES)))]
    raw = _mutate(src.read_bytes(), rng)
    reader = {".sto": read_sto, ".mot": read_sto, ".xml": read_controls, ".osim": read_osim}[src.suffix]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"m{src.suffix}"
        path.write_bytes(raw)
        ok, table = _allowed(lambda: reader(path), f"{reader.__name__}(mutated {src.name})")
        if ok and reader is read_sto:
            out = Path(d) / "w.sto"
            ok_w, _ = _allowed(lambda: write_sto(out, table), "write_sto(a read table)")
            if ok_w:
                back = read_sto(out)
                if not (np.array_equal(back.time, table.time) and np.array_equal(back.data, table.data) and back.labels == table.labels):
                    raise Finding(f"write_sto then read_sto changed the table read from mutated {src.name}")
    return 1


def case_cli(rng: np.random.Generator) -> int:
    from click.testing import CliRunner

    from thelen.cli import main

    model = str(DATA / "legacy_v20302_arm26.osim")
    num = lambda: str(rng.choice(["0.5", "0.3", "1e300", "-1", "nan", "inf", "5e-324", "0", "x", "1e-310", "0.05"]))  # noqa: E731
    argv = [
        ["equilibrium", model, "--activation", num(), "--mtu-length", num()],
        ["equilibrium", model, "--activation", num(), "--mtu-length", num(), "--method", "opensim"],
        ["info", model],
        ["curves", "--help"],
        ["demo", "--t1", num()] if rng.random() < 0.2 else ["info", str(rng.choice([model, "/nonexistent.osim", __file__]))],
    ][int(rng.integers(0, 5))]
    with tempfile.TemporaryDirectory() as d:
        r = CliRunner().invoke(main, argv, catch_exceptions=True, env={"HOME": d})
    text = r.output + (r.stderr if r.stderr_bytes is not None else "")
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise Finding(f"thelen {' '.join(argv)}: {type(r.exception).__name__}: {r.exception}")
    if "Traceback" in text:
        raise Finding(f"thelen {' '.join(argv)}: printed a traceback")
    return 1


CASES: dict[str, Callable[[np.random.Generator], int]] = {
    "params": case_params, "evaluate": case_evaluate, "equilibrium": case_equilibrium, "simulate": case_simulate,
    "muscles": case_muscles, "curves": case_curves, "sampling": case_sampling, "files": case_files, "cli": case_cli,
}
#: How often each is drawn (the cheap ones more).
WEIGHTS = {"params": 3, "evaluate": 6, "equilibrium": 4, "simulate": 2, "muscles": 2, "curves": 3, "sampling": 1, "files": 3, "cli": 1}

__all__ = ["ALLOWED", "CASES", "WEIGHTS", "Finding"]
