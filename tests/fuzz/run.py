"""``make fuzz``: the long fuzz run (docs/reliability.md).

    python tests/fuzz/run.py [--seconds S] [--workers W] [--watchdog T] [--out DIR]

W worker processes (default 1) each draw cases of ``cases.py`` from their
own seeded generator, forever; before each call a worker tells this process
the case and its seed, after it the inputs it checked. The watchdog: a
worker whose case has used T seconds of CPU (default 20), or 10 T of wall
time, is hung (CPU time: a niced worker on a busy machine is not); it is
killed, the case that hung is a finding, and a fresh worker takes its
place. A worker that dies (a segfault, an abort) is a finding too. After S
seconds (default 600; ``make fuzz FUZZ_SECONDS=3600`` for an hour) the
counts per case and the findings are printed and written to DIR
(``fuzz-report.json``, one finding per line in ``fuzz-findings.txt``;
default: a fresh temporary folder). Every finding is reproducible: its
case name and seed replay it (``--replay CASE:SEED``). Exit status 1 when
anything was found.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def _worker(conn, wid: int, seed0: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the run
    import numpy as np

    from cases import CASES, WEIGHTS, Finding

    names = sorted(CASES)
    w = np.array([WEIGHTS[n] for n in names], dtype=float)
    w /= w.sum()
    pick = np.random.default_rng(seed0)
    k = 0
    while True:
        name = str(pick.choice(names, p=w))
        seed = seed0 * 1_000_003 + k
        k += 1
        conn.send(("start", name, seed))
        try:
            n = CASES[name](np.random.default_rng(seed))
            conn.send(("done", name, seed, n, None))
        except Finding as f:
            conn.send(("done", name, seed, 1, str(f)))
        except Exception as e:  # a bug of the driver itself, reported as such
            conn.send(("done", name, seed, 1, f"driver error: {type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"))


def _cpu_seconds(pid: int) -> float | None:
    """The CPU time a process has used (Linux: /proc/PID/stat), None where it cannot be read."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def replay(spec: str) -> int:
    import numpy as np

    from cases import CASES

    name, seed = spec.split(":")
    n = CASES[name](np.random.default_rng(int(seed)))
    print(f"{name}:{seed}: {n} input(s) checked, no finding")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=float(os.environ.get("FUZZ_SECONDS", 600)))
    ap.add_argument("--workers", type=int, default=int(os.environ.get("FUZZ_WORKERS", 1)))
    ap.add_argument("--watchdog", type=float, default=20.0, help="CPU seconds of one case (10x that of wall time) before its worker counts as hung")
    ap.add_argument("--seed", type=int, default=int(time.time()) % 100_000)
    ap.add_argument("--out", default=None)
    ap.add_argument("--replay", default=None, help="CASE:SEED, one case again")
    args = ap.parse_args(argv)
    if args.replay:
        return replay(args.replay)
    out = Path(args.out or tempfile.mkdtemp(prefix="thelen-fuzz-"))
    out.mkdir(parents=True, exist_ok=True)
    ctx = mp.get_context("spawn")
    calls: Counter[str] = Counter()
    inputs: Counter[str] = Counter()
    findings: list[str] = []
    workers: dict[int, tuple] = {}
    next_seed = args.seed

    def spawn(wid: int) -> None:
        nonlocal next_seed
        parent, child = ctx.Pipe()
        p = ctx.Process(target=_worker, args=(child, wid, next_seed), daemon=True)
        next_seed += 1
        p.start()
        workers[wid] = (p, parent, [None, time.monotonic(), 0.0])  # [the case in flight, the last report, its CPU then]

    for wid in range(args.workers):
        spawn(wid)
    t_end = time.monotonic() + args.seconds
    last_print = time.monotonic()
    try:
        while time.monotonic() < t_end:
            for wid, (p, conn, st) in list(workers.items()):
                while conn.poll(0.05):
                    try:
                        msg = conn.recv()
                    except EOFError:
                        break
                    st[1] = time.monotonic()
                    if msg[0] == "start":
                        st[0] = (msg[1], msg[2])
                        st[2] = _cpu_seconds(p.pid) or 0.0
                    else:
                        _, name, seed, n, finding = msg
                        calls[name] += 1
                        inputs[name] += n
                        st[0] = None
                        if finding:
                            findings.append(f"{name}:{seed}: {finding}")
                            print(f"FINDING {name}:{seed}: {finding.splitlines()[0][:300]}", flush=True)
                # hung: the case used more than `watchdog` s of CPU (a busy loop), or 10x that of wall time
                # (blocked); CPU time, not wall time, so that a niced worker on a busy machine is not hung
                cpu = _cpu_seconds(p.pid)
                wall = time.monotonic() - st[1]
                used = (cpu - st[2]) if cpu is not None else wall
                hung = st[0] is not None and (used > args.watchdog or wall > 10 * args.watchdog)
                if hung or not p.is_alive():
                    what = "hung" if hung else f"died (exit code {p.exitcode})"
                    case = f"{st[0][0]}:{st[0][1]}" if st[0] else "?"
                    findings.append(f"{case}: the worker {what} in this case")
                    print(f"FINDING {case}: the worker {what}", flush=True)
                    p.kill()
                    p.join()
                    spawn(wid)
            if time.monotonic() - last_print > 60:
                last_print = time.monotonic()
                print(f"{sum(calls.values())} cases, {sum(inputs.values())} inputs, {len(findings)} findings", flush=True)
    except KeyboardInterrupt:
        print("stopped", flush=True)
    for p, _, _ in workers.values():
        p.kill()
    report = {"seconds": args.seconds, "seed": args.seed, "workers": args.workers, "cases": dict(calls),
              "inputs": dict(inputs), "total_cases": sum(calls.values()), "total_inputs": sum(inputs.values()),
              "findings": len(findings)}
    (out / "fuzz-report.json").write_text(json.dumps(report, indent=1) + "\n")
    (out / "fuzz-findings.txt").write_text("".join(f + "\n" for f in findings))
    print(json.dumps(report, indent=1))
    print(f"report in {out}")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
