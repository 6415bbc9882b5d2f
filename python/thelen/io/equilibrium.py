"""Equilibrium fiber lengths of a model's muscles: :func:`equilibrium_table` -> :class:`EquilibriumTable`.

What ``thelen equilibrium`` prints, for Python: the fiber length at which
each muscle of an ``.osim`` model is in equilibrium at one activation, for
one muscle-tendon length (a value, m) or for a table of them (a column per
muscle, as OpenSim's MuscleAnalysis writes ``*_Length.sto``; matched by
name as :func:`thelen.io.load_trial` matches). Each muscle uses its own
formulation (docs/model.md for opensim2, docs/opensim3.md for opensim3 and
opensim3.0, docs/opensim4.md for opensim4); the muscles of each formulation
are computed as one batch.

``method="exact"`` is the isometric fiber length
(:func:`thelen.equilibrium_fiber_length`); ``method="opensim"`` (opensim3,
opensim3.0 and opensim4 muscles) is OpenSim's ``computeInitialFiberEquilibrium``
(4.6's, which shares ``mtu_speed`` between fiber and tendon, or 3.x's:
docs/opensim3.md §4). Where OpenSim would end at the minimum fiber length
(or, 3.x, at the optimal one) with a warning, the result says so in ``notes``
(sentences; no Python warning is raised); where OpenSim throws, this raises
:class:`~thelen.errors.EquilibriumError` naming the muscle, and the table
and time where there is one.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import EquilibriumError, InputError
from .align import ARGUMENTS as _ALIGN_ARGUMENTS, mtu_length_table, mtu_speed_rows, name_index

__all__ = ["EquilibriumTable", "equilibrium_table", "ARGUMENTS"]

#: How the arguments are named in messages (the command line passes its option names instead).
ARGUMENTS = {**_ALIGN_ARGUMENTS, "activation": "activation", "method": "method", "formulation": "formulation"}


def _setting(arg: Mapping[str, str], key: str, value: str) -> str:
    """An argument with its value as the user would write it: ``method='opensim'`` or ``--method opensim``."""
    return f"{arg[key]} {value}" if arg[key].startswith("-") else f"{arg[key]}={value!r}"


class EquilibriumTable:
    """The equilibrium fiber lengths of :func:`equilibrium_table`.

    ``names`` the muscles; ``activation``; ``method`` (``"exact"`` or
    ``"opensim"``); ``time`` the table's times, s (T,), or None for a
    single muscle-tendon length; ``mtu_length`` and ``fiber_length``, m,
    (N,) for a value, (N, T) for a table; ``mtu_speed`` (0.0, a value, or
    (N, T), m/s; used by ``method="opensim"`` only);
    ``optimal_fiber_length`` (N,); ``formulations`` ``{name: formulation}``
    and ``formulation_reasons`` ``{name: why}`` (as
    :attr:`OsimModel.formulation` says); ``notes``: OpenSim's warnings, as
    sentences; ``source`` the length table's path (None for a value or a
    table not from a file); ``model`` the :class:`OsimModel`.
    """

    def __init__(self, model, names, activation, method, time, mtu_length, mtu_speed, fiber_length, notes, source):
        self.model, self.names, self.activation, self.method = model, list(names), float(activation), method
        self.time, self.mtu_length, self.mtu_speed, self.fiber_length = time, mtu_length, mtu_speed, fiber_length
        self.notes, self.source = list(notes), source
        self.optimal_fiber_length = np.array([float(model[n].optimal_fiber_length) for n in self.names])
        self.formulations = {n: model.formulation[n][0] for n in self.names}
        self.formulation_reasons = {n: model.formulation[n][1] for n in self.names}

    @property
    def norm_fiber_length(self) -> np.ndarray:
        """fiber_length / optimal_fiber_length, shaped as fiber_length."""
        l0 = self.optimal_fiber_length
        return self.fiber_length / (l0 if self.time is None else l0[:, None])

    def __repr__(self) -> str:
        rows = "one muscle-tendon length" if self.time is None else f"{self.time.size} rows"
        return f"EquilibriumTable({len(self.names)} muscles, activation {self.activation:g}, {self.method}, {rows})"

    def table(self) -> str:
        """The text ``thelen equilibrium`` prints: a line saying what was computed, then for a value a row
        per muscle (lengths, fiber_length / l0, formulation); for a table each muscle's formulation and
        why, then a row per time with a column per muscle (fiber lengths, m)."""
        from .._text import formulation_lines, table

        how = "isometric fiber length"
        if self.method == "opensim":
            three = set(self.formulations.values()) - {"opensim4"}
            how = ("OpenSim 4.6's initial fiber equilibrium" if not three else
                   "OpenSim 3.x's initial fiber equilibrium" if three == set(self.formulations.values()) else
                   "OpenSim's initial fiber equilibrium (3.x's for opensim3 and opensim3.0, 4.6's for opensim4)")
        if self.time is None:
            value = float(self.mtu_length[0])
            rows = [[n, f"{value:.6g}", _fixed(self.fiber_length[i], 9), _fixed(self.norm_fiber_length[i], 6),
                     self.formulations[n]] for i, n in enumerate(self.names)]
            speed = (f", muscle-tendon speed {self.mtu_speed:g} m/s"
                     if self.method == "opensim" and np.ndim(self.mtu_speed) == 0 else "")
            return "\n".join([f"{how} at activation {self.activation:g}, muscle-tendon length {value:g} m{speed}:",
                              table(["muscle", "mtu_length (m)", "fiber_length (m)", "fiber_length / l0", "formulation"],
                                    rows, "lrrrl")])
        rows = [[_fixed(t, 6)] + [_fixed(x, 9) for x in self.fiber_length[:, j]] for j, t in enumerate(self.time)]
        return "\n".join([f"{how} (m) at activation {self.activation:g}, muscle-tendon lengths from "
                          f"{self.source or 'the table'}:", formulation_lines(self.model, self.names),
                          table(["time (s)"] + self.names, rows, "r" * (len(self.names) + 1))])

    def metadata(self) -> dict[str, str]:
        """The header entries :meth:`write` writes: thelen's version, activation, method, each muscle's formulation."""
        from .. import __version__

        return {"thelen": __version__, "activation": f"{self.activation:.17g}", "method": self.method,
                "formulation": "; ".join(f"{n}: {f}" for n, f in self.formulations.items())}

    def write(self, path: str | Path) -> Path:
        """Write the fiber lengths as a Storage ``.sto``: a column ``/forceset/NAME/fiber_length`` per
        muscle at the table's times, the settings in the header (atomically; never onto the length table)."""
        from .sto import write_sto

        p = Path(path)
        if self.time is None:
            raise ValueError("EquilibriumTable.write needs a table of muscle-tendon lengths (with one length the "
                             "result is one number per muscle, without times)")
        if self.source is not None and p.exists() and p.resolve() == Path(self.source).resolve():
            raise ValueError(f"{p}: is the muscle-tendon length table (the input); write elsewhere")
        cols = {f"/forceset/{n}/fiber_length": self.fiber_length[i] for i, n in enumerate(self.names)}
        write_sto(p, (self.time, cols), metadata=self.metadata())
        return p


def equilibrium_table(
    model: Any,
    activation: float,
    mtu_length: Any,
    *,
    method: str = "exact",
    mtu_speed: Any = None,
    muscles: Sequence[str] | str | None = None,
    formulation: str | None = None,
    argument_names: Mapping[str, str] | None = None,
) -> EquilibriumTable:
    """The equilibrium fiber length of each muscle (see the module docstring).

    ``model``: a ``.osim`` path or an :class:`OsimModel` (``formulation``,
    ``"opensim2"`` or ``"opensim4"``, reads every muscle of a path as one);
    ``activation`` in [0, 1]; ``mtu_length``: a value > 0 m, or a table
    (a ``.sto`` path, a StoTable, a DataFrame or DataArray) with a column
    per muscle; ``mtu_speed`` (``method="opensim"`` only, default 0): a
    value in m/s, or a table with the rows of the length table;
    ``muscles``: default all Thelen muscles of the model, in file order.
    ``argument_names`` renames the arguments in messages.

    Raises FileFormatError / NameMismatchError (a missing or malformed file
    or column, naming it), UnknownMuscleError, InputError (an activation or
    length out of its range, naming the argument), ValueError (a method
    that does not apply), EquilibriumError (no equilibrium: the muscle, and
    the table and time).
    """
    from .trial import _Context, _model

    arg = {**ARGUMENTS, **(argument_names or {})}
    m = _model(model, formulation, arg)
    c = _Context(m, arg)
    c.choose(muscles)
    names = c.names
    a = float(activation) if isinstance(activation, (int, float, np.number)) and not isinstance(activation, bool) else None
    if a is None or not 0 <= a <= 1:
        raise InputError(f"{arg['activation']} must be in [0, 1], got {activation!r}" if a is None or not np.isfinite(a)
                         else f"{arg['activation']} must be in [0, 1], got {a:g}",
                         field="activation", value=a, expected="in [0, 1]")
    if method not in ("exact", "opensim"):
        raise ValueError(f"{arg['method']} must be 'exact' or 'opensim', got {method!r}")
    groups = [(f, np.array(idx)) for f, idx in c.by_form.items()]
    if method == "opensim":
        two = [names[i] for f, idx in groups if f == "opensim2" for i in idx]
        if two:
            raise ValueError(f"{_setting(arg, 'method', 'opensim')} reproduces OpenSim 3.x's and 4.x's Thelen2003Muscle "
                             f"initialisation and needs opensim3, opensim3.0 or opensim4 muscles; these are opensim2: "
                             f"{', '.join(two)} (read them as opensim4 with {_setting(arg, 'formulation', 'opensim4')}, or "
                             f"leave them out with {arg['muscles']})")
    elif mtu_speed is not None:
        raise ValueError(f"{arg['mtu_speed']} is used by {_setting(arg, 'method', 'opensim')} only (the exact isometric "
                         "fiber length does not depend on it)")

    if isinstance(mtu_length, (int, float, np.number)) and not isinstance(mtu_length, bool):
        value = float(mtu_length)
        if not (value > 0 and np.isfinite(value)):
            raise InputError(f"{arg['mtu_length']} must be a finite number > 0 m, got {value:g}", field="mtu_length",
                             value=value, expected="finite and > 0 m")
        table, lengths = None, np.full(len(names), value)
    else:
        table, lengths = mtu_length_table(mtu_length, names, arg["mtu_length"])
    speed = mtu_speed_rows(mtu_speed, names, table, arg)

    fiber = np.empty_like(lengths)
    notes: list[str] = []
    for _, idx in groups:  # one batch per formulation
        params = m.params([names[i] for i in idx])
        if table is not None:  # (N,) params against (N, T) lengths
            params = type(params)(**{k: np.asarray(v)[:, None] for k, v in params.arrays().items()})
        sp = speed if np.ndim(speed) == 0 else speed[idx]
        fiber[idx] = _solve(params, a, lengths[idx], sp, method, names, idx, table, notes)
    return EquilibriumTable(m, names, a, method, None if table is None else table.time, lengths, speed, fiber, notes,
                            None if table is None or table.path is None else Path(table.path))


def _solve(params, activation, mtu, speed, method, all_names, idx, table, notes):
    """equilibrium_fiber_length of the muscles ``idx`` (one formulation's); OpenSim's warnings appended to
    notes as sentences; an EquilibriumError's ``index`` is made (muscle, row) of the whole table."""
    from ..simulation import equilibrium_fiber_length

    names = [all_names[i] for i in idx]
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            out = equilibrium_fiber_length(params, activation, mtu, speed, method=method)
    except EquilibriumError as exc:
        where, index, t = "", exc.index, None
        if isinstance(index, tuple) and index:
            index = (int(idx[index[0]]),) + tuple(index[1:])
        if table is not None:
            where = f"{table.path or table.name or 'the table'}: "
            if isinstance(index, tuple) and len(index) == 2:
                t = float(table.time[index[1]])
                where += f"at t = {t:g} s (row {index[1]}): "
        raise EquilibriumError(f"{where}{name_index(exc, names)}", field=exc.field, index=index, value=exc.value, t=t,
                               expected=exc.expected, reason=exc.reason) from None
    for w in caught:
        msg = " ".join(str(w.message).split()).rstrip(".")
        notes.append(f"{', '.join(names)}: {msg}.")
    return out


def _fixed(x: float, digits: int) -> str:
    """``x`` with ``digits`` decimals where that shows it (1e-3 <= |x| < 1e9, or 0), else in
    scientific notation with as many digits: a tiny or huge length is never 300 zeros or digits."""
    x = float(x)
    return f"{x:.{digits}f}" if x == 0 or not np.isfinite(x) or 1e-3 <= abs(x) < 1e9 else f"{x:.{digits}e}"
