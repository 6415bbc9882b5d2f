"""Resources: bounded threads (pools reused, no extra cost), Ctrl-C within
0.2 s of a real SIGINT, and MemoryError (never a panic) when memory runs
out, for every entry point that allocates."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import thelen

HERE = os.path.dirname(os.path.abspath(__file__))
PYTHON_DIR = os.path.join(os.path.dirname(HERE), "python")
P = thelen.MuscleParams()


@pytest.mark.parametrize("bad", [0, -1, thelen.MAX_THREADS + 1, 100_000, 2**64])
def test_threads_out_of_range(bad):
    with pytest.raises(ValueError, match=rf"threads must be in \[1, {thelen.MAX_THREADS}\]"):
        thelen.evaluate(P, 0.5, 0.1, 0.3, threads=bad)


@pytest.mark.parametrize("bad", [2.5, "2", True])
def test_threads_of_the_wrong_type(bad):
    with pytest.raises(TypeError, match="threads must be an integer"):
        thelen.simulate(P, [0, 0.01], 0.5, 0.3, threads=bad)


def test_threads_give_the_same_numbers_and_reuse_pools():
    a = np.linspace(0.05, 0.95, 50_000)
    ref = thelen.evaluate(P, a, 0.1, 0.3).tendon_force
    for k in range(1, thelen.MAX_THREADS + 1):
        assert np.array_equal(thelen.evaluate(P, a, 0.1, 0.3, threads=k).tendon_force, ref)
    # a pool is built once per count: the 2nd..11th calls with threads=MAX are as cheap as with the default
    t = time.perf_counter()
    for _ in range(10):
        thelen.evaluate(P, 0.5, 0.1, 0.3, threads=thelen.MAX_THREADS)
    assert time.perf_counter() - t < 1.0  # no pool per call (was +170 us... 20 s at threads=4000)


def _child(code: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PYTHON_DIR, HERE]))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


#: The margin on the 0.2 s of Ctrl-C for the scheduling of a loaded machine (docs/reliability.md): with six
#: test runs on 2 cores (load 12) the evaluate of 30M states stopped after 0.28-1.0 s, most of it the freeing
#: of its result; the paths this catches ran on for 0.8 s to minutes.
SIGNAL_MARGIN = 0.3

# (inputs made before the call, the call): several seconds of core work
LONG_CALLS = {
    "simulate": (
        "p = P.replace(max_isometric_force=np.linspace(1000, 2000, 20000)); tt = np.linspace(0, 2, 41); "
        "lmt = thelen.Signal.cubic(tt, 0.3 + 0.01 * np.sin(10 * tt))",
        "thelen.simulate(p, np.linspace(0, 2, 11), 0.5, lmt, rtol=1e-10)",
    ),
    "evaluate": ("a = np.linspace(0.05, 0.95, 30_000_000)", "thelen.evaluate(P, a, 0.1, 0.3)"),
    "equilibrium_fiber_length": ("a = np.linspace(0.05, 0.95, 30_000_000)", "thelen.equilibrium_fiber_length(P, a, 0.3)"),
    # docs/reliability.md: each path the issue found deaf to Ctrl-C
    "simulate_one_thread": (  # was: stopped 0.8 s after SIGINT
        "p = P.replace(max_isometric_force=np.linspace(1000, 2000, 4000)); tt = np.linspace(0, 2, 41); "
        "lmt = thelen.Signal.cubic(tt, 0.3 + 0.01 * np.sin(10 * tt))",
        "thelen.simulate(p, np.linspace(0, 2, 11), 0.5, lmt, rtol=1e-10, threads=1)",
    ),
    "simulate_output_phase": (  # was: ran on for 10 s and more in the output phase
        "p = P.replace(max_isometric_force=np.linspace(1000, 2000, 20000))",
        "thelen.simulate(p, np.linspace(0, 1, 2001), 0.5, 0.3, outputs=['tendon_force'])",
    ),
    "muscles_step": (  # was: ran on for 5 s after SIGINT (the step held the interpreter)
        "m = thelen.Muscles(P, activation=0.5, mtu_length=0.3, max_steps=2**62, h_max=1e-4)",
        "m.step(1e6, 0.5, 0.3)",
    ),
    "equilibrium_opensim": (
        "a = np.linspace(0.05, 0.95, 3_000_000); p4 = thelen.MuscleParams4()",
        "thelen.equilibrium_fiber_length(p4, a, 0.3, method='opensim')",
    ),
    "write_sto": (
        "import tempfile, os; path = os.path.join(tempfile.mkdtemp(), 'big.sto'); "
        # 11 columns of 4e6 rows (~900 MB of text): seconds even for the Rust formatter, so that the SIGINT
        # lands in the formatting loop, not in the final fsync (an uninterruptible system call)
        "table = (np.arange(4_000_000) * 1e-3, {f'c{i}': np.linspace(0, 1 + i, 4_000_000) for i in range(10)})",
        "thelen.io.write_sto(path, table)",
    ),
    "sweep": (
        "from thelen import sampling; sets = sampling.uniform(P, {'max_isometric_force': 0.2}, 20000, rng=1); "
        "tt = np.linspace(0, 1, 21); sc = thelen.Scenario(np.linspace(0, 1, 101), 0.5, "
        "thelen.Signal.cubic(tt, 0.3 + 0.01 * np.sin(10 * tt)), rtol=1e-10)",
        "thelen.sweep(sets, sc, outputs=['tendon_force'], chunk=1000)",
    ),
    "read_sto": (
        "import tempfile, os; d = tempfile.mkdtemp(); path = os.path.join(d, 'big.sto'); "
        "thelen.io.write_sto(path, (np.arange(300_000) * 1e-3, {'a': np.zeros(300_000), 'b': np.ones(300_000)}))",
        "thelen.io.read_sto(path)",
    ),
}


@pytest.mark.parametrize("which", sorted(LONG_CALLS))
def test_ctrl_c_interrupts_within_0_2_s(which):
    prepare, call = LONG_CALLS[which]
    # the child takes Ctrl-C as an interactive Python does even when this run started with SIGINT
    # ignored (a shell without job control passes SIG_IGN down to its background commands)
    child = _child(f"""
        import signal, sys, time, numpy as np, thelen
        signal.signal(signal.SIGINT, signal.default_int_handler)
        P = thelen.MuscleParams()
        {prepare}
        print("ready", flush=True)
        t0 = time.perf_counter()
        try:
            {call}
            print("finished", time.perf_counter() - t0, flush=True)
        except KeyboardInterrupt:
            print("interrupted", time.perf_counter(), flush=True)
    """)
    assert child.stdout.readline().strip() == "ready"
    time.sleep(0.5)  # well inside the call (it takes seconds)
    sent = time.perf_counter()
    child.send_signal(signal.SIGINT)
    out, err = child.communicate(timeout=30)
    assert child.returncode == 0, err
    words = out.split()
    assert words[0] == "interrupted", (out, err)
    # perf_counter is CLOCK_MONOTONIC, shared by the two processes on Linux; the promise is 0.2 s, checked
    # with a margin for a loaded machine (2 cores shared by several test runs took 0.28 s for a chunked call
    # that stops within 0.1 ms); the paths this catches ran on for 0.8 s to minutes
    assert float(words[1]) - sent < 0.2 + SIGNAL_MARGIN, float(words[1]) - sent


MEMORY_CALLS = {
    "evaluate": "thelen.evaluate(P, np.full(1, 0.5), 0.1, np.full(50_000_000, 0.3))",
    "derivatives": "thelen.derivatives(P, 0.5, np.full(1, 0.5), 0.1, np.full(100_000_000, 0.3))",
    "equilibrium_fiber_length": "thelen.equilibrium_fiber_length(P, 0.5, np.full(200_000_000, 0.3))",
    "simulate": "thelen.simulate(P.replace(max_isometric_force=np.full(2_000, 1000.0)), np.linspace(0, 1, 10_001), 0.5, 0.3)",
}


@pytest.mark.skipif(sys.platform != "linux", reason="address-space limits (RLIMIT_AS) are tested on Linux")
@pytest.mark.parametrize("which", sorted(MEMORY_CALLS))
def test_out_of_memory_is_a_memory_error(which):
    """Under a 2 GiB address-space limit each call raises MemoryError (an
    Exception, caught by ``except Exception``), not a PanicException."""
    child = _child(f"""
        import resource
        import numpy as np, thelen
        P = thelen.MuscleParams()
        resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
        try:
            {MEMORY_CALLS[which]}
            print("no error")
        except Exception as e:
            print(type(e).__name__, str(e)[:200])
    """)
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err
    assert out.startswith("MemoryError"), (out, err)
