"""A grid of small panels drawn with few artists (the grids of :mod:`thelen.plot`).

matplotlib's cost grows with its Axes: each one builds its ticks, tick
labels, spines and title, and lays them out, so a grid of 92 muscles x 3
panels (276 Axes) took 15 s to draw. Here the panels are not Axes: every
trace of one style, in every panel, is one ``LineCollection`` in figure
coordinates (each panel's data mapped into its box), the frames, the grid
lines and the tick marks are one collection each, and only the texts (tick
labels, titles, axis labels) are single artists. No layout engine runs: the
boxes come from a ``GridSpec`` (cells) and a sub-``GridSpec`` per cell
(stacked panels), as the Axes were placed before.

What a panel shows is what an Axes would: the limits are the data's with 5 %
margins (matplotlib's autoscaling) unless fixed, the ticks are
``MaxNLocator`` 's (3 on y, 4 on the shared time axis), labelled by a
``ScalarFormatter`` (with its offset text, ``+3``, ``1e3``... where it would
use one), and each trace is clipped to its panel.

:class:`GridPanel` records, per panel, the muscle, the quantity, the box, the
limits and the traces in data units: ``fig.thelen_panels`` (what the tests
check and what a user may draw on).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

__all__ = ["GridPanel", "draw_grid"]

TICK_FONT = 6  # points
TICK_LENGTH = 2.0
TICK_PAD = 1.0
FRAME_LW = 0.8
GRID_COLOR = "0.9"
GRID_LW = 0.5


@dataclass
class GridPanel:
    """One panel of a grid: ``muscle``, ``quantity``, ``box`` (x0, y0, x1, y1 in figure
    fractions), ``xlim``, ``ylim`` and ``traces``: (style, x, y) in data units, drawn
    in that order. ``title`` (the cell's top panel only), ``ylabel`` (left column only),
    ``note`` (a text in the top left corner) and ``xlabels`` (time tick labels)."""

    muscle: str
    quantity: str
    traces: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    ylim: tuple[float, float] | None = None
    title: str = ""
    ylabel: str = ""
    note: str = ""
    xlabels: bool = False
    box: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)
    xlim: tuple[float, float] = (0.0, 1.0)


def _limits(panel: GridPanel) -> tuple[float, float]:
    """The y limits an autoscaled Axes would take: the data's, 5 % margins, then widened by 5 % of
    the value where the data are constant (matplotlib's ``nonsingular``)."""
    if panel.ylim is not None:
        return panel.ylim
    lo, hi = np.inf, -np.inf
    x0, x1 = panel.xlim
    for _, x, y in panel.traces:
        inside = (x >= x0) & (x <= x1) & np.isfinite(y)
        if inside.any():
            lo, hi = min(lo, float(y[inside].min())), max(hi, float(y[inside].max()))
    if not np.isfinite(lo):
        lo, hi = 0.0, 1.0
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if hi - lo <= max(abs(lo), abs(hi)) * 1e-15:
        lo, hi = (-0.05, 0.05) if lo == hi == 0 else (lo - 0.05 * abs(lo), hi + 0.05 * abs(hi))
    return lo, hi


def _ticks(locator: Any, formatter: Any, lo: float, hi: float) -> tuple[list[float], list[str], str]:
    """(tick positions inside [lo, hi], their labels, the offset text), as an Axis makes them."""
    locs = locator.tick_values(lo, hi)
    formatter.axis.set_view_interval(lo, hi)
    formatter.axis.set_data_interval(lo, hi)
    labels = formatter.format_ticks(locs)
    tol = 1e-10 * (hi - lo)
    keep = [(float(v), s) for v, s in zip(locs, labels) if lo - tol <= v <= hi + tol]
    return [v for v, _ in keep], [s for _, s in keep], formatter.get_offset()


def _clipped(x: np.ndarray, y: np.ndarray, x0: float, x1: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of a trace inside [x0, x1], ended at the span's edges by linear interpolation."""
    inside = (x >= x0) & (x <= x1)
    if inside.all():
        return x, y
    xs, ys = x[inside], y[inside]
    if x.size and x[0] < x0 < x[-1] and (xs.size == 0 or xs[0] > x0):
        xs, ys = np.r_[x0, xs], np.r_[np.interp(x0, x, y), ys]
    if x.size and x[0] < x1 < x[-1] and (xs.size == 0 or xs[-1] < x1):
        xs, ys = np.r_[xs, x1], np.r_[ys, np.interp(x1, x, y)]
    return xs, ys


def draw_grid(fig: Any, cells: Sequence[Sequence[GridPanel]], nrows: int, ncols: int, span: tuple[float, float],
              styles: dict[str, dict[str, Any]]) -> list[GridPanel]:
    """Draw ``cells`` (per muscle, its panels top to bottom) in a ``nrows`` x ``ncols`` grid
    inside the figure's subplot parameters, every trace styled by ``styles[style]``
    (``color``, ``lw``, ``ls``, ``alpha``); returns the panels, their boxes and limits set."""
    from matplotlib.collections import LineCollection
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    sp = fig.subplotpars
    outer = fig.add_gridspec(nrows, ncols, left=sp.left, right=sp.right, top=sp.top, bottom=sp.bottom,
                             wspace=sp.wspace, hspace=sp.hspace)
    width, height = fig.get_figwidth(), fig.get_figheight()
    px, py = 1 / 72 / width, 1 / 72 / height  # one point in figure fractions
    xloc, yloc = MaxNLocator(4), MaxNLocator(3)
    xfmt, yfmt = ScalarFormatter(), ScalarFormatter()
    xfmt.create_dummy_axis()
    yfmt.create_dummy_axis()
    t0, t1 = span
    xt, xlab, xoff = _ticks(xloc, xfmt, t0, t1)

    segments: dict[str, list[np.ndarray]] = {k: [] for k in styles}
    frames: list[np.ndarray] = []
    grid: list[np.ndarray] = []
    marks: list[np.ndarray] = []
    texts: list[tuple[float, float, str, dict[str, Any]]] = []
    panels: list[GridPanel] = []
    k = max((len(cell) for cell in cells), default=1)  # panels per cell: a shorter cell leaves its bottom empty
    for i, cell in enumerate(cells):
        r, c = divmod(i, ncols)
        inner = outer[r, c].subgridspec(k, 1, hspace=0.05)
        for j, p in enumerate(cell):
            b = inner[j].get_position(fig)
            x0, y0, x1, y1 = float(b.x0), float(b.y0), float(b.x1), float(b.y1)
            p.box, p.xlim = (x0, y0, x1, y1), (t0, t1)
            lo, hi = _limits(p)
            p.ylim = (lo, hi)
            sx, sy = (x1 - x0) / (t1 - t0), (y1 - y0) / (hi - lo)
            for style, x, y in p.traces:
                xs, ys = _clipped(np.asarray(x, float), np.asarray(y, float), t0, t1)
                ys = np.clip(ys, lo - 0.02 * (hi - lo), hi + 0.02 * (hi - lo))  # a trace beyond a fixed limit
                segments[style].append(np.column_stack([x0 + (xs - t0) * sx, y0 + (ys - lo) * sy]))
            frames.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]))
            yt, ylab, yoff = _ticks(yloc, yfmt, lo, hi)
            for v, s in zip(yt, ylab):
                yy = y0 + (v - lo) * sy
                grid.append(np.array([[x0, yy], [x1, yy]]))
                marks.append(np.array([[x0 - TICK_LENGTH * px, yy], [x0, yy]]))
                texts.append((x0 - (TICK_LENGTH + TICK_PAD) * px, yy, s, dict(ha="right", va="center_baseline")))
            if yoff:
                texts.append((x0, y1 + 1 * py, yoff, dict(ha="left", va="bottom")))
            for v, s in zip(xt, xlab):
                xx = x0 + (v - t0) * sx
                grid.append(np.array([[xx, y0], [xx, y1]]))
                marks.append(np.array([[xx, y0], [xx, y0 - TICK_LENGTH * py]]))
                if p.xlabels:
                    texts.append((xx, y0 - (TICK_LENGTH + TICK_PAD) * py, s, dict(ha="center", va="top")))
            if p.xlabels and xoff:
                texts.append((x1, y0 - (TICK_LENGTH + TICK_PAD + 7) * py, xoff, dict(ha="right", va="top")))
            if p.title:
                fig.text((x0 + x1) / 2, y1 + 2 * py, p.title, fontsize=8, ha="center", va="bottom")
            if p.ylabel:
                widest = max((len(s) for s in ylab), default=1)
                fig.text(x0 - (TICK_LENGTH + TICK_PAD + 3.4 * widest + 2.5) * px, (y0 + y1) / 2, p.ylabel,
                         fontsize=TICK_FONT, rotation=90, ha="right", va="center")
            if p.note:
                fig.text(x0 + 0.02 * (x1 - x0), y1 - 0.04 * (y1 - y0), p.note, fontsize=6, va="top", ha="left",
                         color="0.2", bbox=dict(boxstyle="square,pad=0.15", fc="white", ec="none", alpha=0.75))
            panels.append(p)
    tf = fig.transFigure
    fig.add_artist(LineCollection(grid, colors=GRID_COLOR, linewidths=GRID_LW, transform=tf, zorder=1))
    for style, segs in segments.items():
        if segs:
            st = styles[style]
            fig.add_artist(LineCollection(segs, colors=st["color"], linewidths=st["lw"], linestyles=st.get("ls", "-"),
                                          alpha=st.get("alpha"), transform=tf, zorder=2, label=style))
    fig.add_artist(LineCollection(frames, colors="k", linewidths=FRAME_LW, transform=tf, zorder=3))
    fig.add_artist(LineCollection(marks, colors="k", linewidths=FRAME_LW, transform=tf, zorder=3))
    for tx, ty, s, kw in texts:
        fig.text(tx, ty, s, fontsize=TICK_FONT, **kw)
    fig.thelen_panels = panels
    return panels
