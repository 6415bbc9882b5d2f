"""The workflow layer: what load_trial, batches (for the progress bar) and the output formats cost.

Run (from the repository root, after ``make setup``)::

    .venv/bin/python benchmarks/bench_trial.py [--quick]

Work: the first 54 muscles of gait2392 (opensim4), 60 s of a 1 Hz, 2 %
length sine (a 10 ms table), excitation 0.2, rtol 1e-6; written every 10 ms
(6,001 rows). Printed, each as a ratio against a baseline measured in the
same run (the median of the repeats):

1. load_trial (reading the model and the table, aligning, the equilibrium
   start) against the simulation it prepares;
2. the simulation in up to 8 batches of whole lanes, as ``thelen simulate``
   runs it on a terminal so that the progress bar moves, against one batch;
3. writing the result (all quantities) as ``.csv`` and ``.parquet`` against
   ``.sto``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import thelen
from thelen.io.results import write_result

MODEL = Path(__file__).resolve().parents[1] / "tests" / "data" / "models" / "gait2392_thelen2003muscle.osim"


def best(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats = 3 if args.quick else 7
    m = thelen.io.read_osim(MODEL)
    names = m.names[:54]
    t = np.arange(0, 60.0001, 0.01)
    cols = {}
    for n in names:
        p = m[n]
        base = float(p.tendon_slack_length) + float(p.optimal_fiber_length) * np.cos(float(p.pennation_angle_at_optimal))
        cols[n] = base * (1 + 0.02 * np.sin(2 * np.pi * t))
    with tempfile.TemporaryDirectory() as tmp:
        lengths = Path(tmp) / "lengths.sto"
        thelen.io.write_sto(lengths, (t, cols))
        load = lambda: thelen.io.load_trial(MODEL, 0.2, lengths, muscles=names)  # noqa: E731
        trial = load()
        lanes = 8 * (os.cpu_count() or 1)
        size = -(-len(names) // max(1, min(8, len(names) // lanes)))
        t_load = best(load, repeats)
        t_one = best(lambda: trial.simulate(rtol=1e-6), repeats)
        t_batched = best(lambda: trial.simulate(rtol=1e-6, batch_size=size), repeats)
        r = trial.simulate(rtol=1e-6)
        t_sto = best(lambda: write_result(Path(tmp) / "r.sto", r), max(1, repeats // 2))
        t_csv = best(lambda: write_result(Path(tmp) / "r.csv", r), max(1, repeats // 2))
        try:
            t_pq = best(lambda: write_result(Path(tmp) / "r.parquet", r), max(1, repeats // 2))
        except ImportError:
            t_pq = float("nan")
        mb = (Path(tmp) / "r.sto").stat().st_size / 1e6
    print(f"54 muscles x 60 s, {t.size} output times, rtol 1e-6, {os.cpu_count()} cores")
    print(f"1. load_trial                 {t_load * 1e3:8.1f} ms = {t_load / t_one:.3f} x the simulation ({t_one * 1e3:.1f} ms)")
    print(f"2. simulation in batches of {size:2d} {t_batched * 1e3:8.1f} ms = {t_batched / t_one:.3f} x one batch")
    print(f"3. write .sto ({mb:.0f} MB)         {t_sto * 1e3:8.1f} ms;  .csv {t_csv / t_sto:.3f} x, .parquet {t_pq / t_sto:.3f} x")


if __name__ == "__main__":
    main()
