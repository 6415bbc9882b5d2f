"""Compare a simulation with a reference: per muscle and quantity, the largest and the RMS difference.

:func:`compare` takes two sets of trajectories (a ``.sto`` file, a
:class:`~thelen.io.StoTable` or a :class:`~thelen.SimulationResult`), e.g.
``thelen simulate``'s output and OpenSim's ``*_states.sto`` of the same
trial, pairs their columns by muscle name and quantity whatever OpenSim
label style each side uses, and returns a :class:`Comparison`: for every
muscle and quantity both sides have, the largest absolute difference (and
when it happens), the RMS difference and the reference's largest absolute
value (for scale), in the quantity's SI unit.

Labels (:func:`parse_label`): ``/forceset/NAME/QUANTITY`` (OpenSim 4.x
states, ``thelen simulate``), ``NAME.QUANTITY`` (OpenSim 2.x/3.x states),
``NAME|QUANTITY`` and ``/forceset/NAME|QUANTITY`` (TimeSeriesTable
outputs). A bare ``NAME`` or ``/forceset/NAME`` column (CMC's
``*_Actuation_force.sto``, MuscleAnalysis tables, controls) has no quantity
in its label: it is taken from the file name or table name
(:data:`BARE_QUANTITIES`: ``..._Actuation_force`` -> ``tendon_force``,
``..._Length`` -> ``mtu_length``, ``..._FiberLength`` -> ``fiber_length``...)
or from ``bare_quantity=``; without either, bare columns are not compared.
Columns of other components (``/jointset/...``, coordinates) are ignored.

Times (a decision; stated in :attr:`Comparison.note`): the differences are
taken at the **reference's** times inside the span both sides cover
(``at="result"``: at the result's times instead). A time of the other side
within 1e-8 s (OpenSim writes 8 decimals) is the same time and its sample
is used as it is; at any other time the other side is interpolated
linearly between its two neighbouring rows, and the note says at how many
times that happened. A value that is NaN on either side (a simulation that
failed part-way) is left out of that quantity's maximum and RMS and counted
in ``n_missing``; the table flags it.

Window (``t0=``, ``t1=``; ``thelen compare --t0/--t1``): only the times in
``[t0, t1]`` (within 1e-8 s) are compared, e.g. to leave out a start-up
transient that would otherwise set most maxima; either bound may be left
out. The window is taken inside the span both sides cover, and the note
says it. An inverted window (``t1 < t0``) or one holding none of the times
compared (outside the common span, or between two rows) is an
:class:`~thelen.errors.InputError` naming ``t0``/``t1`` and the spans;
``t0 == t1`` compares the one row at that time, if there is one.

``thelen.compare`` is the function (as ``thelen.simulate``); the other names
of this module are imported from it: ``from thelen.compare import traces``.

Mismatches raise :class:`~thelen.errors.FileFormatError` naming both sides:
no muscle in common (with the muscles of each), a muscle or quantity asked
for that one side lacks, no common quantity, or spans that do not overlap.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from .errors import FileFormatError, InputError

__all__ = ["compare", "Comparison", "ComparisonRow", "Traces", "traces", "parse_label", "unit_of", "BARE_QUANTITIES",
           "TIME_TOL"]

#: Times closer than this (s) are the same time (OpenSim writes 8 decimals by default).
TIME_TOL = 1e-8

#: What a bare muscle column means: a word of the file's stem or of the table's name (split at "_",
#: case and underscores ignored; the last matching word of the stem wins, then the table's name), as
#: OpenSim names its result files (``leg_CMC_Actuation_force.sto``, ``leg_MuscleAnalysis_FiberLength.sto``).
#: CMC's Actuation_force holds each actuator's force: a muscle's is its tendon force.
BARE_QUANTITIES: tuple[tuple[str, str], ...] = (
    ("actuationforce", "tendon_force"),
    ("actuatorforces", "tendon_force"),
    ("length", "mtu_length"),
    ("muscletendonlength", "mtu_length"),
    ("lengtheningspeed", "mtu_speed"),
    ("muscletendonlengtheningspeed", "mtu_speed"),
    ("fiberlength", "fiber_length"),
    ("normalizedfiberlength", "norm_fiber_length"),
    ("tendonlength", "tendon_length"),
    ("fibervelocity", "fiber_velocity"),
    ("pennationangle", "pennation_angle"),
    ("fiberforce", "fiber_force"),
    ("activefiberforce", "active_fiber_force"),
    ("passivefiberforce", "passive_fiber_force"),
    ("tendonforce", "tendon_force"),
    ("controls", "excitation"),
)


def parse_label(label: str) -> tuple[str, str | None] | None:
    """(muscle, quantity) of a column label in any of OpenSim's styles, (muscle, None) for a bare
    name, None for a column that is not a muscle's (``time``, ``/jointset/...``)."""
    label = label.strip()
    if not label or label.lower() == "time":
        return None
    if label.startswith("/"):
        if not label.startswith("/forceset/"):
            return None
        rest = label[len("/forceset/"):]
        if "|" in rest:
            muscle, _, quantity = rest.partition("|")
            return (muscle, quantity) if muscle and quantity and "/" not in muscle else None
        parts = rest.split("/")
        if len(parts) == 1 and parts[0]:
            return parts[0], None
        if len(parts) == 2 and all(parts):
            return parts[0], parts[1]
        return None
    if "|" in label:
        muscle, _, quantity = label.partition("|")
        return (muscle, quantity) if muscle and quantity else None
    if "." in label:
        muscle, _, quantity = label.rpartition(".")
        return (muscle, quantity) if muscle and quantity else None
    return label, None


def unit_of(quantity: str) -> str:
    """The SI unit of one of thelen's quantities ("" for dimensionless ones)."""
    q = quantity
    if q == "activation_rate":
        return "1/s"
    if q in ("at_minimum_length", "fiber_clamped", "cos_pennation"):
        return ""
    if q.startswith("norm_") or q in ("activation", "excitation", "clamped_activation", "tendon_strain") \
            or q.endswith("_multiplier") or q.endswith("_flag") or q in ("force_length", "force_velocity",
                                                                          "active_force_length", "passive_force_length"):
        return ""
    if "angular_velocity" in q:
        return "rad/s"
    if "angle" in q:
        return "rad"
    if "stiffness" in q:
        return "N/m"
    if "energy" in q:
        return "J"
    if "power" in q:
        return "W"
    if "velocity" in q or "speed" in q:
        return "m/s"
    if "length" in q:
        return "m"
    if "force" in q:
        return "N"
    return ""


@dataclass(frozen=True)
class Traces:
    """Trajectories by muscle and quantity: ``t`` (T,), ``values[(muscle, quantity)]`` (T,),
    ``muscles`` in the order of their first column, ``source`` (the file, or a description),
    ``bare`` (bare column names left out: no quantity known for them)."""

    t: np.ndarray
    values: dict[tuple[str, str], np.ndarray]
    muscles: list[str]
    source: str
    bare: tuple[str, ...] = ()

    def quantities(self, muscle: str) -> list[str]:
        """The quantities this side has for ``muscle``."""
        return [q for (m, q) in self.values if m == muscle]


def _bare_quantity(*names: str) -> str | None:
    keys = {k: q for k, q in BARE_QUANTITIES}
    for name in names:
        words = [w.lower() for w in name.split("_")]
        for i in range(len(words) - 1, -1, -1):
            for cand in (words[i - 1] + words[i] if i else None, words[i]):
                if cand is not None and cand.replace(" ", "") in keys:
                    return keys[cand.replace(" ", "")]
    return None


def traces(source: Any, what: str = "table", *, bare_quantity: str | None = None) -> Traces:
    """The muscle trajectories of a ``.sto`` path, a :class:`~thelen.io.StoTable` or a
    :class:`~thelen.SimulationResult` (whose ``names`` name its muscles), by (muscle, quantity);
    a :class:`Traces` is returned as it is.

    Bare muscle columns get ``bare_quantity``, else the quantity the file or table name implies
    (:data:`BARE_QUANTITIES`), else they are left out. ``what`` names the side in messages.
    """
    from .io import StoTable, read_sto
    from .simulation import SimulationResult

    if isinstance(source, Traces):
        return source
    if isinstance(source, SimulationResult):
        return _result_traces(source, what)
    if isinstance(source, (str, os.PathLike)):
        table = read_sto(source)
    elif isinstance(source, StoTable):
        table = source
    else:
        raise TypeError(f"compare: the {what} must be a .sto path, a StoTable or a SimulationResult, "
                        f"got {type(source).__name__}")
    where = str(table.path) if table.path is not None else f"(table {table.name!r})"
    bare = bare_quantity
    if bare is None:
        bare = _bare_quantity(*([table.path.stem] if table.path is not None else []), table.name)
    values: dict[tuple[str, str], np.ndarray] = {}
    muscles: list[str] = []
    bare_cols: dict[str, np.ndarray] = {}
    for j, label in enumerate(table.labels):
        parsed = parse_label(label)
        if parsed is None:
            continue
        muscle, quantity = parsed
        if quantity is None:
            bare_cols.setdefault(muscle, table.data[:, j])
            continue
        values.setdefault((muscle, quantity), table.data[:, j])
        if muscle not in muscles:
            muscles.append(muscle)
    if bare is not None:
        for muscle, col in bare_cols.items():
            if (muscle, bare) not in values:
                values[(muscle, bare)] = col
                if muscle not in muscles:
                    muscles.append(muscle)
    left_out = tuple(bare_cols) if bare is None else ()
    return Traces(np.asarray(table.time, float), values, muscles, where, left_out)


def _result_traces(result: Any, what: str) -> Traces:
    t = np.asarray(result.t, float)
    act = np.asarray(result.activation)
    n = 1 if act.ndim == 1 else act.shape[0]
    names = list(result.names) if getattr(result, "names", None) is not None else [f"muscle {i}" for i in range(n)]
    values: dict[tuple[str, str], np.ndarray] = {}
    for i, name in enumerate(names):
        for k in result.keys():
            v = np.asarray(result[k], float)
            values[(name, k)] = v if v.ndim == 1 else v[i]
    return Traces(t, values, names, "(a SimulationResult)")


@dataclass(frozen=True)
class ComparisonRow:
    """One muscle's quantity: ``max_abs_diff`` (at time ``t_max``), ``rms_diff``, ``max_abs_reference``
    (the reference's largest |value|, for scale), in ``unit``; over ``n_times`` times, ``n_missing`` of
    them left out (NaN on either side)."""

    muscle: str
    quantity: str
    max_abs_diff: float
    t_max: float
    rms_diff: float
    max_abs_reference: float
    unit: str
    n_times: int
    n_missing: int


class Comparison:
    """The result of :func:`compare`.

    ``rows`` (one :class:`ComparisonRow` per muscle and quantity, in the
    result's muscle order), ``t`` (the times compared), ``result_values`` and
    ``reference_values`` (``{(muscle, quantity): (T,) array}`` at those times:
    what was compared, for plots), ``n_interpolated`` (times at which the other
    side was interpolated linearly), ``note`` (how the times were chosen, in
    words), ``only_in_result`` / ``only_in_reference`` (muscles one side lacks),
    ``result_source`` / ``reference_source``. ``comparison[muscle, quantity]``
    is a row; :meth:`table` the plain-text table; :meth:`as_dict` the columns.
    """

    def __init__(self, rows, t, result_values, reference_values, n_interpolated, note, only_in_result,
                 only_in_reference, result_source, reference_source):
        self.rows: list[ComparisonRow] = rows
        self.t: np.ndarray = t
        self.result_values: dict[tuple[str, str], np.ndarray] = result_values
        self.reference_values: dict[tuple[str, str], np.ndarray] = reference_values
        self.n_interpolated: int = n_interpolated
        self.note: str = note
        self.only_in_result: list[str] = only_in_result
        self.only_in_reference: list[str] = only_in_reference
        self.result_source: str = result_source
        self.reference_source: str = reference_source

    @property
    def muscles(self) -> list[str]:
        """The muscles compared, in order."""
        return list(dict.fromkeys(r.muscle for r in self.rows))

    @property
    def quantities(self) -> list[str]:
        """The quantities compared (of any muscle), in order."""
        return list(dict.fromkeys(r.quantity for r in self.rows))

    def __getitem__(self, key: tuple[str, str]) -> ComparisonRow:
        for r in self.rows:
            if (r.muscle, r.quantity) == tuple(key):
                return r
        raise KeyError(f"no comparison of {key!r}; compared: {', '.join(f'{r.muscle}/{r.quantity}' for r in self.rows)}")

    def __len__(self) -> int:
        return len(self.rows)

    def as_dict(self) -> dict[str, list]:
        """The rows as columns: ``{"muscle": [...], "quantity": [...], "max_abs_diff": [...], ...}``."""
        fields = list(ComparisonRow.__dataclass_fields__)
        return {f: [getattr(r, f) for r in self.rows] for f in fields}

    def table(self) -> str:
        """The rows as a plain-text table (values to 3 significant digits)."""
        headers = ["muscle", "quantity", "max |diff|", "at t (s)", "RMS diff", "max |reference|", "unit"]
        missing = any(r.n_missing for r in self.rows)
        if missing:
            headers.append("left out (NaN)")

        def g(x: float) -> str:
            return "nan" if not math.isfinite(x) else f"{x:.3g}"

        rows = []
        for r in self.rows:
            cells = [r.muscle, r.quantity, g(r.max_abs_diff), "-" if not math.isfinite(r.t_max) else f"{r.t_max:.6g}",
                     g(r.rms_diff), g(r.max_abs_reference), r.unit or "-"]
            if missing:
                cells.append(f"{r.n_missing} of {r.n_times}" if r.n_missing else "")
            rows.append(cells)
        align = "llrrrrl" + ("r" if missing else "")
        widths = [max(len(h), *(len(c[j]) for c in rows)) for j, h in enumerate(headers)]

        def fmt(cells: Sequence[str]) -> str:
            return "  ".join(c.ljust(w) if a == "l" else c.rjust(w) for c, w, a in zip(cells, widths, align)).rstrip()

        return "\n".join([fmt(headers), fmt(["-" * w for w in widths]), *(fmt(c) for c in rows)])

    def __repr__(self) -> str:
        return (f"Comparison({len(self.muscles)} muscle(s), {len(self.rows)} quantities compared at {self.t.size} times"
                f" in [{self.t[0]:g}, {self.t[-1]:g}] s, {self.n_interpolated} interpolated)")


def _names(items: Iterable[str], limit: int = 12) -> str:
    items = list(items)
    shown = ", ".join(items[:limit])
    return (shown + f", ... ({len(items)} in all)") if len(items) > limit else (shown or "none")


def _select(arg: Any, what: str) -> list[str] | None:
    if arg is None:
        return None
    items = [arg] if isinstance(arg, str) else list(arg)
    out: list[str] = []
    for item in items:
        if not isinstance(item, str):
            raise TypeError(f"compare: {what} must be names (str), got {type(item).__name__}")
        out += [x.strip() for x in item.split(",") if x.strip()]
    if not out:
        raise ValueError(f"compare: {what} is empty")
    dup = next((x for x in out if out.count(x) > 1), None)
    if dup is not None:
        raise ValueError(f"compare: {what}: {dup!r} is given twice")
    return out


def _at(src_t: np.ndarray, src_v: np.ndarray, t: np.ndarray, same: np.ndarray, index: np.ndarray) -> np.ndarray:
    """src sampled at t: its own sample where ``same``, else linear interpolation (NaN-aware: a NaN
    neighbour gives NaN)."""
    out = np.interp(t, src_t, src_v)
    out[same] = src_v[index[same]]
    if not np.isfinite(src_v).all():  # np.interp does not propagate a NaN neighbour everywhere: do it here
        j = np.clip(np.searchsorted(src_t, t, side="right") - 1, 0, src_t.size - 1)
        k = np.clip(j + 1, 0, src_t.size - 1)
        bad = ~(np.isfinite(src_v[j]) & np.isfinite(src_v[k]))
        out[bad & ~same] = np.nan
    return out


def _match_times(src_t: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(same, index): whether each t is a time of src_t (within TIME_TOL), and which."""
    k = np.clip(np.searchsorted(src_t, t), 1, max(src_t.size - 1, 1))
    lo = np.clip(k - 1, 0, src_t.size - 1)
    hi = np.clip(k, 0, src_t.size - 1)
    near = np.where(np.abs(src_t[lo] - t) <= np.abs(src_t[hi] - t), lo, hi)
    return np.abs(src_t[near] - t) <= TIME_TOL, near


def _window(t0: float | None, t1: float | None) -> str:
    return ", ".join(f"{name} = {v:.10g} s" for name, v in (("t0", t0), ("t1", t1)) if v is not None)


def _check_window(t0: float | None, t1: float | None) -> None:
    """InputError for a bound that is not a finite number, and for an inverted window."""
    for name, v in (("t0", t0), ("t1", t1)):
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise InputError(f"compare: {name} must be a number (s) or None, got {v!r}", field=name)
        if not math.isfinite(float(v)):
            raise InputError(f"compare: {name} must be finite, got {v!r}", field=name, value=float(v))
    if t0 is not None and t1 is not None and t1 < t0:
        raise InputError(f"compare: the window is inverted: t1 = {t1:.10g} s is before t0 = {t0:.10g} s", field="t1",
                         value=float(t1))


def compare(
    result: Any,
    reference: Any,
    *,
    muscles: str | Sequence[str] | None = None,
    quantities: str | Sequence[str] | None = None,
    at: str = "reference",
    bare_quantity: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
) -> Comparison:
    """Compare ``result`` with ``reference``, per muscle and quantity (module docstring).

    ``result``, ``reference``: ``.sto`` paths, :class:`~thelen.io.StoTable`\\ s or
    :class:`~thelen.SimulationResult`\\ s. ``muscles``, ``quantities``: only
    these (names, or comma-separated text); each must be on both sides.
    Default: every muscle and quantity both sides have. ``at``:
    ``"reference"`` (default) or ``"result"``, whose times are used.
    ``bare_quantity``: the quantity of bare muscle columns (``NAME``), on
    either side, instead of the one the file name implies. ``t0``, ``t1``:
    the time window compared (s; default: the whole common span).

    >>> import numpy as np
    >>> from thelen.io import StoTable
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> ours = StoTable.from_columns(t, {"/forceset/soleus_r/activation": 0.5 + 0.1 * t})
    >>> opensim = StoTable.from_columns(t, {"soleus_r.activation": 0.5 + 0.1 * t**2})
    >>> c = compare(ours, opensim)
    >>> r = c["soleus_r", "activation"]
    >>> print(f"max {r.max_abs_diff:.4f} at t = {r.t_max:g} s, RMS {r.rms_diff:.4f}")
    max 0.0250 at t = 0.5 s, RMS 0.0174
    """
    if at not in ("reference", "result"):
        raise ValueError(f"compare: at must be 'reference' or 'result', got {at!r}")
    _check_window(t0, t1)
    want_m = _select(muscles, "muscles")
    want_q = _select(quantities, "quantities")
    res = traces(result, "result", bare_quantity=bare_quantity)
    ref = traces(reference, "reference", bare_quantity=bare_quantity)
    for side in (res, ref):
        if side.t.size == 0:
            raise FileFormatError(f"{side.source}: no rows to compare")
        with np.errstate(over="ignore", invalid="ignore"):
            steps = np.diff(side.t)
        if not np.isfinite(side.t).all() or (steps <= 0).any():
            raise FileFormatError(f"{side.source}: times must be finite and strictly increasing")

    common = [m for m in res.muscles if m in ref.muscles]
    if want_m is not None:
        for m in want_m:
            for side, which in ((res, "result"), (ref, "reference")):
                if m not in side.muscles:
                    raise FileFormatError(f"compare: muscle {m!r} is not in the {which} {side.source} "
                                          f"(its muscles: {_names(side.muscles)})")
        common = want_m
    if not common:
        hint = ""
        for side, other in ((res, ref), (ref, res)):
            named = [b for b in side.bare if b in other.muscles]
            if named:
                hint = (f"; {side.source} has bare columns named as muscles ({_names(named, 4)}) but its name does not "
                        "say what they hold: give bare_quantity (thelen compare --bare-quantity)")
        raise FileFormatError(
            f"compare: no muscle in common: the result {res.source} has {_names(res.muscles)}; "
            f"the reference {ref.source} has {_names(ref.muscles)}{hint}"
        )
    pairs: list[tuple[str, str]] = []
    for m in common:
        qs = [q for q in res.quantities(m) if (m, q) in ref.values]
        if want_q is not None:
            qs = [q for q in want_q if (m, q) in res.values and (m, q) in ref.values]
        pairs += [(m, q) for q in qs]
    if want_q is not None:
        for q in want_q:
            if not any(pq == q for _, pq in pairs):
                have_res = sorted({k[1] for k in res.values if k[0] in common})
                have_ref = sorted({k[1] for k in ref.values if k[0] in common})
                raise FileFormatError(f"compare: quantity {q!r} is not on both sides for any muscle compared: the result "
                                      f"{res.source} has {_names(have_res)}; the reference {ref.source} has {_names(have_ref)}")
    if not pairs:
        have_res = sorted({k[1] for k in res.values if k[0] in common})
        have_ref = sorted({k[1] for k in ref.values if k[0] in common})
        raise FileFormatError(
            f"compare: the muscles in common ({_names(common)}) have no quantity in common: the result {res.source} has "
            f"{_names(have_res)}; the reference {ref.source} has {_names(have_ref)}"
        )

    lo = max(res.t[0], ref.t[0])
    hi = min(res.t[-1], ref.t[-1])
    if hi < lo - TIME_TOL:
        raise FileFormatError(
            f"compare: no common times: the result {res.source} spans [{res.t[0]:.10g}, {res.t[-1]:.10g}] s, "
            f"the reference {ref.source} [{ref.t[0]:.10g}, {ref.t[-1]:.10g}] s"
        )
    base, other = (ref, res) if at == "reference" else (res, ref)
    base_name, other_name = ("reference", "result") if at == "reference" else ("result", "reference")
    keep = (base.t >= max(lo, -math.inf if t0 is None else t0) - TIME_TOL) & (base.t <= min(hi, math.inf if t1 is None else t1) + TIME_TOL)
    if not keep.any():
        raise InputError(
            f"compare: the window {_window(t0, t1)} holds none of the {base_name} times in the span both sides cover, "
            f"[{lo:.10g}, {hi:.10g}] s (the result {res.source} spans [{res.t[0]:.10g}, {res.t[-1]:.10g}] s, the reference "
            f"{ref.source} [{ref.t[0]:.10g}, {ref.t[-1]:.10g}] s)", field="t0" if t0 is not None else "t1")
    t = base.t[keep]
    same, index = _match_times(other.t, t)
    n_interp = int((~same).sum())
    span = f"[{t[0]:.10g}, {t[-1]:.10g}] s" + ("" if t0 is None and t1 is None else f" (the window {_window(t0, t1)})")
    if n_interp == 0:
        note = f"compared at the {t.size} {base_name} times in {span}, all of them {other_name} times (no interpolation)"
    else:
        note = (f"compared at the {t.size} {base_name} times in {span}; the {other_name} is interpolated linearly at "
                f"{n_interp} of them (its own times differ there by more than {TIME_TOL:g} s)")

    rows: list[ComparisonRow] = []
    res_vals: dict[tuple[str, str], np.ndarray] = {}
    ref_vals: dict[tuple[str, str], np.ndarray] = {}
    for key in pairs:
        b = base.values[key][keep]
        o = _at(other.t, other.values[key], t, same, index)
        rv, fv = (o, b) if at == "reference" else (b, o)
        res_vals[key], ref_vals[key] = rv, fv
        d = rv - fv
        ok = np.isfinite(d)
        n_missing = int((~ok).sum())
        if ok.any():
            ad = np.abs(np.where(ok, d, 0.0))
            k = int(np.argmax(ad))
            mx, tmax = float(ad[k]), float(t[k])
            rms = float(np.sqrt(np.mean(d[ok] ** 2)))
        else:
            mx = tmax = rms = math.nan
        fin = np.isfinite(fv)
        scale = float(np.max(np.abs(fv[fin]))) if fin.any() else math.nan
        rows.append(ComparisonRow(key[0], key[1], mx, tmax, rms, scale, unit_of(key[1]), int(t.size), n_missing))
    only_res = [m for m in res.muscles if m not in ref.muscles]
    only_ref = [m for m in ref.muscles if m not in res.muscles]
    return Comparison(rows, t, res_vals, ref_vals, n_interp, note, only_res, only_ref, res.source, ref.source)
