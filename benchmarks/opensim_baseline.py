"""OpenSim 4.6 baseline timings for the Thelen 2003 (``Thelen2003Muscle_Deprecated``) muscle.

Run: ``PYTHONPATH=python:tests python benchmarks/opensim_baseline.py``.
Prints (best of ``--repeat`` runs, from Python, CPU only):

* per-state evaluation through :class:`opensim_harness.OsimMuscle` (us/state:
  set the state, override the control, realize Acceleration, read three values);
* a 1 s forward simulation of one muscle (sine muscle-tendon length, linear
  excitation, 101 output times) at accuracies 1e-6, 1e-8 and 1e-10,
  RK-Merson: wall time of the integration only, and the steps taken;
* ``equilibrateMuscles`` per call.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import opensim_harness as H


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if not H.AVAILABLE:
        raise SystemExit("opensim is not importable")

    res = {"opensim": H.OPENSIM_VERSION}
    res["evaluate_us_per_state"] = H.OsimMuscle().time_per_state(n=5000, repeat=args.repeat)
    t_out = np.linspace(0.0, 1.0, 101)
    for acc in (1e-6, 1e-8, 1e-10):
        runs = [
            H.simulate({}, t_out, ("linear", [0.0, 1.0], [0.1, 0.9]), ("sine", 0.01, 4 * np.pi, 0.0, 0.305), 0.1, 0.1,
                       accuracy=acc, count_steps=(i == 0))
            for i in range(args.repeat)
        ]
        res[f"simulate_1s_acc{acc:g}_ms"] = min(r["wall_time"] for r in runs) * 1e3
        res[f"simulate_1s_acc{acc:g}_steps"] = runs[0]["steps_taken"]
    res["equilibrium_us_per_call"] = H.equilibrium({}, 0.5, 0.305, repeat=max(args.repeat, 20))["time_per_call"] * 1e6
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:32s} {v:.3f}" if isinstance(v, float) else f"{k:32s} {v}")


if __name__ == "__main__":
    main()
