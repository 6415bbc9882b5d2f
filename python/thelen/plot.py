"""Figures of the model's curves and of simulations (matplotlib, the ``plot`` extra).

* :func:`plot_curves`: the four normalized curves (active and passive
  force-length, force-velocity, tendon force-strain) of one muscle of
  any formulation (:class:`~thelen.MuscleParams` for ``"opensim2"``,
  :class:`~thelen.MuscleParams4` for ``"opensim4"``, and OpenSim 3.x's
  :class:`~thelen.MuscleParams3` / :class:`~thelen.MuscleParams30`, whose
  curves are opensim4's: only their activation dynamics differ), or of
  several overlaid (``plot_curves([MuscleParams(), MuscleParams4()])``
  shows how the two families differ).
* :func:`curve_params`: the parameter sets (and a title) to draw for a
  model's muscle, or a formulation's defaults, read as one or both
  formulations (what ``thelen curves`` draws).
* :func:`plot_simulation`: excitation and activation, fiber length and
  tendon force over time (a result of either formulation): for up to
  :data:`STACKED_MAX` muscles one panel per quantity with a line per
  muscle; for more, a grid of small panels, one cell per muscle. Reference
  traces (OpenSim's ``*_states.sto``...) can be overlaid.
* :func:`plot_comparison`: a :class:`thelen.compare.Comparison` as a grid of
  small panels, one cell per muscle, result and reference overlaid.

matplotlib is imported inside the functions (``pip install thelen[plot]``),
so ``import thelen`` never needs it. With ``path`` the figure is drawn with
the non-interactive Agg backend and saved (the format follows the suffix:
``.png``, ``.pdf``, ``.svg``...); either way the Figure is returned.
"""

from __future__ import annotations

import math
import os
from typing import Any, Literal, Sequence

import numpy as np

__all__ = ["plot_curves", "plot_simulation", "plot_comparison", "curve_fields", "curve_params", "CURVE_FIELDS",
           "CURVE_FIELDS_OPENSIM4", "STACKED_MAX"]

#: Curve constants of a MuscleParams (the fields that shape the normalized curves).
CURVE_FIELDS: tuple[str, ...] = ("kshape_active", "fmax_muscle_strain", "kshape_passive", "fmax_tendon_strain", "af", "flen")
#: Curve constants of a MuscleParams4.
CURVE_FIELDS_OPENSIM4: tuple[str, ...] = CURVE_FIELDS + ("fv_linear_extrap_threshold",)

_LABEL = {"opensim2": "opensim2 (OpenSim 2.x)", "opensim3": "opensim3 (OpenSim 3.1-3.3)", "opensim3.0": "opensim3.0 (OpenSim 3.0)",
          "opensim4": "opensim4 (OpenSim 4.x)"}  # in titles
_DEFAULTS_OF = {"opensim2": "OpenSim 2.x's defaults", "opensim3": "OpenSim 3.x's defaults", "opensim3.0": "OpenSim 3.0's defaults",
                "opensim4": "OpenSim 4.6's defaults"}
_COLORS = {  # per overlaid parameter set: a colour family (one shade per activation) and a line style
    0: (["#1f4e9c", "#3d8fd1", "#8cc3ef", "#b5d8f5", "#d9ecfa"], "#c0392b", "#27ae60", "-"),
    1: (["#b34700", "#e67e22", "#f5b041", "#f8c471", "#fad7a0"], "#7d3c98", "#b7950b", "--"),
    2: (["#196f3d", "#27ae60", "#7dcea0", "#a9dfbf", "#d4efdf"], "#34495e", "#7f8c8d", ":"),
}


def curve_fields(params: Any) -> tuple[str, ...]:
    """The fields that shape the normalized curves of ``params``' formulation."""
    from .params import OPENSIM4_FAMILY

    return CURVE_FIELDS_OPENSIM4 if params.formulation in OPENSIM4_FAMILY else CURVE_FIELDS


#: How curve_params names its arguments in messages (the command line passes its option names instead).
CURVE_ARGUMENTS = {"model": "model", "muscle": "muscle", "formulation": "formulation", "compare": "compare"}


def curve_params(model: Any = None, muscle: str | None = None, *, formulation: str | None = None,
                 compare: bool = False, argument_names: dict[str, str] | None = None) -> tuple[list[Any], str | None]:
    """(parameter sets, title) for :func:`plot_curves`: what ``thelen curves`` draws.

    Without ``model``: the defaults of ``formulation`` (opensim2 unless
    given), or with ``compare`` of both formulations (title None). With
    ``model`` (a ``.osim`` path, or an OsimModel, re-read from its file when
    a formulation is asked for): the constants of ``muscle``, or, without
    it, those all the model's muscles share (else a ValueError naming the
    muscles to choose from); read as the file says, as ``formulation``, or
    with ``compare`` once as opensim2 and once as opensim4 (in that order).
    """
    from .io.osim import OsimModel
    from .io.trial import _model
    from .params import params_class

    arg = {**CURVE_ARGUMENTS, **(argument_names or {})}
    if compare and formulation is not None:
        raise ValueError(f"{arg['compare']} draws both formulations; leave out {arg['formulation']}")
    forms = ["opensim2", "opensim4"] if compare else [formulation]
    if model is None:
        if muscle is not None:
            raise ValueError(f"{arg['muscle']} needs a {arg['model']}")
        return [params_class(f or "opensim2")() for f in forms], None
    sets, title = [], ""
    for f in forms:
        src = model.path if isinstance(model, OsimModel) and f is not None else model
        m = _model(src, f, arg)
        if muscle is not None:
            sets.append(m[muscle])
            title = f"Normalized curves of {muscle} ({m.path.name})"
            continue
        kinds = {p.formulation for p in m.muscles.values()}
        consts = {tuple(float(getattr(p, k)) for k in curve_fields(p)) for p in m.muscles.values()}
        if len(kinds) > 1 or len(consts) > 1:
            why = "formulations" if len(kinds) > 1 else "curve constants"
            raise ValueError(f"{m.path}: the muscles have different {why}; choose one with {arg['muscle']} "
                             f"(have: {', '.join(m.names)})")
        sets.append(next(iter(m.muscles.values())))
        title = f"Normalized curves of {m.path.name} (shared by all {len(m.muscles)} muscles)"
    return sets, title + (": opensim2 (solid) vs opensim4 (dashed)" if compare else f", {sets[0].formulation}")


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("thelen.plot needs matplotlib: pip install 'thelen[plot]' (or pip install matplotlib)") from exc
    return matplotlib


def _figure(figsize, layout: Literal["constrained", "compressed", "tight"] | None = "constrained"):
    """A Figure not attached to pyplot (no GUI, no global state): Agg canvas."""
    _pyplot()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike | None, fmt: str | None = None) -> None:
    if path is not None:
        fig.savefig(path, dpi=120, format=fmt)


# -- the curves of each formulation ------------------------------------------------------------
# opensim2: the functions of thelen.curves (the forward force-velocity curve F_V).
# opensim4 (and opensim3, opensim3.0: the same curves): the Rust core's own model, through thelen.evaluate at states chosen so that each
# output is the curve (pennation 0, so that the fiber has no minimum length; the fiber at its
# optimal length for the force-velocity and tendon panels).
def _eval4(p, activation, norm_fiber_length, tendon_strain):
    from .model import evaluate

    q = p.replace(pennation_angle_at_optimal=0.0)
    lm = np.asarray(norm_fiber_length, float) * q.optimal_fiber_length
    return evaluate(q, activation=activation, fiber_length=lm,
                    mtu_length=lm + q.tendon_slack_length * (1.0 + np.asarray(tendon_strain, float)))


def _active(p, lm, a):
    from . import curves

    if p.formulation == "opensim2":
        return a * curves.active_force_length(lm, p.kshape_active)
    return a * _eval4(p, a, lm, 0.0).active_force_length


def _passive(p, lm):
    from . import curves

    if p.formulation == "opensim2":
        return curves.passive_force_length(lm, p.fmax_muscle_strain, p.kshape_passive)
    return _eval4(p, 1.0, lm, 0.0).passive_force_length


def _tendon(p, eps):
    from . import curves

    if p.formulation == "opensim2":
        return curves.tendon_force_length(eps, p.fmax_tendon_strain)
    return _eval4(p, 1.0, 1.0, eps).norm_tendon_force


def _force_velocity(p, a):
    """(fiber velocity / (vmax l0), a * f_V) at activation a: velocities in units of the
    maximum contraction velocity at full activation, so that each formulation's scaling of
    the maximum velocity with activation shows."""
    from . import curves

    if p.formulation == "opensim2":
        from .model import evaluate

        v = np.linspace(-1.0, 1.0, 801)  # in units of Vmax(a) = (vmax0 + a (vmax - vmax0)) l0
        e = evaluate(p, activation=[a, 1.0], fiber_length=p.optimal_fiber_length,
                     mtu_length=p.optimal_fiber_length + p.tendon_slack_length)
        scale = float(e.max_contraction_velocity[0] / e.max_contraction_velocity[1])
        return v * scale, a * curves.force_velocity(v, p.af, p.flen)
    # the fiber at its optimal length (f_AL = 1, f_PE = 0) and the tendon stretched so that
    # f_SE = a f_V: the core's fiber velocity (docs/opensim4.md §6) is then the curve's abscissa
    s = np.linspace(0.0, 1.0, 2001) ** 2
    eps = p.fmax_tendon_strain * (1.0 + 1.25 * p.flen) * s
    e = _eval4(p, a, 1.0, eps)
    keep = e.norm_tendon_force <= 1.25 * p.flen * a
    return e.norm_fiber_velocity[keep], (e.clamped_activation * e.force_velocity)[keep]


def plot_curves(
    params: Any = None,
    path: str | os.PathLike | None = None,
    *,
    activations: Sequence[float] = (1.0, 0.5, 0.25),
    title: str | None = None,
    format: str | None = None,
    labels: Sequence[str] | None = None,
):
    """The 2x2 figure of the normalized curves of one muscle, or of several overlaid.

    Panels: (a) active force-length ``a * f_AL(lM/l0)`` for each of
    ``activations``; (b) passive force-length ``F^PE/F0``; (c) force-velocity
    ``a * f_V`` against the fiber velocity in units of the maximum
    contraction velocity at full activation (``vmax l0``; negative =
    shortening), for each activation, each curve spanning its own maximum
    velocity (opensim2: ``(vmax0 + a (vmax - vmax0)) l0``; opensim4:
    ``(0.25 + 0.75 a) vmax l0``); (d) tendon force ``F^T/F0`` against the
    tendon strain.

    ``params``: a single-muscle :class:`~thelen.MuscleParams`,
    :class:`~thelen.MuscleParams4`, :class:`~thelen.MuscleParams3` or
    :class:`~thelen.MuscleParams30` (default: ``MuscleParams()``), or a
    sequence of up to 3 of them, overlaid (solid, dashed, dotted; each in
    its own colours), labelled by ``labels`` (default: their formulations).
    Only the curve constants matter (:func:`curve_fields`). opensim2's
    curves are those of :mod:`thelen.curves` (the forward force-velocity
    curve), opensim4's are computed by :func:`thelen.evaluate` (the core's
    model, with its extrapolation beyond ``fv_linear_extrap_threshold``).
    Returns the matplotlib Figure; saves it to ``path`` when given
    (``format`` overrides the format the suffix implies).
    """
    from .params import DEFAULTS, DEFAULTS_OPENSIM4, BaseParams, MuscleParams

    if params is None:
        params = MuscleParams()
    sets = [params] if isinstance(params, BaseParams) else list(params) if isinstance(params, (list, tuple)) else [params]
    if not sets or len(sets) > len(_COLORS):
        raise ValueError(f"plot_curves: give 1 to {len(_COLORS)} parameter sets, got {len(sets)}")
    for p in sets:
        if not isinstance(p, BaseParams) or p.shape != ():
            raise ValueError("plot_curves: params must be a single-muscle MuscleParams, MuscleParams4, MuscleParams3 or "
                             "MuscleParams30 (or a list of them)")
    default_labels = labels is None
    if labels is None:
        labels = [p.formulation for p in sets]
    labels = list(labels)
    if len(labels) != len(sets):
        raise ValueError(f"plot_curves: {len(labels)} labels for {len(sets)} parameter sets")
    acts = [float(a) for a in activations]
    if not acts or any(not 0 < a <= 1 for a in acts):
        raise ValueError(f"plot_curves: activations must be in (0, 1], got {activations!r}")
    overlay = len(sets) > 1
    fig = _figure((10, 7.5))
    axs = fig.subplots(2, 2)
    flen_max = max(p.flen for p in sets)

    for k, (p, label) in enumerate(zip(sets, labels)):
        shades, passive_c, tendon_c, ls = _COLORS[k]
        tag = f"{label}, " if overlay else ""
        # (a) active force-length
        lm = np.linspace(0.4, 1.6, 401)
        for i, a in enumerate(acts):
            axs[0, 0].plot(lm, _active(p, lm, a), color=shades[i % len(shades)], lw=2, ls=ls, label=f"{tag}a = {a:g}")
        # (b) passive force-length (with the total at full activation for reference)
        lm = np.linspace(0.4, 1.8, 401)
        fpe = _passive(p, lm)
        axs[0, 1].plot(lm, fpe, color=passive_c, lw=2, ls=ls, label=f"{tag}passive")
        axs[0, 1].plot(lm, fpe + _active(p, lm, 1.0), color="0.45" if not overlay else passive_c, lw=1.2,
                       ls="--" if not overlay else ":", alpha=1.0 if not overlay else 0.7,
                       label=f"{tag}passive + active (a = 1)")
        if not overlay:
            e0m = p.fmax_muscle_strain
            axs[0, 1].axvline(1 + e0m, color="0.7", lw=0.8, ls=":")
            axs[0, 1].annotate(f"1 + $\\varepsilon_0^M$ = {1 + e0m:g}", (1 + e0m, 1.9), xytext=(-4, 0),
                               textcoords="offset points", fontsize=8, color="0.4", ha="right", va="top")
        # (c) force-velocity
        for i, a in enumerate(acts):
            v, f = _force_velocity(p, a)
            axs[1, 0].plot(v, f, color=shades[i % len(shades)], lw=2, ls=ls, label=f"{tag}a = {a:g}")
        same_flen = [labels[j] for j in range(len(sets)) if sets[j].flen == p.flen]
        if same_flen[0] == label:  # one line and note per distinct Flen
            axs[1, 0].axhline(p.flen, color="0.7" if not overlay else shades[0], lw=0.8, ls=":")
            who = (", ".join(same_flen) + " ") if overlay else ""
            axs[1, 0].annotate(f"{who}$F_{{len}}^M$ = {p.flen:g}", (0.98, p.flen),
                               xytext=(0, 3), textcoords="offset points", fontsize=8, color="0.4", ha="right")
        # (d) tendon force-strain
        e0 = p.fmax_tendon_strain
        eps = np.linspace(-0.1 * e0, 1.25 * e0, 401)
        axs[1, 1].plot(eps * 100, _tendon(p, eps), color=tendon_c, lw=2, ls=ls, label=f"{tag}tendon")
        axs[1, 1].plot([e0 * 100], [_tendon(p, np.array([e0]))[0]], "o", color=tendon_c, ms=5,
                       label=f"{tag}$\\varepsilon_0^T$ = {e0:g} (F = F0)")

    ax = axs[0, 0]
    ax.set(xlabel="fiber length / optimal fiber length", ylabel="active force / max isometric force",
           title="(a) Active force-length", xlim=(0.4, 1.6), ylim=(0, 1.1))
    ax.legend(loc="upper right", fontsize=9 if not overlay else 7)
    ax = axs[0, 1]
    ax.set(xlabel="fiber length / optimal fiber length", ylabel="fiber force / max isometric force",
           title="(b) Passive force-length", xlim=(0.4, 1.8), ylim=(0, 2.0))
    ax.legend(loc="upper left", fontsize=9 if not overlay else 7)
    ax = axs[1, 0]
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set(xlabel="fiber velocity / (vmax l0)  (< 0 shortening, > 0 lengthening)",
           ylabel="fiber force / max isometric force", title="(c) Force-velocity (at optimal length)",
           xlim=(-1, 1), ylim=(0, max(2.0, 1.1 * flen_max)))
    ax.legend(loc="upper left", fontsize=9 if not overlay else 7, framealpha=0.95)
    ax = axs[1, 1]
    e0s = [p.fmax_tendon_strain for p in sets]
    ax.set(xlabel="tendon strain (%)", ylabel="tendon force / max isometric force",
           title="(d) Tendon force-strain", xlim=(-10 * max(e0s), 125 * max(e0s)), ylim=(0, None))
    ax.legend(loc="upper left", fontsize=9 if not overlay else 7)

    for ax in axs.flat:
        ax.grid(True, color="0.9", lw=0.6)

    def defaults_of(p):
        d = DEFAULTS if p.formulation == "opensim2" else DEFAULTS_OPENSIM4
        return all(float(getattr(p, k)) == d[k] for k in curve_fields(p))

    shown = [_LABEL[p.formulation] if default_labels else lab for p, lab in zip(sets, labels)]
    if overlay:
        auto = "Thelen 2003 normalized curves: " + " vs ".join(shown)
    else:
        p = sets[0]
        which = _DEFAULTS_OF[p.formulation]
        auto = f"Thelen 2003 normalized curves, {shown[0]}" + (f", {which}" if defaults_of(p) else "")
    fig.suptitle(title or auto, fontsize=13)
    consts = "\n".join(
        (f"{labels[k]}: " if overlay else "") + ", ".join(f"{f}={float(getattr(p, f)):g}" for f in curve_fields(p))
        for k, p in enumerate(sets)
    )
    fig.supxlabel(consts, fontsize=8, color="0.35")
    _save(fig, path, format)
    return fig


#: plot_simulation draws one panel per quantity (a line per muscle) up to this many muscles, a grid
#: of small panels (one cell per muscle) beyond.
STACKED_MAX = 6

#: The quantities of plot_simulation's panels: (quantity, axis label, scale to the shown unit).
_SIM_PANELS = (("activation", "activation", 1.0), ("fiber_length", "fiber length (mm)", 1000.0),
               ("tendon_force", "tendon force (N)", 1.0))


def _references(reference: Any) -> list:
    """The reference traces (thelen.compare.Traces) of one source or a list of sources."""
    from .compare import traces

    if reference is None:
        return []
    sources = list(reference) if isinstance(reference, (list, tuple)) else [reference]
    return [traces(src, "reference") for src in sources]


def _reference_lines(refs: list, muscle: str, quantity: str) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(r.t, r.values[(muscle, quantity)]) for r in refs if (muscle, quantity) in r.values]


def _check_reference_muscles(refs: list, names: Sequence[str], quantities: Sequence[str]) -> None:
    from .errors import FileFormatError

    for r in refs:
        if not any((m, q) in r.values for m in names for q in quantities):
            have = sorted({q for (_, q) in r.values})
            raise FileFormatError(
                f"{r.source}: no reference trace for the muscles plotted ({', '.join(list(names)[:8])}"
                f"{', ...' if len(names) > 8 else ''}) and {', '.join(quantities)}: it has muscles "
                f"{', '.join(r.muscles[:8]) or 'none'}{', ...' if len(r.muscles) > 8 else ''} with {', '.join(have) or 'nothing'}"
            )


def _grid_shape(n: int) -> tuple[int, int]:
    """(rows, columns) of cells for n muscles: about square, a little wider for many."""
    ncols = max(1, math.ceil(math.sqrt(n))) + (1 if n > 12 else 0)
    ncols = min(ncols, n)
    return math.ceil(n / ncols), ncols


def _grid_figure(n: int, cell_width: float, cell_height: float):
    """A figure for n cells (fixed margins in inches, no layout engine: fast with hundreds of
    axes): (figure, rows, columns)."""
    nrows, ncols = _grid_shape(n)
    width, height = 0.7 + cell_width * ncols, 1.25 + cell_height * nrows
    fig = _figure((max(6.0, width), height), layout=None)
    width = max(6.0, width)
    fig.subplots_adjust(left=0.55 / width, right=1 - 0.12 / width, top=1 - 0.8 / height, bottom=0.45 / height,
                        wspace=0.38, hspace=0.3)
    return fig, nrows, ncols


def _grid_titles(fig, title: str, handles: list, labels: list[str]) -> None:
    """The title, and under it the legend in one row, above the grid; 'time (s)' under it."""
    height = fig.get_figheight()
    fig.suptitle(title, fontsize=12, y=1 - 0.1 / height, va="top")
    fig.legend(handles, labels, loc="center", bbox_to_anchor=(0.5, 1 - 0.52 / height), fontsize=8,
               ncols=len(labels), frameon=False)
    fig.supxlabel("time (s)", fontsize=9, y=0.05 / height, va="bottom")


def plot_simulation(
    result: Any,
    names: Sequence[str] | None = None,
    path: str | os.PathLike | None = None,
    *,
    title: str | None = None,
    format: str | None = None,
    reference: Any = None,
    layout: str = "auto",
):
    """Excitation and activation, fiber length, tendon force over time.

    ``result`` is a :class:`thelen.SimulationResult` of one muscle or a set;
    ``names`` labels the muscles (default: ``result.names``, else "muscle 0"...).

    ``layout="stacked"`` (the default up to :data:`STACKED_MAX` muscles): one
    column, three rows, one line (one colour) per muscle; in the top panel
    the excitation is dashed and the activation solid, in the same colour.
    ``layout="grid"`` (the default beyond): one small cell per muscle, in a
    grid of about square shape (54 muscles: 6 rows of 9), each cell three
    stacked panels sharing the time axis: excitation (grey) and activation,
    fiber length (mm), tendon force (N); the y-axes are each muscle's own.

    ``reference``: traces to overlay (black dashed in the grid; dotted, in
    the muscle's colour, when stacked), e.g. OpenSim's ``*_states.sto``
    (activation and fiber length) and CMC's ``*_Actuation_force.sto``
    (tendon force): a ``.sto`` path, a :class:`~thelen.io.StoTable` or a
    :class:`~thelen.SimulationResult`, or a list of them, with columns matched
    by muscle name and quantity in any OpenSim label style (see
    :func:`thelen.compare.traces`); each is drawn on its own times. A
    reference with none of the plotted muscles' quantities is a
    FileFormatError naming what it has.

    Returns the Figure; saves it to ``path`` when given.
    """
    t = np.asarray(result.t)
    act = np.atleast_2d(result.activation)
    n = act.shape[0]
    if names is None:
        names = result.names if getattr(result, "names", None) is not None else [f"muscle {i}" for i in range(n)]
    names = list(names)
    if len(names) != n:
        raise ValueError(f"plot_simulation: {len(names)} names for {n} muscles")
    if layout not in ("auto", "stacked", "grid"):
        raise ValueError(f"plot_simulation: layout must be 'auto', 'stacked' or 'grid', got {layout!r}")
    refs = _references(reference)
    _check_reference_muscles(refs, names, [q for q, _, _ in _SIM_PANELS])
    data = {"excitation": np.atleast_2d(result.excitation), "activation": act,
            "fiber_length": np.atleast_2d(result.fiber_length), "tendon_force": np.atleast_2d(result.tendon_force)}
    if layout == "grid" or (layout == "auto" and n > STACKED_MAX):
        fig = _simulation_grid(t, data, names, refs, title)
    else:
        fig = _simulation_stacked(t, data, names, refs)
        fig.suptitle(title or f"Simulation of {n} muscle{'s' if n != 1 else ''}", fontsize=13,
                     y=1 - 0.08 / fig.get_figheight(), va="top")
    _save(fig, path, format)
    return fig


def _simulation_stacked(t, data, names, refs):
    n = len(names)
    exc, act, lm, ft = data["excitation"], data["activation"], data["fiber_length"], data["tendon_force"]
    # fixed margins in inches instead of a layout engine (constrained layout measured every tick label
    # of the three panels twice per save: most of the time of a small plot); the legend's width is
    # measured once, below, to make room for it on the right
    fig = _figure((9, 8.5 if n <= 6 else 9.5), layout=None)
    width, height = fig.get_figwidth(), fig.get_figheight()
    fig.subplots_adjust(left=0.72 / width, right=1 - 0.1 / width, top=1 - 0.62 / height, bottom=0.5 / height,
                        hspace=0.2)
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
    for i, name in enumerate(names):  # after the results: the results' lines keep their indices
        for ax, (q, _, scale) in zip(axs, _SIM_PANELS):
            for rt, rv in _reference_lines(refs, name, q):
                ax.plot(rt, rv * scale, color=cmap(i % 10), lw=1.3, ls=":", alpha=0.9)
    axs[0].set(ylabel="excitation, activation (0-1)", ylim=(-0.02, 1.05))
    axs[1].set(ylabel="fiber length (mm)")
    axs[2].set(ylabel="tendon force (N)", xlabel="time (s)", ylim=(0, None))
    for ax, text in zip(axs, ("Excitation (dashed) and activation (solid)", "Fiber length", "Tendon force")):
        ax.set_title(text, y=1.0)  # a fixed position: no measuring of the tick labels to place it
    axs[2].set_xlim(t[0], t[-1])
    for ax in axs:
        ax.grid(True, color="0.9", lw=0.6)
    # one legend for all panels, outside the axes when there are many muscles
    handles = [Line2D([], [], color=cmap(i % 10), lw=1.8, ls=styles[(i // 10) % len(styles)]) for i in range(n)]
    handles += [Line2D([], [], color="0.3", lw=1.0, ls="--"), Line2D([], [], color="0.3", lw=1.8)]
    labels = names + ["excitation", "activation"]
    if refs:
        handles.append(Line2D([], [], color="0.3", lw=1.3, ls=":"))
        labels.append("reference (dotted)")
    if n <= 3:
        axs[0].legend(handles, labels, loc="upper right", fontsize=9, ncols=1)
    else:
        leg = fig.legend(handles, labels, loc="center right", bbox_to_anchor=(1 - 0.05 / width, 0.5), fontsize=9,
                         ncols=1 if n <= 14 else 2, frameon=True)
        room = leg.get_window_extent(fig.canvas.get_renderer()).width / fig.dpi  # inches
        fig.subplots_adjust(right=1 - (room + 0.15) / width)
    return fig


#: The styles of the grid's traces (thelen._grid draws each style as one LineCollection, in this order).
_GRID_STYLES = {"excitation": dict(color="0.55", lw=0.8, ls="--"), "activation": dict(color="C0", lw=1.2),
                "fiber_length": dict(color="C1", lw=1.2), "tendon_force": dict(color="C2", lw=1.2),
                "result": dict(color="C0", lw=1.2), "reference": dict(color="k", lw=0.9, ls="--", alpha=0.85)}


def _simulation_grid(t, data, names, refs, title):
    from ._grid import GridPanel, draw_grid

    n = len(names)
    fig, nrows, ncols = _grid_figure(n, 2.1, 2.3)
    _pyplot()
    from matplotlib.lines import Line2D

    cells = []
    for i, name in enumerate(names):
        cell = []
        for j, (q, label, scale) in enumerate(_SIM_PANELS):
            traces = [("excitation", t, data["excitation"][i])] if q == "activation" else []
            traces.append((q, t, data[q][i] * scale))
            traces += [("reference", rt, rv * scale) for rt, rv in _reference_lines(refs, name, q)]
            cell.append(GridPanel(name, q, traces, ylim=(-0.02, 1.05) if q == "activation" else None,
                                  title=name if j == 0 else "", ylabel=label.replace(" (", "\n(") if i % ncols == 0 else "",
                                  xlabels=j == len(_SIM_PANELS) - 1))
        cells.append(cell)
    draw_grid(fig, cells, nrows, ncols, (t[0], t[-1]), _GRID_STYLES)
    handles = [Line2D([], [], color="0.55", lw=0.8, ls="--"), Line2D([], [], color="C0", lw=1.2),
               Line2D([], [], color="C1", lw=1.2), Line2D([], [], color="C2", lw=1.2)]
    labels = ["excitation", "activation", "fiber length (mm)", "tendon force (N)"]
    if refs:
        handles.append(Line2D([], [], color="k", lw=0.9, ls="--"))
        labels.append("reference")
    _grid_titles(fig, title or f"Simulation of {n} muscles", handles, labels)
    return fig


def plot_comparison(
    comparison: Any,
    path: str | os.PathLike | None = None,
    *,
    title: str | None = None,
    format: str | None = None,
):
    """A :class:`thelen.compare.Comparison` as a grid of small panels: one cell per muscle, one
    panel per quantity compared, the result (solid) and the reference (black dashed) at the
    compared times, each panel labelled with its quantity and largest difference. Lengths are
    shown in mm. Returns the Figure; saves it to ``path`` when given."""
    muscles = comparison.muscles
    if not muscles:
        raise ValueError("plot_comparison: the comparison is empty")
    by_muscle = {m: [r for r in comparison.rows if r.muscle == m] for m in muscles}
    k = max(len(v) for v in by_muscle.values())
    fig, nrows, ncols = _grid_figure(len(muscles), 2.2, 0.35 + 0.8 * k)
    _pyplot()
    from matplotlib.lines import Line2D

    from ._grid import GridPanel, draw_grid

    t = comparison.t
    cells = []
    for m in muscles:
        cell = []
        for j, r in enumerate(by_muscle[m]):
            scale, unit = (1000.0, "mm") if r.unit == "m" else (1.0, r.unit)
            key = (r.muscle, r.quantity)
            cell.append(GridPanel(m, r.quantity, [("result", t, comparison.result_values[key] * scale),
                                                  ("reference", t, comparison.reference_values[key] * scale)],
                                  title=m if j == 0 else "", xlabels=j == len(by_muscle[m]) - 1,
                                  note=f"{r.quantity}{f' ({unit})' if unit else ''}, max |diff| {r.max_abs_diff * scale:.2g}"))
        cells.append(cell)
    draw_grid(fig, cells, nrows, ncols, (t[0], t[-1]), _GRID_STYLES)
    _grid_titles(fig, title or f"Comparison of {len(muscles)} muscle{'s' if len(muscles) != 1 else ''} with the reference",
                 [Line2D([], [], color="C0", lw=1.2), Line2D([], [], color="k", lw=0.9, ls="--")], ["result", "reference"])
    _save(fig, path, format)
    return fig
