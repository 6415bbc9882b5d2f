"""The code paths before issue 19, kept here as the baselines of bench_user.py (copies of the
old thelen code, unchanged but for names): the row-by-row text writer, the grid of Axes and the
constrained-layout stacked plot, the column-by-column DataFrame, and NumPy's signal checks."""

# ruff: noqa
from __future__ import annotations

import math
from typing import Any

import numpy as np

from thelen._numeric import real_array
from thelen.errors import InputError
from thelen.plot import _SIM_PANELS, _figure, _grid_figure, _grid_shape, _grid_titles, _pyplot, _reference_lines

KNOT_TOLERANCE = 1e-9


# -- the writer: "%.17g" per value, row by row (thelen/io/sto.py's _atomic_write loop) -----------------------
def _format_row(row: np.ndarray) -> str:
    return "\t".join(["%.17g" % v for v in row.tolist()])


def write_text(path, header: list[str], rows: np.ndarray, sep: str = "\t") -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(header) + "\n")
        block = max(1, 100_000 // max(1, rows.shape[1]))
        for start in range(0, len(rows), block):
            lines = "".join(_format_row(row) + "\n" for row in rows[start : start + block])
            f.write(lines if sep == "\t" else lines.replace("\t", sep))


# -- to_pandas: a dict of columns -------------------------------------------------------------------------
def result_frame(result):
    import pandas as pd

    from thelen.io.results import result_columns

    return pd.DataFrame(result_columns(result), index=pd.Index(np.asarray(result.t), name="time"))


# -- the figures: an Axes per panel; constrained layout for the stacked plot ---------------------------------
def _cells(fig, n: int, k: int, span: tuple[float, float]) -> list[list[Any]]:
    """n cells of k stacked axes each (sharing the time axis within a cell; all with the time
    span ``span``), in a grid of about square shape."""
    from matplotlib.ticker import MaxNLocator

    nrows, ncols = _grid_shape(n)
    sp = fig.subplotpars
    outer = fig.add_gridspec(nrows, ncols, left=sp.left, right=sp.right, top=sp.top, bottom=sp.bottom,
                             wspace=sp.wspace, hspace=sp.hspace)
    cells: list[list[Any]] = []
    for i in range(n):
        r, c = divmod(i, ncols)
        inner = outer[r, c].subgridspec(k, 1, hspace=0.05)
        axes: list[Any] = []
        for j in range(k):
            ax = fig.add_subplot(inner[j], sharex=axes[0] if axes else None)  # shared within the cell only:
            if not axes:                                                      # a group of hundreds is slow
                ax.set_xlim(*span)
                ax.set_autoscalex_on(False)
            ax.tick_params(labelsize=6, length=2, pad=1)
            ax.yaxis.set_major_locator(MaxNLocator(3))  # few ticks: readable, and fast with hundreds of axes
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.grid(True, color="0.9", lw=0.5)
            if j < k - 1:
                ax.tick_params(labelbottom=False)
            axes.append(ax)
        cells.append(axes)
    return cells


def simulation_grid(t, data, names, refs, title):
    n = len(names)
    fig, nrows, ncols = _grid_figure(n, 2.1, 2.3)
    _pyplot()
    from matplotlib.lines import Line2D

    colors = {"activation": "C0", "fiber_length": "C1", "tendon_force": "C2"}
    for i, (name, axes) in enumerate(zip(names, _cells(fig, n, 3, (t[0], t[-1])))):
        axes[0].plot(t, data["excitation"][i], color="0.55", lw=0.8, ls="--")
        for ax, (q, _label, scale) in zip(axes, _SIM_PANELS):
            ax.plot(t, data[q][i] * scale, color=colors[q], lw=1.2)
            for rt, rv in _reference_lines(refs, name, q):
                ax.plot(rt, rv * scale, color="k", lw=0.9, ls="--", alpha=0.85)
        axes[0].set_ylim(-0.02, 1.05)
        axes[0].set_title(name, fontsize=8, pad=2)
        if i % ncols == 0:
            for ax, (_, label, _) in zip(axes, _SIM_PANELS):
                ax.set_ylabel(label.replace(" (", "\n("), fontsize=6)
    handles = [Line2D([], [], color="0.55", lw=0.8, ls="--"), Line2D([], [], color="C0", lw=1.2),
               Line2D([], [], color="C1", lw=1.2), Line2D([], [], color="C2", lw=1.2)]
    labels = ["excitation", "activation", "fiber length (mm)", "tendon force (N)"]
    if refs:
        handles.append(Line2D([], [], color="k", lw=0.9, ls="--"))
        labels.append("reference")
    _grid_titles(fig, title or f"Simulation of {n} muscles", handles, labels)
    return fig


def simulation_stacked_body(t, data, names, refs):
    n = len(names)
    exc, act, lm, ft = data["excitation"], data["activation"], data["fiber_length"], data["tendon_force"]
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
    for i, name in enumerate(names):  # after the results: the results' lines keep their indices
        for ax, (q, _, scale) in zip(axs, _SIM_PANELS):
            for rt, rv in _reference_lines(refs, name, q):
                ax.plot(rt, rv * scale, color=cmap(i % 10), lw=1.3, ls=":", alpha=0.9)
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
    if refs:
        handles.append(Line2D([], [], color="0.3", lw=1.3, ls=":"))
        labels.append("reference (dotted)")
    if n <= 3:
        axs[0].legend(handles, labels, loc="upper right", fontsize=9, ncols=1)
    else:
        fig.legend(handles, labels, loc="outside right center", fontsize=9, ncols=1 if n <= 14 else 2)
    return fig



def simulation_stacked(t, data, names, refs, title):
    fig = simulation_stacked_body(t, data, names, refs)
    fig.suptitle(title, fontsize=13)
    return fig


def plot_data(result):
    return {"excitation": np.atleast_2d(result.excitation), "activation": np.atleast_2d(result.activation),
            "fiber_length": np.atleast_2d(result.fiber_length), "tendon_force": np.atleast_2d(result.tendon_force)}


# -- the signal checks, in NumPy (thelen/signal.py, thelen/simulation.py) -----------------------------------------
def _times(times: Any, name: str) -> np.ndarray:
    t = real_array(f"{name}: times", times, "a 1-D array of real, strictly increasing times (s)")
    if t.ndim != 1:
        raise ValueError(f"{name}: times must be 1-D, got shape {t.shape}")
    if t.size < 2:
        raise ValueError(f"{name}: needs at least 2 samples, got {t.size}")
    bad = ~np.isfinite(t)
    if bad.any():
        raise ValueError(f"{name}: times must be finite, got {float(t[bad][0])!r} at index {int(np.argmax(bad))}")
    with np.errstate(over="ignore"):
        d = np.diff(t)
        span = t[-1] - t[0]
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise ValueError(
            f"{name}: times must be strictly increasing, but times[{i + 1}]={float(t[i + 1])!r} <= times[{i}]={float(t[i])!r}"
        )
    if not np.isfinite(span) or not np.isfinite(d).all():
        raise ValueError(
            f"{name}: the span times[-1] - times[0] = {float(t[-1])!r} - {float(t[0])!r} overflows; expected times "
            "whose differences are finite"
        )
    return t


def _values(values: Any, k: int | None, name: str) -> np.ndarray:
    expected = "real, finite values: shape (K,) or (N, K) for K times" if k is not None else "a real, finite value, or (N,) per muscle"
    v = real_array(f"{name}: values", values, expected)
    if k is not None:
        if v.ndim not in (1, 2) or v.shape[-1] != k:
            raise ValueError(f"{name}: values must have shape (K,) or (N, K) with K={k} times, got {v.shape}")
    bad = ~np.isfinite(v)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}: values must be finite, got {float(v[idx])!r} at index {idx}")
    return v


def _check_pieces(name: str, t: np.ndarray, y: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """Refuse coefficients that are not finite, or pieces that miss the knot at their right end.

    Each piece is evaluated as the core evaluates it (Horner's rule in s = t - t_i); at
    s = t_i+1 - t_i it must give values[i+1] to KNOT_TOLERANCE of the largest |value|. It
    does not when knots are too close together for their values (a linear slope that
    overflows, ``[0, 5e-324]``) or, for a cubic, too unevenly spaced (``[0, 1e-15, 1e-5, ...]``:
    the second derivatives, about 1e20 there, cancel to far worse than double precision).
    """
    if not np.isfinite(coef).all():
        r, i = (int(x) for x in np.argwhere(~np.isfinite(coef).all(axis=2))[0])
        raise ValueError(
            f"{name}: the polynomial on [times[{i}], times[{i + 1}]] = [{float(t[i])!r}, {float(t[i + 1])!r}] overflows "
            f"(spacing {float(t[i + 1] - t[i]):.3g} s, largest |value| {float(np.abs(y[r]).max()):.3g}"
            + (f", muscle {r}" if y.shape[0] > 1 else "")
            + "); expected values and knot spacings whose slopes are finite: merge or drop close knots, rescale huge values"
        )
    h = t[1:] - t[:-1]
    with np.errstate(all="ignore"):
        end = coef[..., 0] + h * (coef[..., 1] + h * (coef[..., 2] + h * coef[..., 3]))
    scale = np.maximum(np.abs(y).max(axis=1, keepdims=True), np.finfo(np.float64).tiny)
    err = np.abs(end - y[:, 1:])
    bad = ~(err <= KNOT_TOLERANCE * scale)
    if bad.any():
        r, i = (int(x) for x in np.argwhere(bad)[0])
        hmin = float(h.min())
        raise ValueError(
            f"{name}: knots too close together for double precision: the piece on [times[{i}], times[{i + 1}]] = "
            f"[{float(t[i])!r}, {float(t[i + 1])!r}] gives {float(end[r, i]):.17g} at its end instead of values[{i + 1}] = "
            f"{float(y[r, i + 1]):.17g} (error {float(err[r, i]):.3g}, more than {KNOT_TOLERANCE:g} of the largest "
            f"|value| {float(scale[r, 0]):.3g}" + (f", muscle {r}" if y.shape[0] > 1 else "") + "); "
            f"the smallest spacing is {hmin:.3g} s of a span of {float(t[-1] - t[0]):.3g} s: merge or drop the close knots"
        )
    return coef


def _check_between_knots(sig: Signal, name: str, lo: float, hi: float | None) -> None:
    """A cubic spline can overshoot between its knots: refuse one that leaves
    [lo, hi] anywhere in its span (each piece's extrema are where its
    derivative c1 + 2 c2 s + 3 c3 s^2 vanishes), naming the time and value."""
    if sig.times is None or not (math.isfinite(lo) or (hi is not None and math.isfinite(hi))):
        return  # (a constant has no knots: only a cubic is checked here)
    c = sig.coef  # (rows, pieces, 4)
    h = np.diff(sig.times)  # (pieces,)
    c1, c2, c3 = c[..., 1], c[..., 2], c[..., 3]
    disc = (2 * c2) ** 2 - 12 * c3 * c1
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        roots = np.stack([(-2 * c2 + sq) / (6 * c3), (-2 * c2 - sq) / (6 * c3), np.where(c2 != 0, -c1 / (2 * c2), np.nan)])
    quadratic = c3 == 0
    roots[0] = np.where(quadratic, roots[2], roots[0])
    roots[1] = np.where(quadratic, np.nan, roots[1])
    roots = roots[:2]
    inside = (roots > 0) & (roots < h)
    r = np.where(inside, roots, 0.0)
    val = c[..., 0] + r * (c1 + r * (c2 + r * c3))
    low = inside & (val < lo)
    high = inside & (val > hi) if hi is not None else np.zeros_like(inside)
    bad = low | high
    if bad.any():
        k, row, piece = (int(i) for i in np.argwhere(bad)[0])
        t_bad = float(sig.times[piece] + r[k, row, piece])
        rng = f"in [{lo}, {hi}]" if hi is not None else f"> {lo}"
        who = f" (muscle {row})" if c.shape[0] > 1 else ""
        raise InputError(
            f"{name}{who}: the cubic spline through the values overshoots between its knots: "
            f"{float(val[k, row, piece])!r} at t = {t_bad!r} s (values must be {rng}); "
            "use Signal.linear or Signal.steps, or add knots",
            field=name, index=(row,) if c.shape[0] > 1 else None, value=float(val[k, row, piece]), t=t_bad, expected=rng,
        )




def cubic(times, values):
    """Signal.cubic with the old checks (the same core spline)."""
    from thelen.signal import Signal, _natural_cubic

    t = _times(times, "Signal.cubic")
    v = _values(values, t.size, "Signal.cubic")
    y = np.atleast_2d(v)
    with np.errstate(all="ignore"):
        coef = _natural_cubic(t, y)
    return Signal("cubic", t, v, _check_pieces("Signal.cubic", t, y, coef))


def first_use_checks(sig, name: str, lo: float, hi: float | None) -> None:
    """What simulate checked on a signal's first use (its values' range, a cubic's overshoot), in NumPy."""
    v = np.asarray(sig.values)
    out_of_range = bool((v < lo).any() or (hi is not None and (v > hi).any()))
    if out_of_range:
        raise ValueError(name)
    if sig.kind == "cubic":
        _check_between_knots(sig, name, lo, hi)
