"""Muscle-parameter calibration: least squares on measured traces with exact gradients.

``thelen.fit`` estimates chosen parameters of one muscle (and, if asked, its
initial state) from measured trajectories such as the tendon force and the
fiber length, the use Thelen (2003) was written for. The model is
``thelen.jax.simulate`` (the ``jax`` extra), its Jacobian with respect to the
free parameters exact (forward-mode differentiation of the integration,
``thelen.jax.simulation``), the minimizer Levenberg-Marquardt with
Marquardt's diagonal scaling, in variables scaled by the starting values and
projected onto the bounds.

Decisions:

* Residuals: for each measured quantity, ``weights[name] * (simulated -
  measured)`` at the output times ``t``. Default weight: 1 / max|measured|
  (each trace counts about equally, whatever its unit).
* Standard errors: from the Jacobian J at the solution, cov = s^2 (J^T J)^-1
  with s^2 = sum(r^2) / (m - n) (the residual variance; m residuals, n free
  values), i.e. the usual asymptotic ones for independent noise of equal
  variance within each weighted trace.
* Identifiability: the singular values of J with its columns scaled by the
  free values; a ratio smallest/largest below ``1e-8`` (the combination
  moves the traces by less than 1e-8 of what the best-determined one does)
  makes the status ``"not_identifiable"``, lists the combination (the
  right singular vector), reports infinite standard errors and is never a
  success.
* Status: ``"converged"`` (relative cost decrease or step below their
  tolerances, or the Gauss-Newton step from the current point changes every
  free value by less than 1e-6 relative, or by less than a thousandth of its
  standard error: the minimum at the resolution of the simulation, or of
  the data's noise; this is checked after every accepted step, so that the
  fit does not spend simulations polishing the cost below the
  simulation's own noise), ``"max_iterations"`` (the best point found, not a success),
  ``"not_identifiable"``, or ``"simulation_failed"`` (at the start).
* float64: the fit switches JAX's float64 on for its own duration
  (``jax.enable_x64``), since it takes and returns NumPy values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .params import BaseParams
from .simulation import SIM_OUTPUTS_OF

__all__ = ["fit", "FitResult", "write_fitted_osim", "plot_fit"]

_STATE = ("initial_activation", "initial_fiber_length")
IDENTIFIABILITY = 1e-8


@dataclass
class FitResult:
    """What ``thelen.fit`` found: ``params`` (of the starting muscle's class, with the fitted values),
    ``values`` and ``standard_errors`` (dicts per free name), ``residuals`` (per measured quantity,
    simulated - measured, unweighted), ``cost_history`` (0.5 sum of weighted squared residuals per
    accepted iteration, the start first), ``status``, ``success``, ``n_simulations`` (simulations
    with their Jacobian counted as one each), ``non_identifiable`` (combinations, as dicts of
    coefficients), ``message``."""

    params: BaseParams
    values: dict[str, float]
    standard_errors: dict[str, float]
    residuals: dict[str, np.ndarray]
    cost_history: list[float]
    status: str
    n_simulations: int
    non_identifiable: list[dict[str, float]] = field(default_factory=list)
    message: str = ""
    initial_activation: float | None = None
    initial_fiber_length: float | None = None
    #: wall time of the first simulation with its Jacobian (JAX's compilation included)
    first_call_seconds: float = math.nan

    @property
    def success(self) -> bool:
        return self.status == "converged"


def _import_jax():
    try:
        import jax  # noqa: F401
        import diffrax  # noqa: F401
    except ImportError:
        raise ImportError("thelen.fit needs the jax extra: pip install thelen[jax]") from None
    import jax

    return jax


def _check_inputs(params, t, measured, free, bounds, weights):
    from ._broadcast import as_params
    from .simulation import _check_t

    params = as_params(params)
    if params.shape != ():
        raise ValueError(f"params: thelen.fit calibrates one muscle, got a set of shape {params.shape}")
    t = _check_t(t)
    if not isinstance(measured, Mapping) or not measured:
        raise ValueError("measured: expected a dict of quantity name -> values on t, e.g. {'tendon_force': ...}")
    names = SIM_OUTPUTS_OF[params.formulation]
    meas = {}
    for k, v in measured.items():
        if k not in names:
            raise ValueError(f"measured: {k!r} is not a quantity of a {params.formulation} simulation; they are {', '.join(names)}")
        arr = np.asarray(v, dtype=float)
        if arr.shape != t.shape:
            raise ValueError(f"measured[{k!r}]: expected {t.size} values (one per output time), got shape {arr.shape}")
        if not np.isfinite(arr).all():
            i = int(np.argmax(~np.isfinite(arr)))
            raise ValueError(f"measured[{k!r}]: values must be finite, got {arr[i]!r} at index {i}")
        meas[k] = arr
    if isinstance(free, str):
        free = [free]
    free = list(free)
    if not free:
        raise ValueError("free: name at least one parameter to fit")
    allowed = set(params.FIELDS) | set(_STATE)
    unknown = [f for f in free if f not in allowed]
    if unknown:
        raise ValueError(f"free: {unknown} are not parameters of {type(params).__name__}; they are {', '.join(params.FIELDS)} (and {', '.join(_STATE)})")
    if len(set(free)) != len(free):
        raise ValueError(f"free: names repeat: {free}")
    bounds = dict(bounds or {})
    for k in bounds:
        if k not in free:
            raise ValueError(f"bounds: {k!r} is not a free parameter ({', '.join(free)})")
    weights = dict(weights or {})
    w = {}
    for k in meas:
        if k in weights:
            wk = np.broadcast_to(np.asarray(weights[k], dtype=float), t.shape)
            if not (np.isfinite(wk).all() and (wk >= 0).all()):
                raise ValueError(f"weights[{k!r}]: must be finite and >= 0")
            w[k] = np.array(wk)
        else:
            scale = float(np.max(np.abs(meas[k])))
            w[k] = np.full(t.shape, 1.0 / scale if scale > 0 else 1.0)
    for k in weights:
        if k not in meas:
            raise ValueError(f"weights: {k!r} is not a measured quantity ({', '.join(meas)})")
    return params, t, meas, free, bounds, w


def fit(
    params: Any,
    t: Any,
    excitation: Any,
    mtu_length: Any,
    measured: Mapping[str, Any],
    free: Sequence[str],
    bounds: Mapping[str, tuple[float, float]] | None = None,
    weights: Mapping[str, Any] | None = None,
    initial_activation: float | None = None,
    initial_fiber_length: float | None = None,
    *,
    rtol: float = 1e-8,
    max_iterations: int = 50,
    ftol: float = 1e-12,
    xtol: float = 1e-10,
) -> FitResult:
    """Fit the ``free`` parameters of one muscle to ``measured`` traces on the output times ``t``.

    ``params``: the starting muscle (MuscleParams, MuscleParams4, MuscleParams3 or MuscleParams30, whose
    formulation, activation rule included, the fit simulates; its other fields are kept);
    ``excitation``, ``mtu_length``: as in ``thelen.simulate``; ``measured``: {quantity: values on t}
    (any quantity of ``thelen.SIM_OUTPUTS``/``SIM_OUTPUTS_OPENSIM4``); ``free``: field names, and
    ``"initial_activation"`` / ``"initial_fiber_length"`` to fit the initial state (else it is the
    given one, or as in ``simulate``: the excitation at t[0] and the equilibrium); ``bounds``:
    {name: (lo, hi)} (default: the field's valid range); ``weights``: {quantity: scalar or (T,)}.
    See the module docstring for the method and the decisions.

    Raises ValueError (naming the argument) for bad input: a measured trace that is not finite or
    not one value per output time, free names that are not parameters, bounds that exclude the start.
    """
    jax = _import_jax()
    params, t, meas, free, bounds, w = _check_inputs(params, t, measured, free, bounds, weights)
    with jax.enable_x64(True):
        return _fit(jax, params, t, excitation, mtu_length, meas, free, bounds, w, initial_activation,
                    initial_fiber_length, rtol, max_iterations, ftol, xtol)


def _start_and_bounds(params, free, bounds, exc, mtu, t, a_given, l_given):
    from . import simulation as _sim

    start, lo, hi = [], [], []
    for k in free:
        if k == "initial_activation":
            v = float(a_given) if a_given is not None else float(np.asarray(exc(t[0])).reshape(-1)[0])
            default = (0.0, 1.0) if params.formulation == "opensim2" else (-math.inf, math.inf)
        elif k == "initial_fiber_length":
            if l_given is not None:
                v = float(l_given)
            else:
                a0 = float(a_given) if a_given is not None else float(np.asarray(exc(t[0])).reshape(-1)[0])
                v = float(_sim.equilibrium_fiber_length(params, a0, float(np.asarray(mtu(t[0])).reshape(-1)[0])))
            default = (0.0, math.inf)
        else:
            v = float(getattr(params, k))
            default = {"pennation_angle_at_optimal": (0.0, math.pi / 2), "flen": (1.0, math.inf), "damping": (0.0, math.inf),
                       "minimum_activation": (0.01, 1.0), "maximum_pennation_angle": (0.0, math.pi / 2)}.get(k, (0.0, math.inf))
        b = bounds.get(k, default)
        try:
            b_lo, b_hi = (float(b[0]), float(b[1]))
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"bounds[{k!r}]: expected (lo, hi), got {b!r}") from None
        if not b_lo < b_hi:
            raise ValueError(f"bounds[{k!r}]: lo must be < hi, got {b!r}")
        if not (b_lo <= v <= b_hi):
            raise ValueError(f"bounds[{k!r}] = {b!r} excludes the start value {v!r}")
        if v == 0.0:
            raise ValueError(f"{k}: the start value is 0; the fit scales each free value by its start, so start away from 0")
        start.append(v)
        lo.append(b_lo)
        hi.append(b_hi)
    return np.array(start), np.array(lo), np.array(hi)


def _fit(jax, params, t, excitation, mtu_length, meas, free, bounds, w, a_given, l_given, rtol, max_iterations, ftol, xtol):
    import jax.numpy as jnp

    from . import jax as tj
    from .signal import as_signal as _np_as_signal

    exc_np = _np_as_signal(excitation, t, "excitation", kind="linear")
    mtu_np = _np_as_signal(mtu_length, t, "mtu_length", kind="linear")
    theta0, lo, hi = _start_and_bounds(params, free, bounds, exc_np, mtu_np, t, a_given, l_given)
    base = tj.as_jax(params)
    exc, _ = tj.signal.as_signal(exc_np)
    mtu, _ = tj.signal.as_signal(mtu_np)
    names = list(meas)
    y_meas = jnp.asarray(np.concatenate([meas[k] for k in names]))
    w_all = jnp.asarray(np.concatenate([w[k] for k in names]))
    fields = [k for k in free if k not in _STATE]

    def simulate(x):
        theta = x * theta0
        vals = dict(zip(free, (theta[i] for i in range(len(free)))))
        p = base._replace(**{k: vals[k] for k in fields})
        a0 = vals.get("initial_activation", a_given)
        l0 = vals.get("initial_fiber_length", l_given)
        r = tj.simulate(p, t, exc, mtu, a0, l0, rtol=rtol, mode="forward", outputs=names, on_failure="return")
        return jnp.concatenate([r[k] for k in names]), r.result_code

    def residual(x):
        y, code = simulate(x)
        return w_all * (y - y_meas), (code, y)

    import time as _time

    t_first = _time.perf_counter()
    # one compiled function returns the residuals and their Jacobian (forward mode, one column per
    # free value): traced and compiled once per fit, with XLA options local to it (_compile)
    jac_fn = _compile(jax, jax.jacfwd(residual, has_aux=True), jnp.ones(len(free)))
    n_sim = 0

    def evaluate(x):
        nonlocal n_sim
        n_sim += 1
        J, (code, y) = jac_fn(jnp.asarray(x))
        r = np.asarray(w_all) * (np.asarray(y) - np.asarray(y_meas))
        return r, np.asarray(J), int(code)

    x = np.ones(len(free))
    xlo, xhi = lo / theta0, hi / theta0
    xlo, xhi = np.minimum(xlo, xhi), np.maximum(xlo, xhi)  # a negative start flips the scaled bounds
    r, J, code = evaluate(x)
    first_call_s = _time.perf_counter() - t_first
    if code != 0 or not np.isfinite(r).all():
        return _result(params, free, theta0, x, r, J, [], "simulation_failed", n_sim, meas, w, names,
                       "the simulation at the start values failed", a_given, l_given)
    cost = 0.5 * float(r @ r)
    history = [cost]
    lam = 1e-3
    status = "max_iterations"
    for _ in range(max_iterations):
        g = J.T @ r
        A = J.T @ J
        d = np.diag(A).copy()
        d[d == 0] = 1.0
        improved = False
        for _try in range(8):  # each try is one simulation (with its Jacobian, reused when accepted)
            try:
                step = -np.linalg.solve(A + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            x_new = np.clip(x + step, xlo, xhi)
            r_new, J_new, code = evaluate(x_new)
            cost_new = 0.5 * float(r_new @ r_new) if code == 0 and np.isfinite(r_new).all() else math.inf
            if cost_new < cost:
                improved = True
                break
            lam *= 10
        # no decrease from a gradient-sized step at a tiny cost: at the minimum to roundoff
        if not improved:
            status = "converged" if _stationary(A, g, cost, r.size) else "max_iterations"
            break
        dx = np.max(np.abs(x_new - x))
        dc = (cost - cost_new) / max(cost, 1e-300)
        x, r, J, cost = x_new, r_new, J_new, cost_new
        history.append(cost)
        lam = max(lam / 10, 1e-12)
        if dc <= ftol or dx <= xtol or cost == 0.0:
            status = "converged"
            break
        # the next Gauss-Newton step would change nothing that matters: stop without simulating it
        if _stationary(J.T @ J, J.T @ r, cost, r.size):
            status = "converged"
            break
    out = _result(params, free, theta0, x, r, J, history, status, n_sim, meas, w, names, "", a_given, l_given)
    out.first_call_seconds = first_call_s
    return out


#: XLA:CPU options of the fit's one compiled function (local to it: JAX's configuration is untouched).
#: Measured (benchmarks/bench_fit.py): XLA's newer fusion emitters spend 3.5 s compiling the
#: simulation with its Jacobian, the classic ones 1.6 s, and the compiled code runs as fast.
CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


def _compile(jax, fn, x):
    """``fn`` jitted and compiled for arguments like ``x``: on the CPU with CPU_COMPILER_OPTIONS
    (where this jaxlib does not know them, with XLA's defaults), elsewhere with XLA's defaults."""
    lowered = jax.jit(fn).lower(x)
    if jax.default_backend() == "cpu":
        try:
            return lowered.compile(compiler_options=CPU_COMPILER_OPTIONS)
        except Exception:  # pragma: no cover - a jaxlib without these options
            pass
    return lowered.compile()


#: No step decreases the cost and the Gauss-Newton step would change no free value by more than this
#: (relative): the minimum, at the resolution of the simulation's tolerance.
STALL_STEP = 1e-6


#: ... or by less than this fraction of its standard error (with noisy data the cost's floor is
#: the noise's, and a step that small changes no estimate anyone could tell apart).
STALL_SE = 1e-3


def _stationary(A, g, cost, m):
    try:
        step = np.linalg.lstsq(A, -g, rcond=None)[0]
        if np.max(np.abs(step)) <= STALL_STEP:
            return True
        n = A.shape[0]
        se = np.sqrt(np.abs(np.diag(np.linalg.pinv(A))) * 2.0 * cost / max(m - n, 1))
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(np.abs(step) <= STALL_SE * se))


def _result(params, free, theta0, x, r, J, history, status, n_sim, meas, w, names, message, a_given, l_given):
    theta = x * theta0
    values = {k: float(v) for k, v in zip(free, theta)}
    m, n = J.shape
    # identifiability: singular values of J with its columns in units of the free values (x = theta/theta0)
    s, vt = np.linalg.svd(J, full_matrices=False)[1:]
    non_ident = []
    if s.size and (s[-1] <= IDENTIFIABILITY * s[0] or not np.isfinite(s).all()):
        for i in np.flatnonzero(s <= IDENTIFIABILITY * s[0]):
            v = vt[i] / np.max(np.abs(vt[i]))
            non_ident.append({k: float(c) for k, c in zip(free, v) if abs(c) > 1e-3})
        if status != "simulation_failed":
            status = "not_identifiable"
            message = ("the measured traces do not determine these combinations of the free values (relative change): "
                       + "; ".join(" + ".join(f"{c:+.3g} {k}" for k, c in comb.items()) for comb in non_ident))
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    if non_ident:
        se = {k: math.inf for k in free}
    else:
        try:
            cov_x = s2 * np.linalg.inv(J.T @ J)
            se = {k: float(abs(t0) * math.sqrt(max(cov_x[i, i], 0.0))) for i, (k, t0) in enumerate(zip(free, theta0))}
        except np.linalg.LinAlgError:
            se = {k: math.inf for k in free}
    fields = {k: v for k, v in values.items() if k not in _STATE}
    fitted = params.replace(**fields) if fields else params
    offset = 0
    residuals = {}
    for k in names:
        size = meas[k].size
        residuals[k] = r[offset:offset + size] / np.where(w[k] > 0, w[k], 1.0)
        offset += size
    if status == "max_iterations":
        message = f"did not converge in the iterations allowed; the best point found is returned (cost {history[-1]:.6g})"
    return FitResult(
        params=fitted, values=values, standard_errors=se, residuals=residuals, cost_history=history, status=status,
        n_simulations=n_sim, non_identifiable=non_ident, message=message,
        initial_activation=values.get("initial_activation", a_given), initial_fiber_length=values.get("initial_fiber_length", l_given),
    )


# ---------------------------------------------------------------------------
# A fitted model file, and the figure (used by ``thelen fit``)
# ---------------------------------------------------------------------------
def write_fitted_osim(model, muscle: str, values: Mapping[str, float], target) -> None:
    """Write a copy of ``model``'s file (an ``OsimModel``) to ``target`` with the fitted ``values``
    of ``muscle``'s fields: each property's text replaced where the muscle's element has it, else
    the property added at the end of the element; every other byte of the file unchanged.
    Written to a temporary file in the target's folder, then renamed (complete or absent)."""
    import os
    import re
    import secrets
    from pathlib import Path

    from .io.osim import _reading

    src = Path(model.path)
    text = src.read_text(encoding="utf-8")
    tag = model.muscle_types[muscle]
    formulation = model.formulation[muscle][0]
    table = _reading(tag, model.version, formulation)[0]
    pattern = re.compile(rf'<{re.escape(tag)}\b[^>]*\bname\s*=\s*"{re.escape(muscle)}"[^>]*>(.*?)</{re.escape(tag)}\s*>', re.S)
    hits = list(pattern.finditer(text))
    if len(hits) != 1:
        raise ValueError(f"{src}: expected one <{tag} name=\"{muscle}\"> element, found {len(hits)}")
    body_start, body_end = hits[0].span(1)
    body = text[body_start:body_end]
    for field_name, value in values.items():
        names = table.get(field_name)
        if not names:
            raise ValueError(f"{src}: {field_name} is not a property of a {tag} read as {formulation}")
        shown = repr(float(value))
        for n in names:
            prop = re.compile(rf"(<{re.escape(n)}\s*>)([^<]*)(</{re.escape(n)}\s*>)")
            if prop.search(body):
                body = prop.sub(rf"\g<1>{shown}\g<3>", body, count=1)
                break
        else:
            indent = re.search(r"\n([ \t]*)<[A-Za-z]", body)
            pad = indent.group(1) if indent else "\t\t\t\t"
            body = body.rstrip() + f"\n{pad}<{names[0]}>{shown}</{names[0]}>\n" + body[len(body.rstrip()):].lstrip("\n")
    out = text[:body_start] + body + text[body_end:]
    target = Path(target)
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        tmp.write_text(out, encoding="utf-8")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def plot_fit(t, measured: Mapping[str, np.ndarray], fitted_result, path, format: str | None = None, title: str = "") -> None:
    """Measured (dots) against the fitted simulation (line), one panel per measured quantity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(measured)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.6 * len(names)), sharex=True, squeeze=False)
    for ax, k in zip(axes[:, 0], names):
        ax.plot(t, measured[k], ".", ms=3, label="measured")
        ax.plot(t, np.asarray(measured[k]) + np.asarray(fitted_result.residuals[k]), "-", lw=1.2, label="fitted")
        ax.set_ylabel(k)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, format=format)
    plt.close(fig)
