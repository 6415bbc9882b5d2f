"""What a user feels end to end (issue 19, docs/speed.md): files, figures, startup, frames, inputs.

Run (from the repository root, after ``make setup``)::

    .venv/bin/python benchmarks/bench_user.py [--quick] [--parts 1,2,3,4,5,6,7]

Every row is the new code path against its baseline in the same run (the old
code, kept in ``benchmarks/_old_user.py``), the minimum of the repeats, wall
time, and the CPU time where the wall time is of one thread (this machine is
shared: the CPU seconds say what the code costs, the wall what a user waited).

1. Writing: the 54-muscle gait2354 trial's result, every quantity (522 rows x
   2,377 columns, 21 MB of ``.sto``) and 92 gait2392 muscles: ``.sto``,
   ``.csv`` (the Rust formatter) and ``.parquet`` against the row-by-row
   writer; MB/s.
2. The default outputs of ``thelen simulate``: size of the 8 default
   quantities against ``--outputs all``.
3. Figures: the grid of 54 (the trial) and 92 muscles (gait2392, synthetic
   inputs) and the stacked plot of 6, saved as PNG, against the Axes grid and
   the constrained layout.
4. Startup: ``thelen --help`` and ``import thelen.cli`` (subprocesses) against
   importing what the package imported before (every submodule, numpy).
5. ``to_pandas()`` / ``to_xarray()`` of every output against the simulation
   and against a DataFrame built from a dict of columns.
6. Inputs: ``Signal.cubic`` / ``Signal.linear`` of 100,001 knots and the first
   ``simulate`` of a new signal, ns per knot, against NumPy's checks; 1 s of a
   muscle with 100,001 and 1,001 cubic knots, construction included.
7. The command as a whole: ``thelen simulate`` on the gait2354 trial (and on
   92 gait2392 muscles), without and with ``--plot``, and ``--outputs all``;
   with ``--baseline PYTHONPATH`` also the same commands with an older
   thelen (``git archive COMMIT python | tar -x -C DIR``, then copy
   ``python/thelen/_core.abi3.so`` into ``DIR/python/thelen/``), side by side.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _setup  # noqa: F401  (python/ and tests/ on sys.path)
import numpy as np

import _old_user as old
import thelen
from thelen.io import load_trial, read_osim, write_sto
from thelen.io.results import result_columns, write_result

ROOT = Path(__file__).resolve().parents[1]
TRIAL = ROOT / "tests" / "data" / "gait2354_os3x"
GAIT2392 = ROOT / "tests" / "data" / "models" / "gait2392_thelen2003muscle.osim"
TRIAL_ARGS = [str(TRIAL / "subject01_simbody_adjusted.osim"), "--excitation", str(TRIAL / "subject01_walk1_controls.xml"),
              "--mtu-length", str(TRIAL / "subject01_walk1_CMC_MuscleTendonLength_opensim46.sto"),
              "--mtu-speed", str(TRIAL / "subject01_walk1_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"),
              "--initial-state", str(TRIAL / "subject01_walk1_states.sto")]
THELEN = [sys.executable, "-m", "thelen"]


def timed(fn, repeats: int) -> tuple[float, float]:
    """(min wall s, min CPU s of this process) of fn() over repeats."""
    walls, cpus = [], []
    for _ in range(repeats):
        c, t = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def run(cmd: list[str], repeats: int, python_path: str | None = None) -> float:
    env = {**os.environ, "PYTHONPATH": python_path or str(ROOT / "python")}
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        walls.append(time.perf_counter() - t)
    return min(walls)


def trial_result():
    f = {k: TRIAL_ARGS[i + 1] for i, k in enumerate(TRIAL_ARGS) if k.startswith("--")}
    tr = load_trial(TRIAL_ARGS[0], f["--excitation"], f["--mtu-length"], f["--initial-state"], mtu_speed=f["--mtu-speed"])
    return tr, tr.simulate()


def gait2392_lengths(tmp: Path, rows: int = 348, span: float = 0.86) -> tuple[Path, list[str]]:
    """A 92-muscle trial of the size of issue 19's: a 1.5 Hz, 3 % length sine, ``rows`` rows over ``span`` s."""
    m = read_osim(GAIT2392)
    t = np.linspace(0.0, span, rows)
    cols = {}
    for i, n in enumerate(m.names):
        p = m[n]
        base = float(p.tendon_slack_length) + float(p.optimal_fiber_length) * np.cos(float(p.pennation_angle_at_optimal))
        cols[n] = base * (1 + 0.03 * np.sin(2 * np.pi * 1.5 * t + i))
    path = tmp / "gait2392_lengths.sto"
    write_sto(path, (t, cols))
    return path, m.names


def part_write(res, label: str, tmp: Path, repeats: int) -> None:
    cols = result_columns(res)
    rows = np.column_stack([np.asarray(res.t), *cols.values()])
    header = ["x", "endheader", "\t".join(["time", *cols])]
    w_old, c_old = timed(lambda: old.write_text(tmp / "old.sto", header, rows), max(1, repeats // 2))
    w_new, c_new = timed(lambda: write_result(tmp / "new.sto", res), repeats)
    mb = (tmp / "new.sto").stat().st_size / 1e6
    w_csv, _ = timed(lambda: write_result(tmp / "new.csv", res), repeats)
    w_csv_old, _ = timed(lambda: old.write_text(tmp / "old.csv", [",".join(["time", *cols])], rows, sep=","),
                         max(1, repeats // 2))
    try:
        w_pq, _ = timed(lambda: write_result(tmp / "new.parquet", res), repeats)
    except ImportError:
        w_pq = float("nan")
    print(f"  {label}: {rows.shape[0]} rows x {rows.shape[1]} columns, {mb:.1f} MB of .sto")
    print(f"    .sto  new {w_new * 1e3:7.1f} ms = {mb / w_new:6.0f} MB/s wall ({mb / c_new:6.0f} MB/s per CPU s);"
          f"  old {w_old * 1e3:7.1f} ms = {mb / w_old:5.0f} MB/s wall ({mb / c_old:4.0f} per CPU s);  {w_old / w_new:5.1f}x")
    print(f"    .csv  new {w_csv * 1e3:7.1f} ms;  old {w_csv_old * 1e3:7.1f} ms;  {w_csv_old / w_csv:5.1f}x")
    print(f"    .parquet  {w_pq * 1e3:7.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", default="1,2,3,4,5,6,7")
    ap.add_argument("--baseline", metavar="PYTHONPATH",
                    help="7.: also run the command with the thelen package found there (an export of an older commit's "
                         "python/ folder with this build's _core.abi3.so copied in), side by side")
    args = ap.parse_args()
    parts = {int(p) for p in args.parts.split(",")}
    repeats = 2 if args.quick else 5
    print(f"bench_user: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    trial, res = trial_result()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        lengths92, names92 = gait2392_lengths(tmp)
        tr92 = load_trial(GAIT2392, 0.2, lengths92)
        res92 = tr92.simulate()
        if 1 in parts:
            print("1. writing every quantity")
            part_write(res, "gait2354 trial, 54 muscles", tmp, repeats)
            part_write(res92, "gait2392, 92 muscles", tmp, repeats)
        if 2 in parts:
            from thelen.cli import DEFAULT_OUTPUTS

            a = sum(v.nbytes for v in result_columns(res).values())
            d = sum(v.nbytes for v in result_columns(res, outputs=list(DEFAULT_OUTPUTS)).values())
            print(f"2. default outputs: {len(DEFAULT_OUTPUTS)} quantities per muscle = {d / a:.3f} of --outputs all "
                  f"({len(result_columns(res)) // len(res.names)} quantities)")
        if 3 in parts:
            part_plots(trial, res, tr92, res92, tmp, repeats, args.quick)
        if 4 in parts:
            part_startup(repeats)
        if 5 in parts:
            part_frames(trial, res, repeats)
        if 6 in parts:
            part_signals(repeats)
        if 7 in parts:
            part_command(tmp, lengths92, max(1, repeats // 2), args.baseline)


def part_plots(trial, res, tr92, res92, tmp: Path, repeats: int, quick: bool) -> None:
    from thelen.plot import plot_simulation

    print("3. figures (PNG)")
    r = max(1, repeats // 2)
    for label, tr, rs in (("54 muscles (gait2354 trial)", trial, res), ("92 muscles (gait2392)", tr92, res92)):
        _grid_row(label, tr, rs, tmp, r, baseline=not (quick and len(tr.names) > 60))  # --quick: 92's old grid left out
    six = trial.names[:6]
    tr6 = load_trial(TRIAL_ARGS[0], TRIAL_ARGS[2], TRIAL_ARGS[4], TRIAL_ARGS[8], mtu_speed=TRIAL_ARGS[6], muscles=six)
    r6 = tr6.simulate()
    w_new, _ = timed(lambda: plot_simulation(r6, six, tmp / "six.png", title="x"), repeats)

    def before6():
        fig = old.simulation_stacked(np.asarray(r6.t), old.plot_data(r6), six, [], "x")
        fig.savefig(tmp / "six_old.png", dpi=120)

    w_old, _ = timed(before6, r)
    print(f"  stacked, 6 muscles: new {w_new:6.2f} s, old {w_old:6.2f} s, {w_old / w_new:5.1f}x")


def _grid_row(label: str, tr, rs, tmp: Path, r: int, baseline: bool = True) -> None:
    from thelen.plot import plot_simulation

    plot_simulation(rs, tr.names, tmp / "warm.png")  # fonts and caches, once
    w_new, _ = timed(lambda: plot_simulation(rs, tr.names, tmp / "new.png", title="x"), r)
    t = np.asarray(rs.t)

    def before():
        fig = old.simulation_grid(t, old.plot_data(rs), tr.names, [], "x")
        fig.savefig(tmp / "old.png", dpi=120)

    if not baseline:
        print(f"  grid of {label}: new {w_new:6.2f} s (the old grid: without --quick)")
        return
    w_old, _ = timed(before, 1)
    print(f"  grid of {label}: new {w_new:6.2f} s, old {w_old:6.2f} s, {w_old / w_new:5.1f}x")


def part_startup(repeats: int) -> None:
    print("4. startup (subprocesses, wall)")
    eager = ("import thelen, thelen.cli, thelen.io, thelen.params, thelen.signal, thelen.model, thelen.simulation, "
             "thelen.compare, thelen.muscles, thelen.fit, thelen.sampling, thelen.sweep, thelen.curves, thelen.reference, "
             "thelen.demo")
    floor = run([sys.executable, "-c", "import click"], repeats)
    t_help = run([*THELEN, "--help"], repeats)
    t_cli = run([sys.executable, "-c", "import thelen.cli"], repeats)
    t_old = run([sys.executable, "-c", eager], repeats)
    t_np = run([sys.executable, "-c", "import numpy, click"], repeats)
    print(f"  thelen --help {t_help * 1e3:6.0f} ms; import thelen.cli {t_cli * 1e3:6.0f} ms; python + click alone "
          f"{floor * 1e3:5.0f} ms")
    print(f"  before (every submodule, numpy): {t_old * 1e3:6.0f} ms = {t_old / t_cli:4.1f}x; python + numpy + click "
          f"{t_np * 1e3:5.0f} ms")


def part_frames(trial, res, repeats: int) -> None:
    print("5. frames of every output (gait2354 trial)")
    t_sim, _ = timed(lambda: trial.simulate(), repeats)
    try:
        t_pd, _ = timed(lambda: res.to_pandas(), repeats)
        t_pd_old, _ = timed(lambda: old.result_frame(res), repeats)
        assert res.to_pandas().equals(old.result_frame(res))
        print(f"  to_pandas {t_pd * 1e3:6.1f} ms = {t_pd / t_sim:5.2f} x the simulation ({t_sim * 1e3:.1f} ms); "
              f"a dict of columns {t_pd_old * 1e3:6.1f} ms = {t_pd_old / t_sim:5.2f} x")
    except ImportError:
        print("  pandas is not installed")
    try:
        t_xr, _ = timed(lambda: res.to_xarray(), repeats)
        print(f"  to_xarray {t_xr * 1e3:6.1f} ms = {t_xr / t_sim:5.2f} x the simulation")
    except ImportError:
        print("  xarray is not installed")


def part_signals(repeats: int) -> None:
    print("6. inputs: signals of K knots (CPU time of this process)")
    p = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                            pennation_angle_at_optimal=0.4363)
    t_out = np.linspace(0, 1, 1001)
    for k in (1_001, 100_001):
        _signal_row(k, p, t_out, repeats)


def _signal_row(k: int, p, t_out, repeats: int) -> None:
    tk = np.linspace(0, 1, k)
    y = 0.30 - 0.01 * np.cos(2 * np.pi * 2 * tk)
    _, c_cubic = timed(lambda: thelen.Signal.cubic(tk, y), repeats)
    _, c_old = timed(lambda: old.cubic(tk, y), repeats)
    _, c_lin = timed(lambda: thelen.Signal.linear(tk, y), repeats)
    s = thelen.Signal.cubic(tk, y)
    assert np.array_equal(s.coef, old.cubic(tk, y).coef)
    _, c_first_old = timed(lambda: old.first_use_checks(s, "mtu_length", 0.0, None), repeats)

    def first():
        sig = thelen.Signal.cubic(tk, y)
        c = time.process_time()
        thelen.simulate(p, t_out, 0.2, sig)
        return time.process_time() - c

    def again():
        thelen.simulate(p, t_out, 0.2, s)

    firsts = [first() for _ in range(repeats)]
    _, c_again = timed(again, repeats)
    _, c_whole = timed(lambda: thelen.simulate(p, t_out, 0.2, thelen.Signal.cubic(tk, y)), repeats)
    extra = min(firsts) - c_again
    print(f"  K = {k:7d}: Signal.cubic {c_cubic * 1e9 / k:6.1f} ns/knot (NumPy checks {c_old * 1e9 / k:6.1f}); "
          f"Signal.linear {c_lin * 1e9 / k:6.1f} ns/knot; first use in simulate +{max(extra, 0) * 1e9 / k:6.1f} ns/knot "
          f"(NumPy checks {c_first_old * 1e9 / k:6.1f}); 1 s of the muscle, construction included, "
          f"{c_whole * 1e3:6.2f} ms")


def part_command(tmp: Path, lengths92: Path, repeats: int, baseline: str | None) -> None:
    print("7. the command as a whole (subprocesses, wall)")
    out = str(tmp / "out.sto")
    rows = [
        ("gait2354 trial, 54 muscles: -o out.sto", [*TRIAL_ARGS, "-o", out, "-q"]),
        ("  ... --outputs all", [*TRIAL_ARGS, "-o", out, "-q", "--outputs", "all"]),
        ("  ... --plot out.png", [*TRIAL_ARGS, "-o", out, "-q", "--plot", str(tmp / "out.png")]),
        ("gait2392, 92 muscles: -o out.sto", [str(GAIT2392), "--excitation", "0.2", "--mtu-length", str(lengths92),
                                             "-o", out, "-q"]),
        ("  ... --outputs all", [str(GAIT2392), "--excitation", "0.2", "--mtu-length", str(lengths92), "-o", out,
                                 "-q", "--outputs", "all"]),
        ("  ... --plot out.png", [str(GAIT2392), "--excitation", "0.2", "--mtu-length", str(lengths92), "-o", out,
                                  "-q", "--plot", str(tmp / "out.png")]),
    ]
    for label, a in rows:
        w = run([*THELEN, "simulate", *a], repeats)
        line = f"  {label:42s} {w:6.2f} s  ({Path(out).stat().st_size / 1e6:5.1f} MB)"
        if baseline and "--outputs" not in a:  # the old default wrote every quantity
            wb = run([*THELEN, "simulate", *a], repeats, baseline)
            line += f";  before {wb:6.2f} s ({Path(out).stat().st_size / 1e6:5.1f} MB), {wb / w:4.1f}x"
        print(line)
    line = f"  thelen --help {run([*THELEN, '--help'], repeats):6.2f} s"
    if baseline:
        line += f";  before {run([*THELEN, '--help'], repeats, baseline):6.2f} s"
    print(line)


if __name__ == "__main__":
    main()
