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

import math
import os
from typing import Any, Sequence

import numpy as np

from ._broadcast import check_result_size, check_threads
from .params import BaseParams
from .scenario import Scenario
from .sweep_args import _as_sets, _bad, _chunk_size, _need, _outputs
from .sweep_dataset import _attrs, _in_memory, _variables
from .sweep_engines import _in_process, _on_dask, _Progress
from .sweep_store import _check_belongs, _create_store, _digests, _store_paths, _StoreWriter, open_store
from .sweep_summaries import DEFAULT_REDUCE, REDUCTIONS, STATS, _reductions

__all__ = ["sweep", "Scenario", "REDUCTIONS", "DEFAULT_REDUCE", "STATS", "open_store"]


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
    params : MuscleParams / MuscleParams4 / MuscleParams3 / MuscleParams30 of N sets, a dict of arrays, or a pandas DataFrame
        The parameter sets (``thelen.sampling`` makes them). A dict or a
        DataFrame names fields of ``base`` (default ``MuscleParams()``,
        opensim2; give a ``MuscleParams4`` for opensim4, a ``MuscleParams3``
        or ``MuscleParams30`` for OpenSim 3.x's); the other fields are
        ``base``'s.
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
