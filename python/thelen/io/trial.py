"""A trial: a model's muscles with their excitations, muscle-tendon lengths
and initial state, aligned by muscle name, ready to simulate.

:func:`load_trial` is what ``thelen simulate`` does before it integrates,
as a library call::

    trial = thelen.io.load_trial("leg.osim", excitation="leg_controls.xml",
                                 mtu_length="leg_Length.sto", initial_state="leg_states.sto")
    result = trial.simulate(rtol=1e-8)      # a SimulationResult, result.names in trial.names
    df = result.to_pandas()                 # columns /forceset/NAME/QUANTITY, time index

Every input is matched to the muscles **by name**, never by position: a
column or control of a muscle may carry any of OpenSim's labels
(``soleus_r``, ``/forceset/soleus_r``, ``soleus_r.excitation``,
``/forceset/soleus_r/activation``, ``soleus_r|activation``...; see
:meth:`thelen.io.StoTable.muscle_label`), in any order. A muscle without its
column is a :class:`~thelen.errors.NameMismatchError` naming the muscle,
the labels tried and the names on both sides. Inputs without names (a
Signal or array with a row per muscle) are taken in the order of
``muscles=``, which must then be given. What the trial assumed (the
muscles, the formulation, the interpolation of each input, the span, the
output times, the initial state) is ``trial.assumed``, a list of sentences.

Inputs: ``excitation`` is a number (every muscle), a ControlSet ``.xml``
(``use_steps=true``: steps; else linear), a ``.sto``/``.mot`` table, a
:class:`~thelen.io.StoTable`, a pandas DataFrame (time index, a column per
muscle) or an xarray DataArray (dims time and muscle), interpolated
linearly, a dict ``{name: Signal or number}``, or a Signal. ``mtu_length``
(m): a number, a table in any of those forms (a natural cubic spline through
its rows; with ``mtu_speed``, the same rows' lengthening speeds, the
piecewise cubic Hermite interpolation instead), a dict of numbers, or a
Signal. ``initial_state``: a states table (``NAME.activation`` and
``NAME.fiber_length``, or 4.x ``/forceset/NAME/activation``...), read at t0
(linearly interpolated between two rows, which ``assumed`` says).

The state at t0, ``start`` (docs/trials.md):

* ``"opensim"``, the default without ``initial_state``: OpenSim's own
  initialisation at t0, as a user comparing with OpenSim expects. The
  activation is the excitation at t0; for ``"opensim3"`` and
  ``"opensim3.0"`` muscles clamped to [minimum_activation, 1], the value
  OpenSim 3.x writes back into the state. The fiber length is
  ``thelen.equilibrium_fiber_length(params, a, lmt, mtu_speed=v,
  method="opensim")`` at the muscle-tendon length and speed at t0 (OpenSim's
  ``computeInitialFiberEquilibrium`` of the muscle's formulation: 4.6's
  throws where it cannot equilibrate, an EquilibriumError here; 3.x's
  warns and leaves the fiber at its optimal length, a note here). An
  ``"opensim2"`` muscle gets the exact isometric fiber length: OpenSim 2.x's
  ``computeIsometricForce`` solves the same isometric equation (the fiber
  velocity zero, whatever the muscle-tendon speed) to within its 0.01 error
  limit, and did not clamp the activation.
* ``"equilibrium"``: the activation is the excitation at t0, the fiber
  thelen's exact isometric equilibrium (:func:`thelen.equilibrium_fiber_length`,
  ``method="exact"``) for every formulation.
* ``"states"``, the default with ``initial_state`` (and only with one): the
  states table at t0.

``initial_state`` with ``start="opensim"`` or ``"equilibrium"`` is refused
(an InputError naming both): the two ask for different states at t0.

Versions: where the controls file's ``<OpenSimDocument Version>``, or the
``OpenSimVersion=`` header line of an excitation or states table, says that
another OpenSim wrote it than the one whose model a ``Thelen2003Muscle`` of
the trial is read as, a note (``trial.notes``, also in ``trial.assumed``)
says so and names the ``formulation`` that would follow the file; never an
error, and never from an absence of evidence (``thelen.io.trial_versions``).

Times: ``t0``/``t1`` default to the span that every input covers (with
constants only: [0, 1] s); output times are the ``mtu_length`` table's rows
inside [t0, t1] plus t0 and t1 (with a constant length: every 1 ms), or
``dt`` a uniform grid, or ``t`` given. Times within ``TIME_TOL`` (1e-8 s)
are the same time (OpenSim writes 8 decimals).

This module holds :class:`Trial`, :func:`merge_results` and
:func:`load_trial` with its first steps (the model, the muscles and their
formulations, the outputs); the readers of the inputs are in
``thelen.io.trial_inputs`` (excitations, muscle-tendon lengths, the state
at t0) and ``thelen.io.trial_times`` (the span and the output times).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import FileFormatError
from ..signal import Signal
from ..simulation import SIM_OUTPUTS_OF
from .align import ARGUMENTS, TIME_TOL, _is_path, _listing
from .trial_inputs import STARTS, _excitations, _lengths, _rows, _start, _start_kind
from .trial_times import DEFAULT_DT, _times
from .trial_versions import version_notes

__all__ = ["Trial", "load_trial", "merge_results", "TIME_TOL", "DEFAULT_DT", "STARTS"]


# -- the trial -----------------------------------------------------------------------------------------------
class Trial:
    """A model's muscles with their inputs aligned by name (made by :func:`load_trial`).

    Attributes
    ----------
    model : OsimModel
        The model read.
    names : list[str]
        The muscles simulated, in order (every result's rows follow it).
    formulation : dict[str, tuple[str, str]]
        Muscle -> (formulation, why).
    t : ndarray
        The output times, s; ``t0``, ``t1`` its ends.
    groups : list[tuple[ndarray, params, Signal, Signal]]
        The batches: (indices into ``names``, stacked parameters, excitation,
        muscle-tendon length). One per formulation (and per kind of control
        when a ControlSet mixes step and linear controls).
    initial_activation, initial_fiber_length : ndarray (N,)
        The state at t0.
    initial_state : str
        Where it comes from (a row of a states file, interpolated, OpenSim's
        initialisation or thelen's equilibrium).
    start : str
        ``"opensim"``, ``"equilibrium"`` or ``"states"`` (the module docstring).
    sources : dict[str, str]
        What each input was (a file's path, a value, "DataFrame"...).
    assumed : list[str]
        What was assumed, one sentence each (the notes included, as ``note: ...``).
    notes : list[str]
        What the user should know, one sentence each: the files' OpenSim
        versions against the formulation, OpenSim's warnings at t0 (the
        command line prints them on stderr).
    outputs : tuple[str, ...] or None
        The quantities :meth:`simulate` returns by default (None: all).
    """

    def __init__(self, model, names, formulation, t, groups, initial_activation, initial_fiber_length, initial_state,
                 sources, assumed, outputs=None, *, start: str = "states", notes: Sequence[str] = ()) -> None:
        self.model = model
        self.names = list(names)
        self.formulation = dict(formulation)
        self.t = t
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.groups = groups
        self.initial_activation = initial_activation
        self.initial_fiber_length = initial_fiber_length
        self.initial_state = initial_state
        self.sources = dict(sources)
        self.assumed = list(assumed)
        self.outputs = outputs
        self.start = start
        self.notes = list(notes)

    def __repr__(self) -> str:
        forms = sorted({f for f, _ in self.formulation.values()})
        return (f"Trial({len(self.names)} muscle(s) of {self.model.path.name} [{_listing(self.names, 5)}] "
                f"({', '.join(forms)}), {self.t.size} output times in [{self.t0:g}, {self.t1:g}] s)")

    def formulation_text(self) -> str:
        """``opensim4 (why)`` when every muscle has one formulation, else ``NAME: formulation (why); ...``."""
        forms = self.formulation
        if len(set(forms.values())) == 1:
            return "{} ({})".format(*next(iter(forms.values())))
        return "; ".join(f"{nm}: {f} ({why})" for nm, (f, why) in forms.items())

    def batches(self, size: int | None = None) -> list[tuple[np.ndarray, Any, Signal, Signal]]:
        """The groups, each split into batches of at most ``size`` muscles (default: whole groups).
        Each muscle is its own adaptive solve: it gets the same numbers in any batch."""
        out = []
        for idx, params, exc, mtu in self.groups:
            if size is None or idx.size <= size:
                out.append((idx, params, exc, mtu))
                continue
            for s in range(0, idx.size, size):
                sel = np.arange(s, min(s + size, idx.size))
                out.append((idx[sel], _take(params, sel), _rows(exc, sel), _rows(mtu, sel)))
        return out

    def simulate(self, rtol: float = 1e-8, atol: float | None = None, *, outputs: Sequence[str] | None = None,
                 threads: int | None = None, h_max: float | None = None, max_steps: int = 1_000_000, events: bool = True,
                 on_failure: str = "raise", progress: Callable[[float, float], None] | None = None,
                 batch_size: int | None = None):
        """Simulate every muscle of the trial: a SimulationResult with ``names``, rows in the trial's order.

        ``outputs`` (default: the trial's, else all) and the other options are
        :func:`thelen.simulate`'s. A trial with muscles of both formulations
        runs one batch per formulation; the merged result holds the
        quantities of both, NaN for a muscle whose formulation lacks one
        (``result.formulations`` says which is which). ``progress(done,
        total)`` is called in muscle-seconds after each batch (of at most
        ``batch_size`` muscles; the numbers do not depend on the batches).
        """
        from ..errors import SimulationError
        from ..simulation import simulate as run

        outputs = self.outputs if outputs is None else outputs
        if isinstance(outputs, str):
            outputs = [outputs]
        if outputs is not None:
            every = set().union(*(SIM_OUTPUTS_OF[p.formulation] for _, p, _, _ in self.groups))
            unknown = [k for k in outputs if k not in every]
            if unknown:
                raise ValueError(f"outputs: {unknown} are not quantities of this trial's simulation; they are "
                                 f"{', '.join(k for k in _all_outputs(self) if k in every)}")
        span = self.t1 - self.t0
        total = span * len(self.names)
        done = 0.0
        parts = []
        if progress is not None:
            progress(0.0, total)
        for idx, params, exc, mtu in self.batches(batch_size):
            want = None if outputs is None else [k for k in outputs if k in SIM_OUTPUTS_OF[params.formulation]]
            r = run(params, self.t, exc, mtu, self.initial_activation[idx], self.initial_fiber_length[idx], rtol, atol,
                    h_max=h_max, max_steps=max_steps, events=events, threads=threads, on_failure="return",
                    names=[self.names[i] for i in idx], outputs=want)
            parts.append((idx, r))
            done += span * idx.size
            if progress is not None:
                progress(done, total)
        result = merge_results(parts, self.t, self.names)
        if on_failure not in ("raise", "return"):
            raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
        if on_failure == "raise" and not result.success:
            bad = [(self.names[i], s) for i, s in enumerate(result.status) if s != "success"]
            lines = "; ".join(f"{n}: {s}" for n, s in bad[:5])
            more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
            err = SimulationError(f"simulation failed for {len(bad)} of {len(self.names)} muscle(s): {lines}{more}")
            err.result = result
            raise err
        return result


def _all_outputs(trial: Trial) -> list[str]:
    seen: dict[str, None] = {}
    for _, p, _, _ in trial.groups:
        seen.update(dict.fromkeys(SIM_OUTPUTS_OF[p.formulation]))
    return list(seen)


def _take(params, sel: np.ndarray):
    return type(params)(**{k: np.asarray(v)[sel] for k, v in params.arrays().items()})


def merge_results(parts, t: np.ndarray, names: Sequence[str]):
    """One SimulationResult from the results of groups of muscles (rows in the order of ``names``):
    the quantities of every part, NaN for the muscles of a part without one."""
    from ..simulation import SimulationResult

    if len(parts) == 1 and len(parts[0][0]) == len(names) and np.array_equal(parts[0][0], np.arange(len(names))):
        return parts[0][1]
    n = len(names)
    keys: dict[str, None] = {}
    for _, r in parts:
        keys.update(dict.fromkeys(r.keys()))
    data = {k: np.full((n, t.size), np.nan) for k in keys}
    stats = {k: np.zeros(n, dtype=np.int64) for k in parts[0][1].stats}
    status = [""] * n
    forms = [""] * n
    for idx, r in parts:
        for k in r.keys():
            data[k][idx] = r[k]
        for k in stats:
            stats[k][idx] = r.stats[k]
        for j, i in enumerate(idx):
            status[i] = r.status[j]
            forms[i] = r.formulations[j]
    return SimulationResult(t, data, stats, status, False, list(names), tuple(forms))


# -- load_trial and its first steps ---------------------------------------------------------------------
def load_trial(
    model: Any,
    excitation: Any,
    mtu_length: Any,
    initial_state: Any = None,
    *,
    start: str | None = None,
    mtu_speed: Any = None,
    muscles: Sequence[str] | str | None = None,
    formulation: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
    dt: float | None = None,
    t: Any = None,
    outputs: Sequence[str] | None = None,
    argument_names: Mapping[str, str] | None = None,
) -> Trial:
    """Read and align a trial: see the module docstring for the inputs and what is assumed.

    ``model``: a ``.osim`` path or an :class:`OsimModel`; ``muscles``: the
    muscles to simulate (default: every Thelen muscle of the model, in file
    order); ``formulation``: read every muscle as ``"opensim2"``,
    ``"opensim3"``, ``"opensim3.0"`` or ``"opensim4"`` (default: by element
    and file version, :func:`thelen.io.osim.native_formulation`). ``start``:
    the state at t0, ``"opensim"`` (OpenSim's initialisation, the default
    without ``initial_state``), ``"equilibrium"`` (thelen's exact isometric
    fiber) or ``"states"`` (``initial_state``, the default with one); see
    the module docstring. ``outputs``: the
    quantities :meth:`Trial.simulate` returns by default (the memory of the
    result is checked against them before any work). ``argument_names``
    renames the arguments in messages (``{"excitation": "--excitation"}``).

    Raises NameMismatchError (a muscle without its column or control: the
    names on both sides), FileFormatError (a malformed file, times that do
    not cover the span), UnknownMuscleError, ValueError (a value out of its
    range; InputError for ``start``: an unknown value, ``"states"`` without
    ``initial_state``, ``initial_state`` with another start),
    EquilibriumError (no fiber equilibrium at t0, naming the muscle),
    MemoryError (a result beyond the memory limit), before any simulation.
    """
    arg = {**ARGUMENTS, **(argument_names or {})}
    c = _Context(_model(model, formulation, arg), arg)
    c.choose(muscles)
    outputs = _check_outputs(c, outputs)
    groups = _excitations(c, excitation)
    mtu_of, mtu_table = _lengths(c, mtu_length, mtu_speed)
    _start_kind(c, start, initial_state)  # a bad start is refused before the times are worked out
    t_out, final = _times(c, groups, mtu_of, mtu_table, t0, t1, dt, t, outputs)
    a0, l0, how = _start(c, initial_state, final, float(t_out[0]), start)
    version_notes(c)
    return Trial(c.m, c.names, c.forms, t_out, final, a0, l0, how, c.sources, c.assumed,
                 None if outputs is None else tuple(outputs), start=c.start, notes=c.notes)


class _Context:
    """What the steps of load_trial share: the model, the muscles, the argument names, what was assumed."""

    def __init__(self, m, arg: Mapping[str, str]) -> None:
        self.m, self.arg = m, arg
        self.assumed: list[str] = []
        self.notes: list[str] = []
        self.sources: dict[str, str] = {}
        self.exc_where = ""  # where the excitations came from (for messages): set by _excitations
        self.exc_file: Path | None = None  # the controls .xml read by _excitations
        self.exc_table: Any = None  # the excitation table (a StoTable) read by _excitations
        self.state_table: Any = None  # the states table read by _start
        self.start = "states"  # set by _start

    def note(self, text: str) -> None:
        """A sentence the user should see: in ``notes`` and, as ``note: ...``, in ``assumed``."""
        self.notes.append(text)
        self.assumed.append(f"note: {text}")

    def choose(self, muscles: Sequence[str] | str | None) -> None:
        """The muscles (default: all, in file order), their formulations, and the sentences about them."""
        m, arg, assumed = self.m, self.arg, self.assumed
        chosen = muscles is not None and len(muscles) > 0
        if isinstance(muscles, str):
            muscles = [muscles]
        names = list(muscles) if chosen and muscles is not None else m.names
        for nm in names:
            m[nm]  # UnknownMuscleError naming the model and the available muscles
        dup = next((nm for nm in names if names.count(nm) > 1), None)
        if dup is not None:
            raise ValueError(f"{arg['muscles']} {dup!r} is given twice")
        if not chosen:
            assumed.append(f"muscles: all {len(names)} Thelen 2003 muscles of {m.path.name}, in file order.")
        n = len(names)
        forms = {nm: m.formulation[nm] for nm in names}
        by_form: dict[str, list[int]] = {}
        for i, nm in enumerate(names):
            by_form.setdefault(m[nm].formulation, []).append(i)
        for f, idx in by_form.items():
            whys = sorted({forms[names[i]][1] for i in idx})
            who = f"all {len(idx)} muscles" if len(idx) == n else f"{len(idx)} muscles ({_listing([names[i] for i in idx], 4)})"
            assumed.append(f"formulation: {f} for {who} ({'; '.join(whys)}).")
        if any(m.assumed.get(nm) for nm in names):
            k = sum(1 for nm in names if m.assumed.get(nm))
            assumed.append(f"parameters: {k} muscle(s) have values the model file does not give (defaults; see "
                           "OsimModel.assumed and assumed_reason).")

        self.names, self.chosen, self.forms, self.by_form, self.n = names, chosen, forms, by_form, n


def _model(model: Any, formulation: str | None, arg: Mapping[str, str]):
    """The OsimModel of a path (read as ``formulation``) or the model itself; it must have Thelen muscles."""
    from .osim import OsimModel, read_osim

    if isinstance(model, OsimModel):
        if formulation is not None:
            raise ValueError(f"{arg['model']}: formulation= needs a model file (read_osim(path, formulation=...)), "
                             "not an OsimModel")
        m = model
    elif _is_path(model):
        p = Path(model)
        if not p.exists():
            raise FileFormatError(f"{p}: no such file (the model)")
        if p.is_dir():
            raise FileFormatError(f"{p}: is a directory, expected a file (the model)")
        m = read_osim(p, formulation=formulation)
    else:
        raise TypeError(f"{arg['model']}: expected a .osim path or an OsimModel, got {type(model).__name__}")
    if not m.muscles:
        others = ", ".join(f"{n} ({tp})" for n, tp in m.skipped[:8]) or "no forces"
        raise FileFormatError(f"{m.path}: the model has no Thelen2003Muscle (it has {others})")
    return m


def _check_outputs(c: _Context, outputs: Sequence[str] | str | None) -> list[str] | None:
    """The outputs asked for, each a quantity of one of the trial's formulations."""
    arg, by_form = c.arg, c.by_form
    if outputs is not None:
        outputs = [outputs] if isinstance(outputs, str) else list(outputs)
        every = list(dict.fromkeys(q for f in by_form for q in SIM_OUTPUTS_OF[f]))
        unknown = [q for q in outputs if q not in every]
        if unknown or not outputs:
            raise ValueError(f"{arg['outputs']}: {', '.join(map(str, unknown)) or 'no quantity'} "
                             f"{'is not a quantity' if len(unknown) == 1 else 'are not quantities'} of the simulation; "
                             f"they are {', '.join(every)}")

    return outputs
