"""thelen.io.load_trial / Trial: inputs aligned by muscle name, what was assumed, the same numbers as
the command line; --outputs, CSV and Parquet, the size estimate, the progress bar."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

import thelen
from thelen._progress import Progress
from thelen.errors import FileFormatError, NameMismatchError, SimulationError
from thelen.io import load_trial, read_osim, read_sto, write_sto

from cli_support import run_ok as run

DATA = Path(__file__).resolve().parent / "data"
TRIAL = DATA / "leg6dof9musc_os2x"
MODEL = TRIAL / "leg6dof9musc_adjustedMass.osim"
CONTROLS = TRIAL / "leg6dof9musc_added_mass_controls.xml"
LENGTHS = TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto"
STATES = TRIAL / "leg6dof9musc_added_mass_states.sto"
ARM = DATA / "legacy_v20302_arm26.osim"
MIXED = DATA / "mixed_v40600.osim"




@pytest.fixture(scope="module")
def trial():
    return load_trial(MODEL, excitation=CONTROLS, mtu_length=LENGTHS, initial_state=STATES, muscles=["soleus_r", "tib_ant_r"])


def test_the_trial_is_what_the_cli_simulates(trial, tmp_path):
    out = tmp_path / "out.sto"
    run("simulate", MODEL, "--muscle", "soleus_r,tib_ant_r", "--excitation", CONTROLS, "--mtu-length", LENGTHS,
        "--initial-state", STATES, "-o", out, "-q")
    table = read_sto(out)
    r = trial.simulate()
    assert r.names == ["soleus_r", "tib_ant_r"] and r.success
    assert np.array_equal(table.time, r.t)
    for i, name in enumerate(r.names):
        for q in ("activation", "fiber_length", "tendon_force", "excitation"):
            assert np.array_equal(table.column(f"/forceset/{name}/{q}"), r[q][i])


def test_the_trial_says_what_it_assumed(trial):
    text = " ".join(trial.assumed)
    assert "formulation: opensim2 for all 2 muscles" in text
    assert "step functions (use_steps=true)" in text and "not used (no muscle of the trial)" in text
    assert "natural cubic spline" in text and "initial state: row t = 0.83 s" in text
    assert "span: [0.83, 1.239] s" in text
    everything = load_trial(ARM, 0.2, 0.3)
    text = " ".join(everything.assumed)
    assert "muscles: all 6 Thelen 2003 muscles" in text and "every 1 ms" in text
    assert "OpenSim's initialisation at t0 (start opensim): opensim2: activation = excitation at t0" in text
    assert everything.start == "opensim" and everything.notes == []
    assert everything.t[0] == 0 and everything.t[-1] == 1 and everything.t.size == 1001


def test_thelen_simulate_takes_a_trial(trial):
    a, b = thelen.simulate(trial, rtol=1e-7), trial.simulate(rtol=1e-7)
    assert np.array_equal(a.tendon_force, b.tendon_force)
    with pytest.raises(TypeError, match="the trial holds the times"):
        thelen.simulate(trial, np.linspace(0, 1, 3))
    with pytest.raises(TypeError, match="missing the argument"):
        thelen.simulate(read_osim(ARM)["TRIlong"])


def test_outputs_pass_through(trial):
    r = trial.simulate(outputs=["tendon_force"])
    assert set(r.keys()) == {"activation", "fiber_length", "tendon_force"}
    with pytest.raises(ValueError, match="not quantities"):
        trial.simulate(outputs=["no_such_quantity"])


def test_batches_give_the_same_bits_and_report_progress(trial):
    whole = load_trial(MODEL, excitation=CONTROLS, mtu_length=LENGTHS, initial_state=STATES)
    seen = []
    a = whole.simulate(rtol=1e-6)
    b = whole.simulate(rtol=1e-6, batch_size=2, progress=lambda done, total: seen.append((done, total)))
    for k in a.keys():
        assert np.array_equal(a[k], b[k], equal_nan=True), k
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and len(seen) == 1 + 5  # 0, then 5 batches of <= 2
    assert seen[-1][0] == pytest.approx(seen[-1][1]) and seen[-1][1] == pytest.approx(9 * (whole.t1 - whole.t0))


def test_names_in_any_opensim_form():
    base = load_trial(ARM, excitation=0.3, mtu_length=0.3, muscles=["TRIlong", "TRIlat", "BRA"], t1=0.05)
    forms = {"/forceset/TRIlong": 0.3, "TRIlat.excitation": 0.3, "/forceset/BRA/excitation": 0.3}
    named = load_trial(ARM, excitation=forms, mtu_length={"BRA": 0.3, "TRIlat|length": 0.3, "TRIlong": 0.3},
                       muscles=["TRIlong", "TRIlat", "BRA"], t1=0.05)
    assert np.array_equal(base.simulate().tendon_force, named.simulate().tendon_force)


def test_a_name_mismatch_names_both_sides(tmp_path):
    other = tmp_path / "lengths.sto"
    write_sto(other, ([0.0, 1.0], {"TRIlong": [0.3, 0.3], "muscle1": [0.3, 0.3]}))
    with pytest.raises(NameMismatchError) as info:
        load_trial(ARM, excitation=0.3, mtu_length=other, muscles=["TRIlong", "BRA"])
    msg = str(info.value)
    assert "lengths.sto" in msg and "no column for muscle 'BRA'" in msg
    assert "The trial's muscles: TRIlong, BRA" in msg and "its columns: TRIlong, muscle1" in msg
    assert info.value.available == ["TRIlong", "muscle1"]
    with pytest.raises(NameMismatchError, match="TRImed.*its names: TRIlong"):
        load_trial(ARM, excitation={"TRIlong": 0.1}, mtu_length=0.3, muscles=["TRIlong", "TRImed"])
    with pytest.raises(NameMismatchError, match="no control for muscle 'TRImed'"):
        load_trial(ARM, excitation=DATA / "controls_linear.xml", mtu_length=0.3, muscles=["TRImed"])


def test_rows_without_names_need_the_muscles_in_order():
    sig = thelen.Signal.linear([0.0, 1.0], [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.1, 0.1], [0.2, 0.2], [0.3, 0.3]])
    with pytest.raises(ValueError, match="rows without muscle names"):
        load_trial(ARM, excitation=sig, mtu_length=0.3)
    names = read_osim(ARM).names
    tr = load_trial(ARM, excitation=sig, mtu_length=0.3, muscles=names)
    assert any("taken in the order of muscles=" in a for a in tr.assumed)
    with pytest.raises(ValueError, match="has 6 rows, but the trial has 2 muscles"):
        load_trial(ARM, excitation=sig, mtu_length=0.3, muscles=names[:2])


def test_bad_input_is_a_typed_error_naming_the_argument(tmp_path):
    with pytest.raises(ValueError, match=r"excitation must be in \[0, 1\], got 1.5"):
        load_trial(ARM, excitation=1.5, mtu_length=0.3)
    with pytest.raises(ValueError, match="mtu_length must be a finite number > 0 m"):
        load_trial(ARM, excitation=0.5, mtu_length=float("nan"))
    with pytest.raises(FileFormatError, match="do not cover the requested span"):
        load_trial(MODEL, excitation=CONTROLS, mtu_length=LENGTHS, t1=2.0)
    with pytest.raises(FileFormatError, match="no such file"):
        load_trial(tmp_path / "nope.osim", 0.1, 0.3)
    with pytest.raises(ValueError, match="'TRIlong' is given twice"):
        load_trial(ARM, 0.1, 0.3, muscles=["TRIlong", "TRIlong"])
    with pytest.raises(MemoryError, match="dt 1e-12 s"):
        load_trial(ARM, 0.1, 0.3, dt=1e-12)
    with pytest.raises(TypeError, match="model"):
        load_trial(42, 0.1, 0.3)


def test_a_failed_trial_raises_with_the_merged_result():
    # shortening far faster than any fiber can: the domain is left, named per muscle
    fast = thelen.Signal.linear([0.0, 0.01], [[0.35, 0.05]])
    tr = load_trial(ARM, excitation=1.0, mtu_length=fast, muscles=["TRIlong"])
    with pytest.raises(SimulationError, match="TRIlong") as info:
        tr.simulate()
    assert not info.value.result.success
    assert not tr.simulate(on_failure="return").success


def test_a_mixed_model_merges_both_formulations():
    tr = load_trial(MIXED, excitation=0.3, mtu_length=0.35, t1=0.05)
    r = tr.simulate()
    forms = dict(zip(r.names, r.formulations))
    assert set(forms.values()) == {"opensim2", "opensim4"}
    i2 = r.names.index(next(n for n, f in forms.items() if f == "opensim2"))
    only4 = next(k for k in thelen.SIM_OUTPUTS_OPENSIM4 if k not in thelen.SIM_OUTPUTS)
    assert np.isnan(r[only4][i2]).all()
    cols = thelen.io.results.result_columns(r)
    assert f"/forceset/{r.names[i2]}/{only4}" not in cols
    assert sum(c.startswith(f"/forceset/{r.names[i2]}/") for c in cols) == len(thelen.SIM_OUTPUTS)


# -- the command line: --outputs, CSV, Parquet, the size estimate ----------------------------------------------
def test_cli_outputs_choose_the_columns(tmp_path):
    out = tmp_path / "out.sto"
    res = run("simulate", ARM, "--muscle", "TRIlong,BRA", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
              "--outputs", "activation,tendon_force", "-o", out)
    assert read_sto(out).labels == [f"/forceset/{m}/{q}" for m in ("TRIlong", "BRA") for q in ("activation", "tendon_force")]
    assert "writing " in res.output and "51 rows x 5 columns, about" in res.output and "assumed:" in res.output
    res = run("simulate", ARM, "--excitation", "0.3", "--mtu-length", "0.27", "--outputs", "activation,bogus",
              "-o", out, ok=False)
    assert res.exit_code == 1 and res.stderr.startswith("thelen: error: --outputs: bogus is not a quantity")


def test_cli_writes_csv(tmp_path):
    out = tmp_path / "out.csv"
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.01",
        "--outputs", "fiber_length", "-o", out, "-q")
    lines = out.read_text().splitlines()
    assert lines[0] == "time,/forceset/TRIlong/fiber_length" and len(lines) == 12
    r = load_trial(ARM, 0.3, 0.27, muscles=["TRIlong"], t1=0.01).simulate()
    assert np.array_equal(np.array([float(x.split(",")[1]) for x in lines[1:]]), r.fiber_length[0])


def test_cli_writes_parquet(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    out = tmp_path / "out.parquet"
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.01", "-o", out, "-q")
    df = pd.read_parquet(out)
    assert list(df.columns[:3]) == ["time", "/forceset/TRIlong/activation", "/forceset/TRIlong/fiber_length"]
    assert len(df) == 11 and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_cli_warns_before_a_large_output(tmp_path, monkeypatch):
    import thelen.cli as cli

    monkeypatch.setattr(cli, "LARGE_OUTPUT", 1000.0)
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
              "-o", tmp_path / "o.sto", "-q")
    assert "thelen: warning:" in res.stderr and "--outputs" in res.stderr
    assert res.stdout == ""  # -q: no summary


def test_cli_refuses_an_unknown_suffix(tmp_path):
    res = run("simulate", ARM, "--excitation", "0.3", "--mtu-length", "0.27", "-o", tmp_path / "o.xlsx", ok=False)
    assert res.exit_code == 1 and ".sto, .mot, .csv, .parquet" in res.stderr.replace(" or ", ", ")


# -- the progress bar -----------------------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_shows_percentage_and_time_left():
    stream = _Tty()
    bar = Progress("simulating 54 muscles", 10.0, stream=stream, delay=0.0, interval=60)
    with bar:
        bar.update(2.5)
        assert "[" in bar.line() and " 25%" in bar.line() and "left" in bar.line()
        bar._draw()
    out = stream.getvalue()
    assert " 25%" in out and "100%" in out and "done in" in out and out.endswith("\n")


def test_progress_bar_is_quiet_off_a_terminal_or_when_asked():
    for stream, enabled in ((io.StringIO(), True), (_Tty(), False)):
        with Progress("x", 1.0, stream=stream, delay=0.0, interval=0.01, enabled=enabled) as bar:
            bar.update(0.5)
            bar._draw()
        assert stream.getvalue() == ""


def test_write_sto_reports_rows_written(tmp_path):
    seen = []
    t = np.linspace(0, 1, 4500)
    write_sto(tmp_path / "x.sto", (t, {"a": t}), progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (4500, 4500) and len(seen) == 1 and all(b > a for a, b in zip(seen, seen[1:]))
    seen.clear()
    write_sto(tmp_path / "y.sto", (t[:200], {f"c{j}": t[:200] for j in range(999)}), progress=lambda d, n: seen.append(d))
    assert seen == list(range(100, 201, 100))


def test_signals_and_arrays_shared_or_per_muscle():
    shared = thelen.Signal.linear([0.0, 1.0], [0.1, 1.5])
    with pytest.raises(ValueError, match="excitation of 'every muscle' at t = 1 s is 1.5"):
        load_trial(ARM, shared, 0.3)
    one_row = load_trial(ARM, thelen.Signal.linear([0.0, 1.0], [[0.1, 0.5]]), 0.3, t1=0.1).simulate()
    assert one_row.activation.shape == (6, 101) and np.array_equal(one_row.excitation[0], one_row.excitation[5])
    names = read_osim(ARM).names
    with pytest.raises(ValueError, match="excitation of 'BRA' is 2.0"):
        load_trial(ARM, np.array([0.1, 0.2, 0.3, 0.4, 0.5, 2.0]), 0.3, muscles=names)
    per = load_trial(ARM, np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]), 0.3, muscles=names[::-1], t1=0.05).simulate()
    assert per.names == names[::-1] and per.excitation[0, 0] == 0.1 and per.excitation[5, 0] == 0.6


def test_cli_outputs_with_a_plot_still_draw_it(tmp_path):
    pytest.importorskip("matplotlib")
    out, png = tmp_path / "o.sto", tmp_path / "o.png"
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
        "--outputs", "fiber_length", "-o", out, "--plot", png, "-q")
    assert read_sto(out).labels == ["/forceset/TRIlong/fiber_length"] and png.stat().st_size > 10_000


# -- the state at t0: start= (docs/trials.md) ---------------------------------------------------------------
OS4 = DATA / "leg6dof9musc_os4x"
MODEL4 = OS4 / "leg6dof9musc_RRA_adjusted.osim"
CONTROLS4 = OS4 / "leg6dof9musc_CMC_controls.xml"
LENGTHS4 = OS4 / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto"
SPEEDS4 = OS4 / "leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"
STATES4 = OS4 / "leg6dof9musc_CMC_states.sto"
OS3 = DATA / "gait2354_os3x"
MODEL3 = OS3 / "subject01_simbody_adjusted.osim"  # a 3.x trial's model, re-saved in 4.0's format (Version 40000)
CONTROLS3 = OS3 / "subject01_walk1_controls.xml"  # Version 30000
LENGTHS3 = OS3 / "subject01_walk1_CMC_MuscleTendonLength_opensim46.sto"
TWO = ["soleus_r", "tib_ant_r"]


def test_without_states_the_start_is_opensims():
    """The default without initial_state: OpenSim 4.6's initialisation at t0, the speed at t0 shared."""
    tr = load_trial(MODEL4, CONTROLS4, LENGTHS4, mtu_speed=SPEEDS4, muscles=TWO)
    assert tr.start == "opensim" and "OpenSim's initialisation at t0 (start opensim)" in tr.initial_state
    lt, st = read_sto(LENGTHS4), read_sto(SPEEDS4)
    p = read_osim(MODEL4).params(TWO)
    u0 = np.array([thelen.io.read_controls(CONTROLS4)[f"{n}.excitation"].values[0] for n in TWO])  # node 0 at t0
    lmt0 = np.array([lt.column(n)[0] for n in TWO])
    v0 = np.array([st.column(n)[0] for n in TWO])
    assert np.array_equal(tr.initial_activation, u0)
    assert np.array_equal(tr.initial_fiber_length, thelen.equilibrium_fiber_length(p, u0, lmt0, mtu_speed=v0, method="opensim"))
    exact = load_trial(MODEL4, CONTROLS4, LENGTHS4, mtu_speed=SPEEDS4, muscles=TWO, start="equilibrium")
    assert exact.start == "equilibrium" and np.array_equal(exact.initial_activation, u0)
    assert np.array_equal(exact.initial_fiber_length, thelen.equilibrium_fiber_length(p, u0, lmt0))
    assert np.abs(exact.initial_fiber_length - tr.initial_fiber_length).max() > 1e-6  # the speed at t0 matters
    assert "thelen's exact isometric equilibrium (start equilibrium)" in " ".join(exact.assumed)
    with_states = load_trial(MODEL4, CONTROLS4, LENGTHS4, STATES4, muscles=TWO)
    assert with_states.start == "states" and load_trial(MODEL4, CONTROLS4, LENGTHS4, STATES4, muscles=TWO,
                                                        start="states").initial_state == with_states.initial_state


def test_the_opensim_start_of_an_opensim2_muscle_is_the_isometric_fiber():
    """OpenSim 2.x's computeIsometricForce solves the isometric equation: the opensim2 start is thelen's exact one."""
    a = load_trial(MODEL, CONTROLS, LENGTHS, muscles=TWO)
    b = load_trial(MODEL, CONTROLS, LENGTHS, muscles=TWO, start="equilibrium")
    assert a.start == "opensim" and "OpenSim 2.x's computeIsometricForce" in a.initial_state
    assert np.array_equal(a.initial_fiber_length, b.initial_fiber_length)
    assert np.array_equal(a.initial_activation, b.initial_activation)


def test_opensim3_starts_from_the_clamped_activation(tmp_path):
    """OpenSim 3.x writes clamp(a, a_min, 1) back into the state at t0; 4.x does not."""
    path = tmp_path / "tug_30000.osim"
    path.write_text((DATA / "Tug_of_War.osim").read_text().replace('Version="40000"', 'Version="30000"'))
    for form, a0 in (("opensim3", 0.01), ("opensim3.0", 0.01), ("opensim4", 0.0)):
        tr = load_trial(path, 0.0, 0.31, formulation=None if form == "opensim3" else form, t1=0.01)
        assert {f for f, _ in tr.formulation.values()} == {form}
        assert np.array_equal(tr.initial_activation, [a0, a0]), form
        p = read_osim(path, formulation=form).params()
        assert np.array_equal(tr.initial_fiber_length, thelen.equilibrium_fiber_length(p, a0, 0.31, 0.0, method="opensim"))
        assert ("clamped to [minimum_activation, 1]" in tr.initial_state) == (form != "opensim4")
        assert tr.simulate().success
    eq = load_trial(path, 0.0, 0.31, t1=0.01, start="equilibrium")
    assert np.array_equal(eq.initial_activation, [0.0, 0.0])  # thelen's start: the excitation as it is


def test_opensim3_start_that_fails_leaves_the_fiber_optimal_with_a_note():
    """Where OpenSim 3.x's initialisation finds nothing in 200 iterations it warned and went on at the optimal
    fiber length: the trial does the same, with a note (TRIlong shortening at 3 m/s at full activation)."""
    t = [0.0, 0.01]
    lengths = thelen.io.StoTable.from_columns(t, {"TRIlong": [0.3, 0.27]})
    speeds = thelen.io.StoTable.from_columns(t, {"TRIlong": [-3.0, -3.0]})
    tr = load_trial(DATA / "models/arm26.osim", 1.0, lengths, mtu_speed=speeds, muscles=["TRIlong"], formulation="opensim3")
    p = read_osim(DATA / "models/arm26.osim")["TRIlong"]
    assert tr.initial_fiber_length[0] == p.optimal_fiber_length
    assert len(tr.notes) == 1 and "found no equilibrium fiber length" in tr.notes[0] and "TRIlong" in tr.notes[0]
    assert f"note: {tr.notes[0]}" in tr.assumed


def test_start_errors_name_the_option():
    with pytest.raises(thelen.errors.InputError, match="start must be one of opensim, equilibrium, states, got 'exact'") as e:
        load_trial(ARM, 0.2, 0.3, start="exact")
    assert e.value.field == "start"
    with pytest.raises(thelen.errors.InputError, match="start='states' reads the state at t0 from a states file: give "
                                                       "initial_state too"):
        load_trial(ARM, 0.2, 0.3, start="states")
    for start in ("opensim", "equilibrium"):
        with pytest.raises(thelen.errors.InputError, match=f"start='{start}' computes the state at t0, and initial_state "
                                                           "gives it"):
            load_trial(MODEL, CONTROLS, LENGTHS, STATES, start=start)


def test_cli_start(tmp_path):
    out = tmp_path / "o.sto"
    base = ["simulate", MODEL4, "--muscle", "soleus_r", "--excitation", CONTROLS4, "--mtu-length", LENGTHS4,
            "--t1", "0.85", "-o", out, "-q"]
    run(*base)
    default = read_sto(out)
    assert default.metadata["initial_state"].startswith("OpenSim's initialisation at t0 (start opensim)")
    run(*base, "--start", "opensim")
    assert np.array_equal(read_sto(out).data, default.data)
    run(*base, "--start", "equilibrium")
    assert read_sto(out).metadata["initial_state"].startswith("activation = excitation at t0, fiber length = thelen's")
    res = run(*base, "--start", "states", ok=False)
    assert res.exit_code == 1 and res.stderr.startswith("thelen: error: --start states reads the state at t0")
    assert "--initial-state" in res.stderr
    res = run(*base, "--start", "equilibrium", "--initial-state", STATES4, ok=False)
    assert res.exit_code == 1 and "--start equilibrium computes the state at t0, and --initial-state gives it" in res.stderr
    res = run(*base, "--start", "exact", ok=False)
    assert res.exit_code == 2 and "--start" in res.stderr and "'exact'" in res.stderr
    assert "opensim|equilibrium|states" in run("simulate", "--help").output


# -- notes when a file's OpenSim version points at another model ------------------------------------------------
def test_a_3x_controls_file_beside_a_4x_model_is_noted():
    tr = load_trial(MODEL3, CONTROLS3, LENGTHS3, muscles=["soleus_r"], t1=0.84)
    assert len(tr.notes) == 1
    note = tr.notes[0]
    assert note.startswith("subject01_walk1_controls.xml: Version 30000 (OpenSim 3.x") and "cannot tell 3.0 from 3.1-3.3" in note
    assert "read as opensim4" in note and "formulation='opensim3' follows them" in note
    assert "formulation='opensim3.0' for OpenSim 3.0" in note and f"note: {note}" in tr.assumed
    for form in ("opensim3", "opensim3.0"):  # what the file says: no note
        assert load_trial(MODEL3, CONTROLS3, LENGTHS3, muscles=["soleus_r"], t1=0.84, formulation=form).notes == []


def test_a_2x_controls_file_beside_a_4x_model_is_noted():
    tr = load_trial(MODEL4, CONTROLS, LENGTHS4, muscles=TWO, t1=0.9)
    assert len(tr.notes) == 1 and tr.notes[0].startswith("leg6dof9musc_added_mass_controls.xml: Version 20302 (OpenSim 2.x)")
    assert "all 2 muscles are read as opensim4" in tr.notes[0] and "formulation='opensim2' follows them" in tr.notes[0]
    assert load_trial(MODEL4, CONTROLS, LENGTHS4, muscles=TWO, t1=0.9, formulation="opensim2").notes == []


def test_only_positive_evidence_gives_a_note(tmp_path):
    # the 2.x trial (model, controls 20302, states without OpenSimVersion=) and the 4.x trial (model and controls
    # 40000; CMC's 4.x states have no OpenSimVersion= either): nothing to say
    assert load_trial(MODEL, CONTROLS, LENGTHS, STATES, muscles=TWO).notes == []
    assert load_trial(MODEL4, CONTROLS4, LENGTHS4, STATES4, muscles=TWO).notes == []
    # a states table whose header says OpenSim 4.6 wrote it, beside the 2.x model
    text = STATES.read_text()
    states46 = tmp_path / "states46.sto"
    states46.write_text(text.replace("endheader", "OpenSimVersion=4.6-2026-06-22-85aaf64\nendheader", 1))
    tr = load_trial(MODEL, CONTROLS, LENGTHS, states46, muscles=TWO)
    assert len(tr.notes) == 1 and tr.notes[0].startswith("states46.sto: its header says OpenSimVersion=4.6-2026-06-22")
    assert "read as opensim2" in tr.notes[0] and "formulation='opensim4' follows them" in tr.notes[0]
    # the muscle-tendon lengths (OpenSim 4.6's, beside the 2.x model) are geometry: no note
    assert "OpenSimVersion" in read_sto(LENGTHS).metadata


def test_cli_prints_the_version_note(tmp_path):
    out = tmp_path / "o.sto"
    args = ["simulate", MODEL3, "--muscle", "soleus_r", "--excitation", CONTROLS3, "--mtu-length", LENGTHS3,
            "--t1", "0.84", "-o", out, "-q"]
    res = run(*args)
    assert res.stdout == "" and res.stderr.startswith("thelen: note: subject01_walk1_controls.xml: Version 30000")
    assert "--formulation opensim3 follows them (--formulation opensim3.0 for OpenSim 3.0" in res.stderr
    res = run(*args, "--formulation", "opensim3")
    assert res.stderr == "" and read_sto(out).metadata["formulation"].startswith("opensim3 (formulation='opensim3'")


def test_the_default_start_is_said():
    text = " ".join(load_trial(ARM, 0.2, 0.3, t1=0.01).assumed)
    assert "(start='opensim' is the default without initial_state; start='equilibrium' starts from thelen's" in text
    assert "is the default" not in " ".join(load_trial(ARM, 0.2, 0.3, t1=0.01, start="opensim").assumed)
