"""Parameter sweeps: many parameter sets through one scenario, in-process or on Dask.

``thelen.sweep(params, scenario, ...)`` simulates every parameter set of
``params`` (N sets) through ``scenario`` (output times, excitation,
muscle-tendon length, initial state, tolerances: :class:`Scenario`),
reduces each set's trajectories to per-set summaries where the work runs,
and returns an ``xarray.Dataset`` with dimension ``sample`` (and ``time``
for the trajectories asked for with ``outputs=``), the parameters as
coordinates along ``sample``.

The sets are cut into chunks of ``chunk`` consecutive sets; each chunk is
one call of ``thelen.simulate`` (the lockstep batch of the Rust core,
``crates/thelen/src/batch.rs``), with ``on_failure="return"``. Every set
gets the same bits whatever chunk it is in and however many threads run it,
so a sweep's result is bit-identical whatever the engine, the chunk size
and the number of workers.

Engines
-------
* ``client=None`` (default): in this process, on all cores: ``threads``
  chunks at a time (default: one per core), each on one thread, the next
  chunk starting as soon as one ends. Needs xarray for the Dataset (and zarr
  and dask for ``store=``): ``pip install 'thelen[sweep]'``.
* ``client=`` a ``dask.distributed.Client``, or ``scheduler="tcp://host:port"``
  (a client is opened and closed here): chunks are sent to the workers, each
  run there on one thread (a worker with k threads runs k chunks at a
  time); at most a few chunks per worker thread are in flight, so memory
  stays bounded by the chunk size. A worker lost mid-sweep: Dask runs its
  chunks again elsewhere, with the same result. The summaries (and asked-for
  trajectories) come back to this process, which writes the store: only
  this process needs to reach it.

Summaries (``reduce=``), per set, computed where the chunk runs:

* ``peak_tendon_force`` (N), ``time_of_peak_tendon_force`` (s, the first
  output time of the peak), ``tendon_force_impulse`` (N s, the trapezoid
  rule over the output times), ``mean_fiber_length`` (m, the time average
  by the trapezoid rule), ``mean_tendon_force`` (N), ``peak_activation``,
  ``min_fiber_length`` (m): the first four by default. A set that failed
  has NaN summaries.
* user functions: ``reduce={"name": fn, ...}``; ``fn(result)`` gets the
  chunk's ``SimulationResult`` (every quantity, arrays (n, T)) and returns
  n numbers; it must be picklable for Dask (cloudpickle: lambdas and
  closures are fine). It gets failed sets as the simulation left them
  (NaN after the failure).
* always: ``success`` (bool), ``status`` (``"success"`` or the failure's
  message) and the solver statistics ``n_accepted``, ``n_rejected``,
  ``n_fev``, ``n_events``, ``n_segments``. A failing set is recorded, never
  dropped, never fatal to the sweep.

The store (``store="sweep.zarr"``): a Zarr store (a local directory),
written chunk by chunk. While the sweep runs it is ``sweep.zarr.partial``;
each chunk's results are written, then the chunk is marked done
(variable ``chunk_done``); once all are done the directory is renamed to
``sweep.zarr``, so ``sweep.zarr`` is always complete (or absent). Run the
same call again after an interruption and it resumes: the chunks marked
done are not computed again, the others are (none is lost). The store
records the sweep it belongs to (hashes of the parameters, the scenario,
the outputs and the summaries' names, not the summary functions' code);
a store of a different sweep is refused before any work (``SweepError``),
and an existing complete store of the same sweep is returned as it is. A
resumed sweep keeps the store's chunk size.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import sys
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ._broadcast import as_float, check_result_size, check_threads
from .errors import InputError, MissingExtraError, SweepError, ThelenError
from .params import BaseParams, MuscleParams
from .signal import Signal, as_signal

__all__ = ["sweep", "Scenario", "REDUCTIONS", "DEFAULT_REDUCE", "STATS", "open_store"]

def _bad(field: str | None, message: str) -> InputError:
    """A bad argument: an InputError (a ValueError) naming it."""
    return InputError(message, field=field)


#: The dtype of the status text in a store (NumPy 2's variable-width strings; object arrays before).
_TEXT = np.dtypes.StringDType() if hasattr(getattr(np, "dtypes", None), "StringDType") else object

#: Solver statistics recorded per set (those of ``SimulationResult.stats``).
STATS: tuple[str, ...] = ("n_accepted", "n_rejected", "n_fev", "n_events", "n_segments")


def _peak_tendon_force(r, t):
    return np.max(r.tendon_force, axis=1)


def _time_of_peak_tendon_force(r, t):
    f = r.tendon_force
    i = np.argmax(np.where(np.isnan(f), -np.inf, f), axis=1)
    return t[i]


def _trapezoid(y, t):
    return ((y[:, 1:] + y[:, :-1]) * np.diff(t)).sum(axis=1) / 2.0


def _tendon_force_impulse(r, t):
    return _trapezoid(r.tendon_force, t)


def _mean_fiber_length(r, t):
    return _trapezoid(r.fiber_length, t) / (t[-1] - t[0])


def _mean_tendon_force(r, t):
    return _trapezoid(r.tendon_force, t) / (t[-1] - t[0])


def _peak_activation(r, t):
    return np.max(r.activation, axis=1)


def _min_fiber_length(r, t):
    return np.min(r.fiber_length, axis=1)


#: Built-in summaries: name -> (function of (result, t), the quantities it needs, unit).
REDUCTIONS: dict[str, tuple[Callable, tuple[str, ...], str]] = {
    "peak_tendon_force": (_peak_tendon_force, ("tendon_force",), "N"),
    "time_of_peak_tendon_force": (_time_of_peak_tendon_force, ("tendon_force",), "s"),
    "tendon_force_impulse": (_tendon_force_impulse, ("tendon_force",), "N s"),
    "mean_fiber_length": (_mean_fiber_length, ("fiber_length",), "m"),
    "mean_tendon_force": (_mean_tendon_force, ("tendon_force",), "N"),
    "peak_activation": (_peak_activation, ("activation",), ""),
    "min_fiber_length": (_min_fiber_length, ("fiber_length",), "m"),
}
#: The summaries of ``reduce=None``.
DEFAULT_REDUCE: tuple[str, ...] = ("peak_tendon_force", "time_of_peak_tendon_force", "tendon_force_impulse", "mean_fiber_length")


def _need(module: str, what: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs {module.split('.')[0]}: pip install 'thelen[sweep]'") from None


# -- the scenario -------------------------------------------------------------------------------------------
class Scenario:
    """What every parameter set of a sweep is simulated through.

    The arguments are those of ``thelen.simulate``: ``t`` (the output
    times), ``excitation`` and ``mtu_length`` (a ``Signal``, a constant, or
    samples on ``t``), ``initial_activation`` / ``initial_fiber_length``
    (default: the excitation at ``t[0]`` and the isometric equilibrium),
    ``rtol``, ``atol``, ``h_max``, ``max_steps``. Each is shared by all sets
    or given per set: a signal whose values carry a set axis (N rows), an
    initial value of shape (N,). Checked against the parameters when the
    sweep starts (before any work): the signals must cover ``t``, have 1 or
    N rows and lie in their ranges (``thelen.simulate``'s rules).
    """

    __slots__ = ("t", "excitation", "mtu_length", "initial_activation", "initial_fiber_length", "rtol", "atol", "h_max",
                 "max_steps")

    def __init__(self, t: Any, excitation: Any, mtu_length: Any, initial_activation: Any = None,
                 initial_fiber_length: Any = None, rtol: float = 1e-8, atol: float | None = None,
                 h_max: float | None = None, max_steps: int = 1_000_000) -> None:
        from .simulation import _check_t

        self.t = _check_t(t)
        self.excitation = as_signal(excitation, self.t, "excitation", kind="linear")
        self.mtu_length = as_signal(mtu_length, self.t, "mtu_length", kind="linear")
        self.initial_activation = None if initial_activation is None else self._initial("initial_activation", initial_activation)
        self.initial_fiber_length = None if initial_fiber_length is None else self._initial("initial_fiber_length", initial_fiber_length)
        if not (isinstance(rtol, (int, float)) and not isinstance(rtol, bool) and 1e-13 <= rtol <= 0.1):
            raise _bad("rtol", f"rtol must be a number in [1e-13, 0.1], got {rtol!r}")
        if atol is not None and not (isinstance(atol, (int, float)) and not isinstance(atol, bool) and math.isfinite(atol) and 0 < atol <= 0.1):
            raise _bad("atol", f"atol must be a number in (0, 0.1] or None, got {atol!r}")
        if h_max is not None and not (isinstance(h_max, (int, float)) and not isinstance(h_max, bool) and h_max > 0):
            raise _bad("h_max", f"h_max must be a number > 0 (s) or None, got {h_max!r}")
        if not (isinstance(max_steps, (int, np.integer)) and not isinstance(max_steps, bool) and 1 <= max_steps <= 2**63 - 1):
            raise _bad("max_steps", f"max_steps must be an integer in [1, 2**63 - 1], got {max_steps!r}")
        self.rtol, self.atol, self.h_max, self.max_steps = float(rtol), atol, h_max, int(max_steps)

    @staticmethod
    def _initial(name: str, x: Any) -> np.ndarray:
        arr = as_float(name, x)
        if arr.ndim > 1:
            raise _bad(name, f"{name}: expected a scalar or one value per set (N,), got shape {arr.shape}")
        bad = ~np.isfinite(arr)
        if name == "initial_fiber_length":
            bad |= ~(arr > 0)
        if bad.any():
            i = int(np.argmax(bad.reshape(-1)))
            raise _bad(name, f"{name} must be finite{' and > 0 m' if name == 'initial_fiber_length' else ''}, got "
                             f"{arr.reshape(-1)[i]!r}" + (f" at index {i}" if arr.ndim else ""))
        return arr

    def check(self, n: int, formulation: str) -> None:
        """Refuse a scenario that cannot run for n sets of this formulation (before any work)."""
        from .simulation import _EXCITATION_RANGE, _signal_arg

        lo, hi = _EXCITATION_RANGE[formulation]
        _signal_arg(self.excitation, "scenario.excitation", self.t, n, lo, hi)
        _signal_arg(self.mtu_length, "scenario.mtu_length", self.t, n, 1e-300, None)
        for name in ("initial_activation", "initial_fiber_length"):
            v = getattr(self, name)
            if v is not None and v.ndim == 1 and v.size not in (1, n):
                raise _bad(f"scenario.{name}", f"scenario.{name}: {v.size} values for {n} parameter sets")
        a = self.initial_activation
        if a is not None and formulation == "opensim2" and ((a < 0) | (a > 1)).any():
            i = int(np.argmax(((a < 0) | (a > 1)).reshape(-1)))
            raise _bad("scenario.initial_activation", f"scenario.initial_activation must be in [0, 1] for opensim2, got {a.reshape(-1)[i]!r}")

    def part(self, a: int, b: int) -> dict[str, Any]:
        """simulate()'s arguments for the sets a..b-1."""

        def sig(s: Signal) -> Signal:
            if s.n_muscles is None:
                return s
            return Signal(s.kind, s.times, s.values[a:b], s.coef[a:b])

        def init(v):
            return None if v is None else (v if v.ndim == 0 or v.size == 1 else v[a:b])

        return {"t": self.t, "excitation": sig(self.excitation), "mtu_length": sig(self.mtu_length),
                "initial_activation": init(self.initial_activation), "initial_fiber_length": init(self.initial_fiber_length),
                "rtol": self.rtol, "atol": self.atol, "h_max": self.h_max, "max_steps": self.max_steps}

    def digest(self) -> str:
        """A hash of everything that decides the results (recorded in a store)."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.t, dtype="<f8").tobytes())
        for s in (self.excitation, self.mtu_length):
            h.update(s.kind.encode())
            h.update(b"-" if s.times is None else np.ascontiguousarray(s.times, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(s.coef, dtype="<f8").tobytes())
            h.update(str(s.coef.shape).encode())
        for v in (self.initial_activation, self.initial_fiber_length):
            h.update(b"default" if v is None else np.ascontiguousarray(v, dtype="<f8").tobytes() + str(v.shape).encode())
        h.update(repr((self.rtol, self.atol, self.h_max, self.max_steps)).encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        return (f"Scenario({self.t.size} times in [{self.t[0]:g}, {self.t[-1]:g}] s, excitation {self.excitation!r}, "
                f"mtu_length {self.mtu_length!r}, rtol={self.rtol:g})")


# -- one chunk ---------------------------------------------------------------------------------------------
def _run_chunk(params: BaseParams, part: dict[str, Any], sim_outputs: Sequence[str] | None, outputs: Sequence[str],
               reductions: Sequence[tuple[str, Any]], threads: int | None) -> dict[str, np.ndarray]:
    """Simulate one chunk of sets and reduce it: {variable: array (n,) or (n, T)}. Runs where the work runs."""
    from .simulation import simulate

    n = params.shape[0]
    t = part["t"]
    try:
        result = simulate(params, **part, threads=threads, on_failure="return", outputs=sim_outputs)
        results: list[tuple[np.ndarray, Any]] = [(np.arange(n), result)]
        from ._broadcast import _COLUMNS

        _COLUMNS.pop((id(params), params.shape), None)  # the chunk's columns are not needed again: memory per chunk
    except (ThelenError, ValueError, ArithmeticError) as exc:  # not expected (checked up front): then set by set
        results = []
        for i in range(n):
            try:
                results.append((np.array([i]), simulate(params[i : i + 1], **_one_set(part, i, n), threads=threads,
                                                        on_failure="return", outputs=sim_outputs)))
            except (ThelenError, ValueError, ArithmeticError) as exc_i:
                results.append((np.array([i]), f"error: {exc_i or exc}"))
    out: dict[str, np.ndarray] = {
        "success": np.zeros(n, dtype=bool),
        "status": np.empty(n, dtype=object),
        **{k: np.zeros(n, dtype=np.int64) for k in STATS},
        **{name: np.full(n, np.nan) for name, _ in reductions},
        **{k: np.full((n, t.size), np.nan) for k in outputs},
    }
    for idx, r in results:
        if isinstance(r, str):
            out["status"][idx] = r
            continue
        ok = np.array([s == "success" for s in r.status])
        out["success"][idx] = ok
        out["status"][idx] = np.array(r.status, dtype=object)
        for k in STATS:
            out[k][idx] = r.stats[k]
        for name, fn in reductions:
            if isinstance(fn, str):
                v = np.asarray(REDUCTIONS[fn][0](r, t), dtype=np.float64)
                v = np.where(ok, v, np.nan)
            else:
                v = np.asarray(fn(r), dtype=np.float64)
                if v.shape != (idx.size,):
                    raise _bad("reduce", f"reduce[{name!r}]: returned shape {v.shape} for {idx.size} sets, expected ({idx.size},)")
            out[name][idx] = v
        for k in outputs:
            out[k][idx] = getattr(r, k)
    out["status"] = out["status"].astype(str)
    return out


def _one_set(part: dict[str, Any], i: int, n: int) -> dict[str, Any]:
    """simulate()'s arguments for set i of a chunk of n (per-set signals and initial values picked)."""
    one = dict(part)
    for k in ("excitation", "mtu_length"):
        s = part[k]
        if s.n_muscles is not None:
            one[k] = Signal(s.kind, s.times, s.values[i : i + 1], s.coef[i : i + 1])
    for k in ("initial_activation", "initial_fiber_length"):
        v = part[k]
        if v is not None and v.ndim == 1 and v.size == n:
            one[k] = v[i : i + 1]
    return one


# -- arguments ------------------------------------------------------------------------------------------
def _as_sets(params: Any, base: BaseParams | None) -> BaseParams:
    if isinstance(params, BaseParams):
        if base is not None:
            raise _bad("base", "base: only for a table of parameters (a dict or DataFrame), not with a MuscleParams")
        p = params
    else:
        if base is None:
            base = MuscleParams()
        if not isinstance(base, BaseParams) or base.shape != ():
            raise _bad("base", f"base: expected a MuscleParams or MuscleParams4 of one muscle, got {base!r}")
        if hasattr(params, "to_dict") and hasattr(params, "columns"):  # a pandas DataFrame
            params = {str(c): np.asarray(params[c].to_numpy(), dtype=np.float64) for c in params.columns}
        if not isinstance(params, Mapping):
            raise _bad("params", f"params: expected a MuscleParams / MuscleParams4 of N sets, a dict of arrays or a DataFrame, "
                             f"got {type(params).__name__}")
        type(base)._unknown(params)
        p = base.replace(**dict(params))
    if len(p.shape) != 1 or p.shape[0] < 1:
        raise _bad("params", f"params: expected N >= 1 parameter sets (fields of shape (N,)), got shape {p.shape}")
    return p


def _reductions(reduce: Any, outputs: Sequence[str], fields: Sequence[str]) -> list[tuple[str, Any]]:
    if reduce is None:
        reduce = DEFAULT_REDUCE
    if isinstance(reduce, str):
        reduce = [reduce]
    items: list[tuple[str, Any]]
    if isinstance(reduce, Mapping):
        items = list(reduce.items())
    else:
        items = [(r, r) for r in reduce]
    taken = {"success", "status", "sample", "time", "chunk_done", *STATS, *outputs, *fields}
    seen: set[str] = set()
    for name, fn in items:
        if not isinstance(name, str) or not name.isidentifier():
            raise _bad("reduce", f"reduce: summary names must be identifiers, got {name!r}")
        if name in taken or name in seen:
            raise _bad("reduce", f"reduce: the name {name!r} is taken (by a parameter, an output, the status or the statistics, or twice)")
        seen.add(name)
        if isinstance(fn, str):
            if fn not in REDUCTIONS:
                raise _bad("reduce", f"reduce: unknown summary {fn!r}; the built-in ones are {', '.join(REDUCTIONS)}, "
                                 "or give a function: reduce={'name': fn}")
        elif not callable(fn):
            raise _bad("reduce", f"reduce[{name!r}]: expected a built-in summary's name or a function of the result, got {fn!r}")
    return items


def _outputs(outputs: Any, formulation: str) -> tuple[str, ...]:
    from .simulation import SIM_OUTPUTS_OF

    if outputs is None:
        return ()
    if isinstance(outputs, str):
        outputs = [outputs]
    outputs = tuple(outputs)
    allowed = SIM_OUTPUTS_OF[formulation]
    unknown = [k for k in outputs if k not in allowed]
    if unknown:
        raise _bad("outputs", f"outputs: {unknown} are not quantities of a {formulation} simulation; they are {', '.join(allowed)}")
    return tuple(dict.fromkeys(outputs))


def _chunk_size(chunk: Any) -> int:
    if not (isinstance(chunk, (int, np.integer)) and not isinstance(chunk, bool) and 1 <= chunk <= 10**9):
        raise _bad("chunk", f"chunk: the number of sets per chunk must be an integer >= 1, got {chunk!r}")
    return int(chunk)


def _digests(p: BaseParams, scenario: Scenario, outputs: Sequence[str], reductions: Sequence[tuple[str, Any]]) -> dict[str, str]:
    h = hashlib.sha256(p.formulation.encode() + repr(p.shape).encode())
    for k in p.FIELDS:
        v = p._values[k]
        h.update(k.encode())
        if v.ndim == 0 or (v == v.flat[0]).all():  # one value for all sets, however it was given
            h.update(np.float64(v.flat[0]).astype("<f8").tobytes())
        else:
            h.update(np.ascontiguousarray(v, dtype="<f8").tobytes())
    return {
        "parameters": h.hexdigest(),
        "scenario": scenario.digest(),
        "outputs": hashlib.sha256(repr(tuple(outputs)).encode()).hexdigest(),
        "summaries": hashlib.sha256(repr([n for n, _ in reductions]).encode()).hexdigest(),
    }


# -- the dataset ------------------------------------------------------------------------------------------
def _varied(p: BaseParams) -> list[str]:
    return [k for k in p.FIELDS if p._values[k].ndim and not (p._values[k] == p._values[k].flat[0]).all()]


def _coords(p: BaseParams, t: np.ndarray, outputs: Sequence[str], copy: bool = True) -> dict[str, Any]:
    """The coordinates: sample, time (with trajectories) and every parameter field along sample (copies, or
    read-only broadcast views for writing a store: a field shared by all sets then takes no memory)."""
    coords: dict[str, Any] = {"sample": np.arange(p.shape[0])}
    if outputs:
        coords["time"] = t
    for k in p.FIELDS:
        v = np.broadcast_to(np.asarray(p._values[k], dtype=np.float64), p.shape)
        coords[k] = ("sample", np.array(v) if copy else v)
    return coords


def _attrs(p: BaseParams, scenario: Scenario, reductions, digests: dict[str, str]) -> dict[str, Any]:
    from . import __version__

    units = {name: REDUCTIONS[fn][2] for name, fn in reductions if isinstance(fn, str)}
    return {
        "thelen_version": __version__,
        "formulation": p.formulation,
        "varied": _varied(p),
        "summaries": [n for n, _ in reductions],
        "summary_units": units,
        "scenario": repr(scenario),
        **{f"digest_{k}": v for k, v in digests.items()},
    }


def _variables(n: int, t: np.ndarray, outputs, reductions) -> dict[str, tuple[tuple[str, ...], Any]]:
    """Each data variable's dims and dtype."""
    v: dict[str, tuple[tuple[str, ...], Any]] = {"success": (("sample",), bool), "status": (("sample",), str)}
    for name, _ in reductions:
        v[name] = (("sample",), np.float64)
    for k in STATS:
        v[k] = (("sample",), np.int64)
    for k in outputs:
        v[k] = (("sample", "time"), np.float64)
    return v


def _in_memory(p, t, outputs, reductions, attrs, parts: list[tuple[int, dict[str, np.ndarray]]]):
    xr = _need("xarray", "thelen.sweep (its result is an xarray.Dataset)")
    parts = sorted(parts, key=lambda x: x[0])
    data = {}
    for name, (dims, _) in _variables(p.shape[0], t, outputs, reductions).items():
        data[name] = (dims, np.concatenate([d[name] for _, d in parts]))
    return xr.Dataset(data, coords=_coords(p, t, outputs), attrs=attrs)


# -- the store -------------------------------------------------------------------------------------------
def _store_paths(store: Any) -> tuple[Path, Path]:
    if not isinstance(store, (str, os.PathLike)):
        raise _bad("store", f"store: expected the path of a Zarr store (a directory, e.g. 'sweep.zarr'), got {type(store).__name__}")
    final = Path(store)
    if not final.name:
        raise _bad("store", f"store: expected the path of a Zarr store, got {store!r}")
    return final, final.with_name(final.name + ".partial")


def open_store(path: Any):
    """Open a sweep's Zarr store as an ``xarray.Dataset`` (lazily).

    A complete store gives the same Dataset as the sweep that wrote it; a
    ``.partial`` one also has ``chunk_done`` (which chunks are written)."""
    xr = _need("xarray", "reading a sweep store")
    _need("zarr", "reading a sweep store")
    p = Path(path)
    if not p.is_dir():
        raise SweepError(f"store {p}: no such Zarr store (a directory)")
    try:
        ds = xr.open_zarr(p, consolidated=False)
    except Exception as exc:  # zarr and xarray raise many kinds
        raise SweepError(f"store {p}: not a readable Zarr store of a sweep: {type(exc).__name__}: {exc}") from None
    if "chunk_done" not in ds or "digest_parameters" not in ds.attrs:
        raise SweepError(f"store {p}: a Zarr store, but not one of a thelen sweep")
    if not p.name.endswith(".partial"):
        ds = ds.drop_vars("chunk_done")
    return ds


def _check_belongs(path: Path, ds, digests: dict[str, str]) -> None:
    differ = [k for k, v in digests.items() if ds.attrs.get(f"digest_{k}") != v]
    if differ:
        raise SweepError(f"store {path} belongs to a different sweep: its recorded {', '.join(differ)} differ from this one's; "
                         "use another store path, or delete it to start over")


def _create_store(path: Path, p, t, outputs, reductions, attrs, chunk: int, n_chunks: int) -> None:
    xr = _need("xarray", "thelen.sweep with store=")
    _need("zarr", "thelen.sweep with store=")
    da = _need("dask.array", "thelen.sweep with store=")
    n = p.shape[0]
    data: dict[str, Any] = {}
    encoding: dict[str, Any] = {}
    for name, (dims, dtype) in _variables(n, t, outputs, reductions).items():
        shape = (n,) if dims == ("sample",) else (n, t.size)
        chunks = (chunk,) if dims == ("sample",) else (chunk, t.size)
        if dtype is str:
            data[name] = (dims, np.full(n, "", dtype=_TEXT))
        elif dtype is bool:
            data[name] = (dims, da.zeros(shape, dtype=bool, chunks=chunks))
        elif dtype is np.int64:
            data[name] = (dims, da.zeros(shape, dtype=np.int64, chunks=chunks))
        else:
            data[name] = (dims, da.full(shape, np.nan, chunks=chunks))
        encoding[name] = {"chunks": chunks}
    data["chunk_done"] = (("chunk",), np.zeros(n_chunks, dtype=bool), {"sets_per_chunk": int(chunk)})
    encoding["chunk_done"] = {"chunks": (1,)}
    ds = xr.Dataset(data, coords=_coords(p, t, outputs, copy=False), attrs=attrs)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        ds.to_zarr(tmp, mode="w-", compute=False, encoding=encoding, consolidated=False)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


class _StoreWriter:
    """Writes chunks into a store created by _create_store: each chunk's variables, then its chunk_done flag."""

    def __init__(self, path: Path, variables) -> None:
        import zarr

        self.group: Any = zarr.open_group(str(path), mode="r+")
        self.arrays: dict[str, Any] = {name: self.group[name] for name in variables}
        self.done: Any = self.group["chunk_done"]

    def write(self, i: int, a: int, b: int, out: dict[str, np.ndarray]) -> None:
        for name, arr in self.arrays.items():
            v = out[name]
            arr[a:b] = v.astype(_TEXT) if name == "status" else v
        self.done[i] = True


# -- progress ----------------------------------------------------------------------------------------
class _Progress:
    def __init__(self, show: bool, total: int, done: int, n_sets: int, label: str) -> None:
        self.show, self.total, self.done, self.n_sets, self.label = show, total, done, n_sets, label
        self.start = time.perf_counter()
        self.first = done
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def step(self) -> None:
        self.done += 1
        if not self.show:
            return
        now = time.perf_counter()
        if not self.tty and now - self.last < 5.0 and self.done < self.total:
            return
        self.last = now
        el = now - self.start
        rate = (self.done - self.first) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        line = f"{self.label}: {self.done}/{self.total} chunks, {el:.0f} s" + (f", ~{eta:.0f} s left" if math.isfinite(eta) else "")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)
        if self.tty and self.done == self.total:
            print(file=sys.stderr)


# -- the sweep -----------------------------------------------------------------------------------------
def sweep(
    params: Any,
    scenario: Scenario,
    outputs: Sequence[str] | None = None,
    reduce: Any = None,
    client: Any = None,
    chunk: int = 1000,
    store: Any = None,
    *,
    scheduler: str | None = None,
    base: BaseParams | None = None,
    threads: int | None = None,
    progress: bool = False,
):
    """Simulate every parameter set of ``params`` through ``scenario``; per-set summaries as an ``xarray.Dataset``.

    Parameters
    ----------
    params : MuscleParams / MuscleParams4 of N sets, a dict of arrays, or a pandas DataFrame
        The parameter sets (``thelen.sampling`` makes them). A dict or a
        DataFrame names fields of ``base`` (default ``MuscleParams()``,
        opensim2; give a ``MuscleParams4`` for opensim4); the other fields
        are ``base``'s.
    scenario : Scenario
        Output times, signals, initial state and tolerances.
    outputs : sequence of str, optional
        Quantities whose trajectories to keep (dims ``sample``, ``time``);
        default none.
    reduce : sequence of names, or mapping name -> name or function, optional
        The per-set summaries (module docstring); default ``DEFAULT_REDUCE``.
    client : dask.distributed.Client, optional
        Run the chunks on this Dask cluster; default: in this process.
    chunk : int
        Sets per chunk (one lockstep batch each; up to two chunks per core or
        Dask worker thread are in flight; memory per chunk is about
        chunk x output times x 3 x 8 bytes, plus the kept trajectories).
    store : path, optional
        A Zarr store to write chunk by chunk (resumable); the result is
        then read from it (lazily).
    scheduler : str, optional
        A Dask scheduler's address (``"tcp://host:8786"``) instead of ``client``.
    threads : int, optional
        In-process: how many chunks run at a time, each on one thread
        (default: all cores).
    progress : bool
        Show a progress line on stderr.

    Returns
    -------
    xarray.Dataset
        ``success``, ``status``, the summaries and ``STATS`` along
        ``sample``, the ``outputs`` along ``sample`` and ``time``; the
        parameter fields as coordinates along ``sample``; attributes
        ``formulation``, ``varied`` (the fields that differ between sets),
        ``summaries`` and the sweep's digests.

    >>> import numpy as np, thelen
    >>> sets = thelen.sampling.uniform(thelen.MuscleParams(), {"optimal_fiber_length": "±10%"}, 6, rng=0)
    >>> sc = thelen.Scenario(np.linspace(0, 0.1, 11), excitation=0.5, mtu_length=0.3)
    >>> ds = thelen.sweep(sets, sc, chunk=4)
    >>> ds.sizes["sample"], bool(ds.success.all()), ds.attrs["varied"]
    (6, True, ['optimal_fiber_length'])
    """
    p = _as_sets(params, base)
    if not isinstance(scenario, Scenario):
        raise _bad("scenario", f"scenario: expected a thelen.Scenario, got {type(scenario).__name__}")
    n = p.shape[0]
    scenario.check(n, p.formulation)
    outputs_t = _outputs(outputs, p.formulation)
    reductions = _reductions(reduce, outputs_t, p.FIELDS)
    chunk = _chunk_size(chunk)
    threads = check_threads(threads)
    if not isinstance(progress, (bool, np.bool_)):
        raise _bad("progress", f"progress must be True or False, got {progress!r}")
    if client is not None and scheduler is not None:
        raise _bad("client", "give client= or scheduler=, not both")
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.strip()):
        raise _bad("scheduler", f"scheduler: expected a Dask scheduler address such as 'tcp://host:8786', got {scheduler!r}")
    if client is not None and not (hasattr(client, "submit") and hasattr(client, "nthreads")):
        raise _bad("client", f"client: expected a dask.distributed.Client, got {type(client).__name__}")
    _need("xarray", "thelen.sweep (its result is an xarray.Dataset)")
    if client is not None or scheduler is not None:
        _need("distributed", "thelen.sweep on a Dask cluster")
    t = scenario.t
    users = any(not isinstance(fn, str) for _, fn in reductions)
    if users:
        sim_outputs = None  # a user function gets every quantity
    else:
        need = {q for _, fn in reductions for q in REDUCTIONS[fn][1]} | set(outputs_t)
        sim_outputs = sorted(need) if need else ["tendon_force"]
    digests = _digests(p, scenario, outputs_t, reductions)

    # the store: refuse one of another sweep, return a complete one, resume a partial one
    done = set()
    final = partial = None
    if store is not None:
        _need("zarr", "thelen.sweep with store=")
        _need("dask.array", "thelen.sweep with store=")
        final, partial = _store_paths(store)
        if final.exists():
            ds = open_store(final)
            _check_belongs(final, ds, digests)
            return ds
        if partial.exists():
            ds = open_store(partial)
            _check_belongs(partial, ds, digests)
            chunk = int(ds["chunk_done"].attrs["sets_per_chunk"])
            done = {int(i) for i in np.flatnonzero(ds["chunk_done"].values)}
            ds.close()
        elif not final.parent.is_dir():
            raise _bad("store", f"store: the folder {final.parent} does not exist")
    else:
        check_result_size(n * (len(reductions) + 7 + len(outputs_t) * t.size), f"sweep ({n} sets)")
    n_chunks = math.ceil(n / chunk)
    attrs = _attrs(p, scenario, reductions, digests)
    variables = _variables(n, t, outputs_t, reductions)
    if partial is not None and not partial.exists():
        _create_store(partial, p, t, outputs_t, reductions, attrs, chunk, n_chunks)
    pending = [i for i in range(n_chunks) if i not in done]
    bounds = {i: (i * chunk, min(n, (i + 1) * chunk)) for i in range(n_chunks)}
    parts: list[tuple[int, dict[str, np.ndarray]]] = []

    writer = _StoreWriter(partial, variables) if partial is not None else None

    def finish(i: int, out: dict[str, np.ndarray]) -> None:
        a, b = bounds[i]
        if writer is not None:
            writer.write(i, a, b, out)
        else:
            parts.append((i, out))
        bar.step()

    def payload(i: int) -> tuple[Any, ...]:
        a, b = bounds[i]
        return p[a:b], scenario.part(a, b), sim_outputs, outputs_t, reductions

    engine = "in-process" if client is None and scheduler is None else "dask"
    bar = _Progress(progress, n_chunks, len(done), n, f"thelen sweep ({engine}, {n} sets)")
    if engine == "in-process":
        _in_process(pending, payload, finish, threads if threads is not None else (os.cpu_count() or 1))
    else:
        own = None
        if scheduler is not None:
            from distributed import Client

            try:
                own = client = Client(scheduler, timeout="30s")
            except Exception as exc:  # distributed raises OSError, TimeoutError, ValueError (a bad address)...
                raise OSError(f"scheduler {scheduler}: cannot connect: {type(exc).__name__}: {exc}") from None
        try:
            _on_dask(client, pending, payload, finish)
        finally:
            if own is not None:
                own.close()

    if partial is None:
        return _in_memory(p, t, outputs_t, reductions, attrs, parts)
    assert final is not None
    os.replace(partial, final)
    return open_store(final)


def _in_process(pending: list[int], payload: Callable, finish: Callable, workers: int) -> None:
    """Run the chunks in this process, ``workers`` at a time, each on one thread (as a Dask worker thread runs
    one): a pool that takes the next chunk as soon as one ends keeps every core busy on a machine shared with
    other work, where one batch split evenly over the threads waits for its slowest thread. Results are
    written (``finish``) here, in the calling thread, as they come."""
    if workers == 1:
        for i in pending:
            pi, part_i, so, ot, red = payload(i)
            finish(i, _run_chunk(pi, part_i, so, ot, red, 1))
        return
    from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

    todo = iter(pending)
    running: dict[Future, int] = {}
    pool = ThreadPoolExecutor(workers, thread_name_prefix="thelen-sweep")

    def submit() -> None:
        i = next(todo, None)
        if i is not None:
            pi, part_i, so, ot, red = payload(i)
            running[pool.submit(_run_chunk, pi, part_i, so, ot, red, 1)] = i

    try:
        for _ in range(2 * workers):  # a chunk waiting behind each running one, no more: memory per chunk
            submit()
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=running.__getitem__):
                i = running.pop(fut)
                out = fut.result()
                submit()
                finish(i, out)
    except BaseException:
        # an error or Ctrl-C: no new chunk starts, the running ones end (a chunk's time at most) and those
        # that ended well are written, so that a resumed sweep computes none of them again
        pool.shutdown(wait=True, cancel_futures=True)
        for fut, i in sorted(running.items(), key=lambda x: x[1]):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                finish(i, fut.result())
        raise
    pool.shutdown(wait=True)


def _on_dask(client, pending: list[int], payload: Callable, finish: Callable) -> None:
    """Submit the chunks with a bounded window (a few per worker thread); write each result as it comes."""
    from distributed import as_completed

    slots = max(2, 2 * sum(client.nthreads().values()))
    token = uuid.uuid4().hex[:12]
    todo = iter(pending)
    key_of = {}

    def submit(i):
        fut = client.submit(_run_chunk, *payload(i), 1, key=f"thelen-sweep-{token}-{i}", pure=False)
        key_of[fut.key] = i
        return fut

    first = [submit(i) for _, i in zip(range(slots), todo)]
    queue = as_completed(first)
    try:
        for fut in queue:
            i = key_of.pop(fut.key)
            out = fut.result()
            fut.release()
            nxt = next(todo, None)
            if nxt is not None:
                queue.add(submit(nxt))
            finish(i, out)
    except BaseException:
        for fut in list(queue.futures):
            fut.cancel()
        raise
