"""Figures of the model's curves and of simulations (matplotlib, the ``plot`` extra).

* :func:`plot_curves`: the four normalized curves of the seed's Figure 1
  (active and passive force-length, force-velocity, tendon force-strain).
* :func:`plot_simulation`: excitation and activation, fiber length and
  tendon force over time, one line per muscle.

matplotlib is imported inside the functions (``pip install thelen[plot]``),
so ``import thelen`` never needs it. With ``path`` the figure is drawn with
the non-interactive Agg backend and saved (the format follows the suffix:
``.png``, ``.pdf``, ``.svg``...); either way the Figure is returned.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np

__all__ = ["plot_curves", "plot_simulation"]

#: Curve constants of a MuscleParams (the fields that shape the normalized curves).
CURVE_FIELDS: tuple[str, ...] = ("kshape_active", "fmax_muscle_strain", "kshape_passive", "fmax_tendon_strain", "af", "flen")


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("thelen.plot needs matplotlib: pip install 'thelen[plot]' (or pip install matplotlib)") from exc
    return matplotlib


def _figure(figsize):
    """A Figure not attached to pyplot (no GUI, no global state): Agg canvas."""
    _pyplot()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike | None, fmt: str | None = None) -> None:
    if path is not None:
        fig.savefig(path, dpi=120, format=fmt)


def plot_curves(
    params: Any = None,
    path: str | os.PathLike | None = None,
    *,
    activations: Sequence[float] = (1.0, 0.5, 0.25),
    title: str | None = None,
    format: str | None = None,
):
    """The 2x2 figure of the normalized curves of one muscle (default: the seed's constants).

    Panels: (a) active force-length ``a * fl(lM/l0)`` for each of
    ``activations``; (b) passive force-length ``F^PE/F0``; (c) force-velocity
    ``a * F_V(v)`` against the fiber velocity in units of Vmax (negative =
    shortening) for each activation; (d) tendon force ``F^T/F0`` against the
    tendon strain. ``params`` is a single-muscle MuscleParams (only the curve
    constants matter). Returns the matplotlib Figure; saves it to ``path``
    when given (``format`` overrides the format the suffix implies).
    """
    from . import curves
    from .params import DEFAULTS, MuscleParams

    if params is None:
        params = MuscleParams()
    if not isinstance(params, MuscleParams) or params.shape != ():
        raise ValueError("plot_curves: params must be a single-muscle MuscleParams")
    acts = [float(a) for a in activations]
    if not acts or any(not 0 < a <= 1 for a in acts):
        raise ValueError(f"plot_curves: activations must be in (0, 1], got {activations!r}")
    p = params
    fig = _figure((10, 7.5))
    axs = fig.subplots(2, 2)
    colors = ["#1f4e9c", "#3d8fd1", "#8cc3ef", "#b5d8f5", "#d9ecfa"]

    # (a) active force-length
    ax = axs[0, 0]
    lm = np.linspace(0.4, 1.6, 401)
    fl = curves.active_force_length(lm, p.kshape_active)
    for i, a in enumerate(acts):
        ax.plot(lm, a * fl, color=colors[i % len(colors)], lw=2, label=f"a = {a:g}")
    ax.set(xlabel="fiber length / optimal fiber length", ylabel="active force / max isometric force",
           title="(a) Active force-length", xlim=(lm[0], lm[-1]), ylim=(0, 1.1))
    ax.legend(loc="upper right", fontsize=9)

    # (b) passive force-length (with the total at full activation for reference)
    ax = axs[0, 1]
    lm = np.linspace(0.4, 1.8, 401)
    fpe = curves.passive_force_length(lm, p.fmax_muscle_strain, p.kshape_passive)
    ax.plot(lm, fpe, color="#c0392b", lw=2, label="passive")
    ax.plot(lm, fpe + curves.active_force_length(lm, p.kshape_active), color="0.45", lw=1.2, ls="--",
            label="passive + active (a = 1)")
    ax.axvline(1 + p.fmax_muscle_strain, color="0.7", lw=0.8, ls=":")
    ax.annotate(f"1 + $\\varepsilon_0^M$ = {1 + p.fmax_muscle_strain:g}", (1 + p.fmax_muscle_strain, 1.9),
                xytext=(-4, 0), textcoords="offset points", fontsize=8, color="0.4", ha="right", va="top")
    ax.set(xlabel="fiber length / optimal fiber length", ylabel="fiber force / max isometric force",
           title="(b) Passive force-length", xlim=(lm[0], lm[-1]), ylim=(0, 2.0))
    ax.legend(loc="upper left", fontsize=9)

    # (c) force-velocity
    ax = axs[1, 0]
    v = np.linspace(-1.0, 1.0, 801)
    fv = curves.force_velocity(v, p.af, p.flen)
    for i, a in enumerate(acts):
        ax.plot(v, a * fv, color=colors[i % len(colors)], lw=2, label=f"a = {a:g}")
    ax.axvline(0, color="0.7", lw=0.8)
    ax.axhline(p.flen, color="0.7", lw=0.8, ls=":")
    ax.annotate(f"$F_{{len}}^M$ = {p.flen:g}", (0.98, p.flen), xytext=(0, 3), textcoords="offset points",
                fontsize=8, color="0.4", ha="right")
    ax.set(xlabel="fiber velocity / Vmax  (< 0 shortening, > 0 lengthening)",
           ylabel="fiber force / max isometric force", title="(c) Force-velocity (at optimal length)",
           xlim=(-1, 1), ylim=(0, max(2.0, 1.1 * p.flen)))
    ax.legend(loc="upper left", fontsize=9, framealpha=0.95)

    # (d) tendon force-strain
    ax = axs[1, 1]
    e0 = p.fmax_tendon_strain
    eps = np.linspace(-0.1 * e0, 1.25 * e0, 401)
    ft = curves.tendon_force_length(eps, e0)
    ax.plot(eps * 100, ft, color="#27ae60", lw=2, label="tendon")
    ax.plot([e0 * 100], [curves.tendon_force_length(e0, e0)], "o", color="#27ae60", ms=5,
            label=f"$\\varepsilon_0^T$ = {e0:g} (F = F0)")
    ax.set(xlabel="tendon strain (%)", ylabel="tendon force / max isometric force",
           title="(d) Tendon force-strain", xlim=(eps[0] * 100, eps[-1] * 100), ylim=(0, None))
    ax.legend(loc="upper left", fontsize=9)

    for ax in axs.flat:
        ax.grid(True, color="0.9", lw=0.6)
    seed = all(float(getattr(p, k)) == DEFAULTS[k] for k in CURVE_FIELDS)
    consts = ", ".join(f"{k}={float(getattr(p, k)):g}" for k in CURVE_FIELDS)
    fig.suptitle(title or ("Thelen 2003 normalized curves" + (" (the seed's constants)" if seed else "")), fontsize=13)
    fig.supxlabel(consts, fontsize=8, color="0.35")
    _save(fig, path, format)
    return fig


def plot_simulation(
    result: Any,
    names: Sequence[str] | None = None,
    path: str | os.PathLike | None = None,
    *,
    title: str | None = None,
    format: str | None = None,
):
    """Excitation and activation, fiber length, tendon force over time: one column, three rows.

    One line (one colour) per muscle; in the top panel the excitation is
    dashed and the activation solid, in the same colour. ``result`` is a
    :class:`thelen.SimulationResult` of one muscle or a set; ``names``
    labels the muscles (default: ``result.names``, else "muscle 0"...). Up to
    ~10 muscles stay readable (colours from tab10; more muscles reuse them
    with other line styles). Returns the Figure; saves it to ``path`` when given.
    """
    t = np.asarray(result.t)
    act = np.atleast_2d(result.activation)
    n = act.shape[0]
    if names is None:
        names = result.names if getattr(result, "names", None) is not None else [f"muscle {i}" for i in range(n)]
    names = list(names)
    if len(names) != n:
        raise ValueError(f"plot_simulation: {len(names)} names for {n} muscles")
    exc = np.atleast_2d(result.excitation)
    lm = np.atleast_2d(result.fiber_length)
    ft = np.atleast_2d(result.tendon_force)

    fig = _figure((9, 8.5 if n <= 6 else 9.5))
    axs = fig.subplots(3, 1, sharex=True)
    _pyplot()
    from matplotlib import colormaps
    from matplotlib.lines import Line2D

    cmap = colormaps["tab10"]
    styles = ["-", "-.", ":"]
    mm = 1000.0
    for i, name in enumerate(names):
        c = cmap(i % 10)
        ls = styles[(i // 10) % len(styles)]
        axs[0].plot(t, exc[i], color=c, lw=1.0 if n <= 3 else 0.8, ls="--", alpha=0.8 if n <= 3 else 0.55)
        axs[0].plot(t, act[i], color=c, lw=1.8, ls=ls, label=name)
        axs[1].plot(t, lm[i] * mm, color=c, lw=1.8, ls=ls, label=name)
        axs[2].plot(t, ft[i], color=c, lw=1.8, ls=ls, label=name)
    axs[0].set(ylabel="excitation, activation (0-1)", ylim=(-0.02, 1.05), title="Excitation (dashed) and activation (solid)")
    axs[1].set(ylabel="fiber length (mm)", title="Fiber length")
    axs[2].set(ylabel="tendon force (N)", xlabel="time (s)", title="Tendon force", ylim=(0, None))
    axs[2].set_xlim(t[0], t[-1])
    for ax in axs:
        ax.grid(True, color="0.9", lw=0.6)
    # one legend for all panels, outside the axes when there are many muscles
    handles = [Line2D([], [], color=cmap(i % 10), lw=1.8, ls=styles[(i // 10) % len(styles)]) for i in range(n)]
    handles += [Line2D([], [], color="0.3", lw=1.0, ls="--"), Line2D([], [], color="0.3", lw=1.8)]
    labels = names + ["excitation", "activation"]
    if n <= 3:
        axs[0].legend(handles, labels, loc="upper right", fontsize=9, ncols=1)
    else:
        fig.legend(handles, labels, loc="outside right center", fontsize=9, ncols=1 if n <= 14 else 2)
    fig.suptitle(title or f"Simulation of {n} muscle{'s' if n != 1 else ''}", fontsize=13)
    _save(fig, path, format)
    return fig
