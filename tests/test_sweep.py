"""thelen.sweep: the same bits whatever the engine (in-process, a LocalCluster of 2 worker processes), the chunking
and the thread count; per-set summaries; failures recorded; a resumable Zarr store (interrupted and resumed, no chunk
lost, none computed twice); a worker killed mid-sweep; bad input refused before any work; ``thelen sweep`` on the
command line."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import thelen
from thelen import sampling
from thelen.sweep import open_store

xr = pytest.importorskip("xarray", reason="the sweep extra (pip install 'thelen[sweep]': xarray) is not installed")

SOLEUS = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.43633231)
T = np.linspace(0.0, 0.3, 31)
EXCITATION = thelen.Signal.steps([0.0, 0.05, 0.15, 0.3], [0.05, 0.05, 1.0, 0.2])
KNOTS = np.linspace(0.0, 0.3, 16)
MTU = thelen.Signal.cubic(KNOTS, 0.30 + 0.01 * np.sin(2 * np.pi * 3 * KNOTS))
N = 23


@pytest.fixture(scope="module")
def sets():
    return sampling.latin_hypercube(SOLEUS, {"optimal_fiber_length": "±10%", "tendon_slack_length": "±5%",
                                             "max_isometric_force": 0.2}, N, rng=11)


@pytest.fixture(scope="module")
def scenario():
    return thelen.Scenario(T, EXCITATION, MTU, rtol=1e-7)


@pytest.fixture(scope="module")
def reference(sets, scenario):
    """The sweep in one chunk, in-process."""
    return thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=N)


def counting(calls, stop_at=None):
    """A user summary (n_fev as a float) that counts the chunks it reduces and can interrupt at the stop_at-th."""

    lock = threading.Lock()  # chunks may run side by side

    def fn(r):
        with lock:
            calls.append(len(r.status))
            k = len(calls)
        if stop_at is not None and k == stop_at:
            raise KeyboardInterrupt
        return r.stats["n_fev"].astype(float)

    return fn


# -- the same bits -----------------------------------------------------------------------------------
def test_each_set_is_the_simulation_of_it_alone(sets, scenario, reference):
    ds = reference
    assert ds.sizes == {"sample": N, "time": T.size}
    assert bool(ds.success.all()) and set(ds.status.values) == {"success"}
    for i in (0, 7, N - 1):
        r = thelen.simulate(sets[i], T, EXCITATION, MTU, rtol=1e-7)
        assert np.array_equal(ds.tendon_force.values[i], r.tendon_force)
        f = r.tendon_force
        assert ds.peak_tendon_force.values[i] == f.max()
        assert ds.time_of_peak_tendon_force.values[i] == T[np.argmax(f)]
        assert ds.tendon_force_impulse.values[i] == pytest.approx(np.trapezoid(f, T), rel=1e-14)
        assert ds.mean_fiber_length.values[i] == pytest.approx(np.trapezoid(r.fiber_length, T) / 0.3, rel=1e-14)
        assert ds.n_fev.values[i] == r.stats["n_fev"] and ds.n_accepted.values[i] == r.stats["n_accepted"]
    assert ds.optimal_fiber_length.dims == ("sample",)
    assert np.array_equal(ds.optimal_fiber_length.values, sets.optimal_fiber_length)
    assert ds.attrs["varied"] == ["max_isometric_force", "optimal_fiber_length", "tendon_slack_length"]
    assert ds.attrs["formulation"] == "opensim2"


@pytest.mark.parametrize("chunk, threads", [(1, 1), (5, 2), (7, 1), (100, 3)])
def test_identical_whatever_the_chunking_and_threads(sets, scenario, reference, chunk, threads):
    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=chunk, threads=threads)
    xr.testing.assert_identical(ds, reference)


def test_dict_of_arrays_and_opensim4(scenario):
    p4 = sampling.uniform(thelen.MuscleParams4(tendon_slack_length=0.25, optimal_fiber_length=0.05),
                          {"optimal_fiber_length": "±10%"}, 6, rng=2)
    ds = thelen.sweep(p4, scenario, chunk=4)
    ds2 = thelen.sweep({"optimal_fiber_length": p4.optimal_fiber_length}, scenario, chunk=2,
                       base=thelen.MuscleParams4(tendon_slack_length=0.25, optimal_fiber_length=0.05))
    xr.testing.assert_identical(ds, ds2)
    assert ds.attrs["formulation"] == "opensim4" and bool(ds.success.all())


@pytest.mark.parametrize("cls", [thelen.MuscleParams3, thelen.MuscleParams30])
def test_opensim3_sets(cls, tmp_path):
    """A sweep over OpenSim 3.x's formulations (an excitation at 0, where their rules differ from
    4.x's): each set is its simulation alone, bit for bit; the formulation is recorded, and a store of
    the same values under another formulation is another sweep."""
    base = cls(tendon_slack_length=0.25, optimal_fiber_length=0.05, pennation_angle_at_optimal=0.4)
    p = sampling.uniform(base, {"optimal_fiber_length": "±10%", "activation_time_constant": "±20%"}, 5, rng=3)
    sc = thelen.Scenario(T, thelen.Signal.steps([0.0, 0.1, 0.2, 0.3], [0.0, 0.0, 1.2, 0.0]), MTU, rtol=1e-7)
    ds = thelen.sweep(p, sc, outputs=["activation", "tendon_force"], chunk=2, store=tmp_path / "s.zarr")
    assert ds.attrs["formulation"] == base.formulation and bool(ds.success.all())
    for i in (0, 4):
        r = thelen.simulate(p[i], T, sc.excitation, MTU, rtol=1e-7)
        assert np.array_equal(ds.activation.values[i], r.activation) and np.array_equal(ds.tendon_force.values[i], r.tendon_force)
    four = thelen.simulate(thelen.MuscleParams4(**p[0].as_dict()), T, sc.excitation, MTU, rtol=1e-7)
    assert not np.array_equal(four.activation, ds.activation.values[0])
    other = thelen.MuscleParams4(**{k: p._values[k] for k in p.FIELDS})
    with pytest.raises(thelen.SweepError, match="recorded parameters differ"):
        thelen.sweep(other, sc, outputs=["activation", "tendon_force"], chunk=2, store=tmp_path / "s.zarr")


def test_a_dataframe_of_parameters(sets, scenario, reference):
    pd = pytest.importorskip("pandas", reason="pandas (the pandas extra) is not installed")
    table = pd.DataFrame({k: np.asarray(getattr(sets, k)) for k in ("max_isometric_force", "optimal_fiber_length",
                                                                     "tendon_slack_length")})
    base = SOLEUS  # the fields the table does not give
    ds = thelen.sweep(table, scenario, outputs=["tendon_force"], chunk=9, base=base)
    xr.testing.assert_identical(ds, reference)


def test_per_set_signals_and_initial_state(sets):
    exc = thelen.Signal.steps([0.0, 0.1, 0.3], np.linspace(0.1, 1.0, N)[:, None] * np.array([1.0, 1.0, 0.5]))
    sc = thelen.Scenario(T, exc, MTU, initial_activation=np.full(N, 0.1), rtol=1e-7)
    a = thelen.sweep(sets, sc, chunk=6, reduce=["peak_activation"])
    b = thelen.sweep(sets, sc, chunk=N, reduce=["peak_activation"])
    xr.testing.assert_identical(a, b)
    for i in (0, 13):
        r = thelen.simulate(sets[i], T, exc.row(i), MTU, initial_activation=0.1, rtol=1e-7)
        assert a.peak_activation.values[i] == r.activation.max()


def test_a_failing_set_is_recorded_not_dropped(sets):
    l0 = np.full(N, 0.05)
    l0[4] = 0.5  # a fiber longer than the muscle-tendon unit: this set cannot start
    sc = thelen.Scenario(T, EXCITATION, MTU, initial_fiber_length=l0, rtol=1e-7)
    ds = thelen.sweep(sets, sc, chunk=5)
    assert ds.sizes["sample"] == N
    assert not ds.success.values[4] and ds.success.values[np.arange(N) != 4].all()
    assert "tendon length >= 0" in ds.status.values[4] and ds.status.values[3] == "success"
    assert np.isnan(ds.peak_tendon_force.values[4]) and np.isfinite(ds.peak_tendon_force.values[3])


def test_a_chunk_whose_simulation_raises_is_run_set_by_set(sets, scenario, reference, monkeypatch):
    """Not expected (the inputs are checked up front), but never fatal: the chunk is run set by set and the set
    that raises is recorded with its message."""
    import thelen.simulation as simulation

    real = simulation.simulate
    bad = float(sets.optimal_fiber_length[9])

    def simulate(params, *args, **kw):
        if bad in np.atleast_1d(params.optimal_fiber_length):
            raise ValueError("boom")
        return real(params, *args, **kw)

    monkeypatch.setattr(simulation, "simulate", simulate)
    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=4)
    assert ds.status.values[9] == "error: boom" and not ds.success.values[9]
    assert np.isnan(ds.peak_tendon_force.values[9]) and np.isnan(ds.tendon_force.values[9]).all()
    keep = np.arange(N) != 9
    xr.testing.assert_identical(ds.isel(sample=keep), reference.isel(sample=keep))


def test_user_summaries(sets, scenario):
    ds = thelen.sweep(sets, scenario, chunk=10,
                      reduce={"peak": "peak_tendon_force", "final_force": lambda r: r.tendon_force[:, -1]})
    ref = thelen.simulate(sets, T, EXCITATION, MTU, rtol=1e-7)
    assert np.array_equal(ds.final_force.values, ref.tendon_force[:, -1])
    assert np.array_equal(ds.peak.values, ref.tendon_force.max(axis=1))
    assert ds.attrs["summaries"] == ["peak", "final_force"]
    with pytest.raises(ValueError, match="returned shape"):
        thelen.sweep(sets, scenario, chunk=10, reduce={"bad": lambda r: np.zeros(2)})


# -- bad input: before any work ------------------------------------------------------------------------
@pytest.mark.parametrize("kw, match", [
    ({"outputs": ["force"]}, "outputs: \\['force'\\]"),
    ({"reduce": ["peak_force"]}, "unknown summary 'peak_force'"),
    ({"reduce": {"flen": "peak_tendon_force"}}, "name 'flen' is taken"),
    ({"reduce": {"status": "peak_tendon_force"}}, "name 'status' is taken"),
    ({"reduce": {"x": 3}}, "reduce\\['x'\\]"),
    ({"chunk": 0}, "chunk"),
    ({"chunk": 2.5}, "chunk"),
    ({"threads": 0}, "threads"),
    ({"client": object()}, "client"),
    ({"client": object(), "scheduler": "tcp://x:1"}, "not both"),
    ({"scheduler": ""}, "scheduler"),
    ({"store": 3}, "store"),
    ({"store": "/no/such/folder/sweep.zarr"}, "does not exist"),
    ({"params": {"optimal_length": np.ones(3)}}, "no field"),
    ({"params": {"optimal_fiber_length": np.array([0.05, -0.05])}}, "optimal_fiber_length must be > 0"),
    ({"params": SOLEUS}, "N >= 1 parameter sets"),
    ({"params": [1, 2]}, "params"),
    ({"scenario": "walk"}, "scenario"),
    ({"scenario": thelen.Scenario(np.linspace(0, 0.5, 6), EXCITATION, MTU)}, "outside the signal's span"),
    ({"scenario": thelen.Scenario(T, thelen.Signal.constant(np.full(4, 0.5)), MTU)}, "4 muscles, but there are 23"),
    ({"scenario": thelen.Scenario(T, 1.5, MTU)}, "excitation: values must be in \\[0.0, 1.0\\]"),
    ({"scenario": thelen.Scenario(T, EXCITATION, MTU, initial_fiber_length=np.ones(3))}, "3 values for 23"),
])
def test_bad_input_is_refused_before_any_work(sets, scenario, kw, match):
    calls: list = []
    args = {"params": sets, "scenario": scenario, "reduce": {"n": counting(calls)}, **kw}
    with pytest.raises(ValueError, match=match):
        thelen.sweep(**args)
    assert calls == []


@pytest.mark.parametrize("kw, match", [
    ({"t": [0.0]}, "at least 2 times"),
    ({"t": [0.0, np.nan]}, "finite"),
    ({"rtol": 1.0}, "rtol"),
    ({"atol": -1.0}, "atol"),
    ({"h_max": 0}, "h_max"),
    ({"max_steps": 0}, "max_steps"),
    ({"initial_fiber_length": -0.01}, "initial_fiber_length"),
    ({"excitation": [np.nan, 0.1]}, "excitation"),
])
def test_bad_scenario(kw, match):
    args = {"t": T, "excitation": EXCITATION, "mtu_length": MTU, **kw}
    with pytest.raises(ValueError, match=match):
        thelen.Scenario(**args)


# -- the store: written chunk by chunk, resumed, complete or absent ----------------------------------
zarr = pytest.importorskip("zarr", reason="the sweep extra (pip install 'thelen[sweep]': zarr) is not installed")
pytest.importorskip("dask", reason="the sweep extra (pip install 'thelen[sweep]': dask) is not installed")


def test_store_interrupted_and_resumed(sets, scenario, tmp_path):
    store = tmp_path / "sweep.zarr"
    partial = tmp_path / "sweep.zarr.partial"
    first: list = []
    with pytest.raises(KeyboardInterrupt):
        thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=4, store=store, reduce={"n": counting(first, stop_at=3)},
                     threads=1)  # one chunk at a time: the 3rd is the one interrupted
    assert len(first) == 3 and not store.exists() and partial.is_dir()  # 2 chunks written, the 3rd interrupted
    part = open_store(partial)
    assert part.chunk_done.values.tolist() == [True, True, False, False, False, False]
    second: list = []
    # a different chunk size is ignored on resume: the store's is kept
    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=9, store=store, reduce={"n": counting(second)})
    assert sorted(second) == [3, 4, 4, 4]  # the 4 chunks not done, each once
    assert store.is_dir() and not partial.exists()
    full = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=N, reduce={"n": counting([])})
    xr.testing.assert_identical(ds.load(), full)
    third: list = []
    again = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=4, store=store, reduce={"n": counting(third)})
    assert third == [] and again.identical(ds)  # a complete store of this sweep: returned, nothing computed


def test_store_interrupted_with_chunks_running_side_by_side(sets, scenario, tmp_path):
    """Two chunks at a time: the chunks that ended before or beside the interrupted one are written; the resumed
    sweep computes exactly the others."""
    store = tmp_path / "sweep.zarr"
    first: list = []
    with pytest.raises(KeyboardInterrupt):
        thelen.sweep(sets, scenario, chunk=2, store=store, reduce={"n": counting(first, stop_at=4)}, threads=2)
    flags = open_store(tmp_path / "sweep.zarr.partial").chunk_done.values
    sizes = np.array([2] * 11 + [1])  # 23 sets in chunks of 2
    assert int(flags.sum()) == len(first) - 1  # every chunk that ended well is written, and only those
    second: list = []
    ds = thelen.sweep(sets, scenario, chunk=2, store=store, reduce={"n": counting(second)}, threads=2)
    assert int(flags.sum()) + len(second) == 12 and int(sizes[flags].sum()) + sum(second) == N  # each chunk once
    xr.testing.assert_identical(ds.load(), thelen.sweep(sets, scenario, chunk=N, reduce={"n": counting([])}))


def test_store_of_another_sweep_is_refused(sets, scenario, tmp_path):
    store = tmp_path / "s.zarr"
    thelen.sweep(sets, scenario, chunk=8, store=store, reduce={"n": counting([])})
    calls: list = []
    other = sets.replace(flen=1.9)
    with pytest.raises(thelen.SweepError, match="belongs to a different sweep: its recorded parameters differ"):
        thelen.sweep(other, scenario, chunk=8, store=store, reduce={"n": counting(calls)})
    with pytest.raises(thelen.SweepError, match="recorded scenario differ"):
        thelen.sweep(sets, thelen.Scenario(T, EXCITATION, MTU, rtol=1e-6), chunk=8, store=store, reduce={"n": counting(calls)})
    with pytest.raises(thelen.SweepError, match="recorded outputs differ"):
        thelen.sweep(sets, scenario, chunk=8, store=store, outputs=["activation"], reduce={"n": counting(calls)})
    # a partial store too
    with pytest.raises(KeyboardInterrupt):
        thelen.sweep(sets, scenario, chunk=8, store=tmp_path / "p.zarr", reduce={"n": counting([], stop_at=2)})
    with pytest.raises(thelen.SweepError, match="summaries"):
        thelen.sweep(sets, scenario, chunk=8, store=tmp_path / "p.zarr")
    assert calls == []
    (tmp_path / "junk.zarr").mkdir()
    with pytest.raises(thelen.SweepError, match="junk.zarr"):
        thelen.sweep(sets, scenario, store=tmp_path / "junk.zarr")


# -- on Dask: a LocalCluster of 2 worker processes -------------------------------------------------------
distributed = pytest.importorskip("distributed", reason="the sweep extra (pip install 'thelen[sweep]': dask[distributed]) is not installed")


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def client(cluster):
    from distributed import Client

    with Client(cluster) as c:
        yield c


def test_dask_gives_the_same_bits(sets, scenario, reference, client):
    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=3, client=client)
    xr.testing.assert_identical(ds, reference)


def test_dask_by_scheduler_address_with_a_store(sets, scenario, reference, cluster, tmp_path):
    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=5, scheduler=cluster.scheduler_address,
                      store=tmp_path / "d.zarr")
    xr.testing.assert_identical(ds.load(), reference)


def test_a_worker_killed_mid_sweep(sets, scenario, client, tmp_path):
    """A summary that kills its own worker process the first time it runs (a marker file says it did): Dask
    runs that chunk again on a fresh worker and the result is the same bits as in-process."""
    marker = str(tmp_path / "killed-once")

    def killer(r):
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return r.stats["n_fev"].astype(float)

    ds = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=4, client=client, reduce={"n": killer})
    assert os.path.exists(marker)
    ref = thelen.sweep(sets, scenario, outputs=["tendon_force"], chunk=N, reduce={"n": killer})
    xr.testing.assert_identical(ds, ref)
    assert len(client.nthreads()) >= 1


# -- the command line -------------------------------------------------------------------------------------
MODEL = Path(__file__).resolve().parent / "data" / "leg6dof9musc_os2x" / "leg6dof9musc_adjustedMass.osim"


def cli(*args):
    from thelen.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


def test_cli_sweep_and_summary(tmp_path):
    pytest.importorskip("matplotlib", reason="matplotlib (the plot extra) is not installed")
    out = tmp_path / "s.zarr"
    res = cli("sweep", MODEL, "--muscle", "soleus_r", "--vary", "optimal_fiber_length=±10%", "--vary",
              "tendon_slack_length=+-5%", "--vary", "max_isometric_force=3000:4000", "--samples", 40, "--excitation",
              0.5, "--mtu-length", 0.33, "--t1", 0.2, "--dt", 0.01, "--chunk", 16, "--rng", 3, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    ds = open_store(out)
    assert ds.sizes["sample"] == 40 and bool(ds.success.all())
    assert ds.attrs["varied"] == ["max_isometric_force", "optimal_fiber_length", "tendon_slack_length"]
    png = tmp_path / "summary.png"
    res = cli("sweep", "--summary", out, "--plot", png)
    assert res.exit_code == 0, res.output
    assert "first-order sensitivity" in res.output and "peak_tendon_force" in res.output
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("change, needle", [
    ({"--vary": "optimal_fiber_length"}, "--vary 'optimal_fiber_length': expected FIELD=SPREAD"),
    ({"--vary": "optimal_length=±10%"}, "optimal_length"),
    ({"--vary": "optimal_fiber_length=±200%"}, "spread of optimal_fiber_length: the low end"),
    ({"--vary": "flen=ten"}, "spread of flen"),
    ({"--samples": "0"}, "--samples"),
    ({"--muscle": "nobody"}, "nobody"),
    ({"--excitation": "1.5"}, "excitation"),
    ({"--mtu-length": "-0.3"}, "--mtu-length"),
    ({"--t1": None}, "--t1 is needed"),
    ({"--excitation": "missing.xml"}, "missing.xml"),
    ({"-o": None}, "needs -o"),
    ({"--summary": "x.zarr"}, "--summary reads a finished sweep"),
])
def test_cli_bad_input_is_one_line(tmp_path, monkeypatch, change, needle):
    monkeypatch.chdir(tmp_path)
    opts = {"--muscle": "soleus_r", "--vary": "flen=±5%", "--samples": "4", "--excitation": "0.5",
            "--mtu-length": "0.33", "--t1": "0.05", "-o": "x.zarr", **change}
    args = ["sweep", MODEL] + [x for k, v in opts.items() if v is not None for x in (k, v)]
    res = cli(*args)
    assert res.exit_code == 1, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("thelen: error: ") and needle in lines[0], res.stderr
    assert not (tmp_path / "x.zarr").exists() and not (tmp_path / "x.zarr.partial").exists()


def test_cli_summary_of_no_store(tmp_path):
    res = cli("sweep", "--summary", tmp_path / "none.zarr")
    assert res.exit_code == 1 and "no such Zarr store" in res.stderr


# -- first-order sensitivity indices ----------------------------------------------------------------------
def test_first_order_index_estimator():
    from thelen.sensitivity import first_order_index

    rng = np.random.default_rng(5)
    x1, x2, x3 = rng.random((3, 5000))
    y = x1 + 0.5 * x2 ** 2  # Var(x1) = 1/12, Var(0.5 x2^2) = 0.25 * 4/45 = 1/45
    s1, s2, s3 = (first_order_index(x, y) for x in (x1, x2, x3))
    v1, v2 = 1 / 12, 1 / 45
    assert s1 == pytest.approx(v1 / (v1 + v2), abs=0.02) and s2 == pytest.approx(v2 / (v1 + v2), abs=0.02)
    assert abs(s3) < 0.01  # no effect: about 0 (the bias correction)
    assert np.isnan(first_order_index([1, 2, 3], [1, 2, 3])) and np.isnan(first_order_index(x1, np.ones(5000)))
    assert first_order_index(np.append(x1, np.nan), np.append(y, 1.0)) == s1  # non-finite pairs are left out


def test_missing_extra_is_one_clear_error(sets, scenario, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "xarray", None)  # as if not installed
    with pytest.raises(ImportError, match=r"needs xarray: pip install 'thelen\[sweep\]'"):
        thelen.sweep(sets, scenario)
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.delitem(sys.modules, "xarray")
    with pytest.raises(ImportError, match=r"needs distributed: pip install 'thelen\[sweep\]'"):
        thelen.sweep(sets, scenario, scheduler="tcp://127.0.0.1:1")
