"""Parameter sweeps: 100,000 sets x 1 s, in-process and on a Dask LocalCluster of 2 worker processes.

Run (from the repository root)::

    .venv/bin/python benchmarks/bench_sweep.py [--sets 100000] [--chunk 1000] [--quick]

Work: the gait2392 soleus (opensim2), ``optimal_fiber_length`` +-10%,
``tendon_slack_length`` +-5%, ``max_isometric_force`` +-20% on a Latin
hypercube (``thelen.sampling.latin_hypercube``, rng=0); each set simulated for
1 s (the demo's excitation pulses and 2 Hz sine muscle-tendon length, rtol
1e-8, 101 output times) and reduced to the default summaries (peak tendon
force and its time, impulse, mean fiber length, status, solver statistics).

1. Throughput, muscle-seconds per second of wall time: the in-process engine
   (all cores, chunk after chunk) and ``LocalCluster(n_workers=2,
   processes=True, threads_per_worker=1)`` (the cluster started before the
   clock), and the overhead of Dask against in-process: t_dask / t_inproc - 1
   (target: within 20%). Both results are checked identical. The two engines run alternately,
   ``--repeat`` times each (the best of each counts), so that a machine
   busy with other work slows both alike. The CPU time of each (in-process:
   this process; Dask: the workers' processes plus this one, which runs the
   client and the scheduler) is printed too: on a shared machine it shows
   the work Dask adds better than the wall time does.
2. Memory bounded by the chunk size, not the number of sets: peak traced
   memory (``tracemalloc``: NumPy's arrays and Python's objects; the Rust
   core's own buffers are per chunk as well) of a sweep written to a Zarr
   store, for N/5 and N sets at the same chunk, and for N/5 sets at a chunk
   4 times smaller.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

import numpy as np  # noqa: E402

import thelen  # noqa: E402
from thelen import sampling  # noqa: E402
from thelen.demo import DEMO_EXCITATION_NODES, DEMO_MTU, DEMO_PARAMS  # noqa: E402


def inputs(n: int):
    base = thelen.MuscleParams(**DEMO_PARAMS)
    sets = sampling.latin_hypercube(base, {"optimal_fiber_length": "±10%", "tendon_slack_length": "±5%",
                                           "max_isometric_force": "±20%"}, n, rng=0)
    tk = np.linspace(0.0, 1.0, DEMO_MTU["samples"])
    mtu = thelen.Signal.cubic(tk, DEMO_MTU["mean"] - DEMO_MTU["amplitude"] * np.cos(2 * np.pi * DEMO_MTU["frequency"] * tk))
    scenario = thelen.Scenario(np.linspace(0.0, 1.0, 101), thelen.Signal.steps(*DEMO_EXCITATION_NODES), mtu, rtol=1e-8)
    return sets, scenario


def traced_peak(fn) -> tuple[float, object]:
    tracemalloc.start()
    tracemalloc.reset_peak()
    try:
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", type=int, default=100_000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each engine, alternated (the best counts)")
    ap.add_argument("--quick", action="store_true", help="10,000 sets")
    a = ap.parse_args()
    n = 10_000 if a.quick else a.sets
    import xarray as xr
    from distributed import Client, LocalCluster

    sets, sc = inputs(n)
    print(f"# thelen.sweep: {n} sets x 1 s (gait2392 soleus, 3 parameters on a Latin hypercube), chunk {a.chunk}, "
          f"{os.cpu_count()} cores")
    thelen.sweep(sets[:200], sc, chunk=100)  # warm up (thread pool, imports)

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as client:
        thelen.sweep(sets[:200], sc, chunk=100, client=client)  # warm up the workers (imports)
        t_in, t_dask, c_in, c_dask = [], [], [], []

        def worker_cpu() -> float:
            return sum(client.run(time.process_time).values())

        for _ in range(a.repeat):  # alternated, so that a busy machine slows both alike; the best of each
            t0, c0 = time.perf_counter(), time.process_time()
            ref = thelen.sweep(sets, sc, chunk=a.chunk)
            t_in.append(time.perf_counter() - t0)
            c_in.append(time.process_time() - c0)
            t0, c0, w0 = time.perf_counter(), time.process_time(), worker_cpu()
            ds = thelen.sweep(sets, sc, chunk=a.chunk, client=client)
            t_dask.append(time.perf_counter() - t0)
            c_dask.append(time.process_time() - c0 + worker_cpu() - w0)  # this process (client, scheduler) + workers
    t_in, t_dask, c_in, c_dask = min(t_in), min(t_dask), min(c_in), min(c_dask)
    same = ds.identical(ref)
    print(f"in-process (all cores):     {t_in:8.2f} s  {n / t_in:9.0f} muscle-s/s   CPU {c_in:7.2f} s   "
          f"({int(ref.success.sum())} succeeded)")
    print(f"LocalCluster(2 x 1 thread): {t_dask:8.2f} s  {n / t_dask:9.0f} muscle-s/s   CPU {c_dask:7.2f} s   "
          f"identical to in-process: {same}")
    over = t_dask / t_in - 1
    print(f"Dask overhead, wall time: {100 * over:+.1f}% (best of {a.repeat} each; target within 20%: "
          f"{'met' if over <= 0.2 else 'NOT met'}); CPU time (workers + client + scheduler against in-process): "
          f"{100 * (c_dask / c_in - 1):+.1f}%")

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        thelen.sweep(inputs(2 * a.chunk)[0], sc, chunk=a.chunk, store=tmp / "warm.zarr")  # imports, first allocations
        rows = []
        for m, chunk in ((n // 5, a.chunk), (n, a.chunk), (n // 5, a.chunk // 4)):
            s_m, _ = inputs(m)
            store = tmp / f"s{m}_{chunk}.zarr"
            t0 = time.perf_counter()
            peak, _ = traced_peak(lambda s_m=s_m, chunk=chunk, store=store: thelen.sweep(s_m, sc, chunk=chunk, store=store))
            rows.append((m, chunk, peak, time.perf_counter() - t0))
        print("peak traced memory of a sweep to a Zarr store (tracemalloc):")
        for m, chunk, peak, wall in rows:
            print(f"  {m:7d} sets, chunk {chunk:5d}: {peak:7.1f} MiB  ({wall:.1f} s with tracing)")
        print(f"  {n} / {n // 5} sets at the same chunk: x{rows[1][2] / rows[0][2]:.2f} memory; "
              f"chunk {a.chunk} / {a.chunk // 4}: x{rows[0][2] / rows[2][2]:.2f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if not same:
        xr.testing.assert_identical(ds, ref)


if __name__ == "__main__":
    main()
