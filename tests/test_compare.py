"""thelen.compare / ``thelen compare``: a result against a reference, per muscle and quantity;
``simulate --reference``; plots of many muscles as a grid of small panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cli_support import one_line_error, run
from thelen.compare import Comparison, compare, parse_label, unit_of
from thelen.errors import FileFormatError, InputError
from thelen.io import StoTable, read_sto, write_sto
from thelen.simulation import SimulationResult

DATA = Path(__file__).resolve().parent / "data"
OS4 = DATA / "leg6dof9musc_os4x"
STATES = OS4 / "leg6dof9musc_CMC_states.sto"  # OpenSim 4.x labels: /forceset/NAME/activation
FORWARD = OS4 / "leg6dof9musc_stance_forward_opensim46.sto"  # OpenSim 4.6's re-simulation, labels NAME|activation
ACTUATION = OS4 / "leg6dof9musc_CMC_Actuation_force.sto"  # bare muscle columns: tendon forces
STATES_2X = DATA / "leg6dof9musc_os2x" / "leg6dof9musc_added_mass_states.sto"  # 2.x labels: NAME.activation
MUSCLES = ["bifemlh_r", "bifemsh_r", "glut_max2_r", "psoas_r", "rect_fem_r", "vas_int_r", "med_gas_r", "soleus_r",
           "tib_ant_r"]



# -- labels --------------------------------------------------------------------------------------
@pytest.mark.parametrize("label, parsed", [
    ("/forceset/soleus_r/activation", ("soleus_r", "activation")),
    ("soleus_r.activation", ("soleus_r", "activation")),
    ("soleus_r|fiber_length", ("soleus_r", "fiber_length")),
    ("/forceset/soleus_r|fiber_length", ("soleus_r", "fiber_length")),
    ("/forceset/soleus_r", ("soleus_r", None)),
    ("soleus_r", ("soleus_r", None)),
    ("/jointset/ankle_r/ankle_angle_r/value", None),
    ("/forceset/a/b/c", None),
    ("time", None),
])
def test_parse_label_in_every_opensim_style(label, parsed):
    assert parse_label(label) == parsed


def test_units():
    assert [unit_of(q) for q in ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle",
                                 "norm_fiber_length", "tendon_stiffness", "muscle_power", "at_minimum_length")] == \
        ["", "m", "N", "m/s", "rad", "", "N/m", "W", ""]


# -- the comparison -----------------------------------------------------------------------------
def test_opensim_forward_against_the_published_states():
    """Two OpenSim 4.x files (labels NAME|QUANTITY and /forceset/NAME/QUANTITY): every muscle's activation
    and fiber length, at the shared times."""
    c = compare(FORWARD, STATES)
    assert isinstance(c, Comparison) and c.muscles == MUSCLES and c.quantities == ["activation", "fiber_length"]
    assert len(c) == 18 and c.n_interpolated == 0 and "no interpolation" in c.note
    fwd, st = read_sto(FORWARD), read_sto(STATES)
    assert c.t.size == st.time.size == 427
    for m in MUSCLES:
        for q in ("activation", "fiber_length"):
            d = fwd.column(f"{m}|{q}") - st.column(f"/forceset/{m}/{q}")
            row = c[m, q]
            assert row.max_abs_diff == np.abs(d).max()
            assert row.t_max == st.time[np.argmax(np.abs(d))]
            assert row.rms_diff == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)
            assert row.max_abs_reference == np.abs(st.column(f"/forceset/{m}/{q}")).max()
            assert row.n_times == 427 and row.n_missing == 0
    assert c["soleus_r", "fiber_length"].unit == "m" and c["soleus_r", "activation"].unit == ""
    # measured: OpenSim 4.6 re-simulating CMC's trial misses its states by at most ~1e-4 and ~6e-7 m
    assert max(r.max_abs_diff for r in c.rows if r.quantity == "activation") < 2e-4
    assert max(r.max_abs_diff for r in c.rows if r.quantity == "fiber_length") < 1e-6
    text = c.table()
    assert text.splitlines()[0].split()[:2] == ["muscle", "quantity"] and "soleus_r" in text and len(text.splitlines()) == 20
    assert c.as_dict()["muscle"][:2] == ["bifemlh_r", "bifemlh_r"]
    with pytest.raises(KeyError, match="compared"):
        c["soleus_r", "tendon_force"]


def test_the_same_numbers_whatever_the_label_style():
    st = read_sto(STATES)
    for style in ("{m}.{q}", "{m}|{q}", "/forceset/{m}|{q}"):
        cols = {}
        for m in MUSCLES:
            for q in ("activation", "fiber_length"):
                cols[style.format(m=m, q=q)] = st.column(f"/forceset/{m}/{q}")
        other = StoTable.from_columns(st.time, cols)
        a, b = compare(FORWARD, other), compare(FORWARD, STATES)
        assert a.as_dict() == b.as_dict()
        assert compare(other, STATES).rows[0].max_abs_diff == 0.0


def test_times_that_differ_are_interpolated_linearly_and_said():
    t_ref = np.linspace(0.0, 1.0, 11)
    t_res = np.linspace(0.0, 1.0, 7)  # shares 0, 0.5 and 1 with the reference
    ref = StoTable.from_columns(t_ref, {"m1.activation": 0.1 + 0.5 * t_ref})
    res = StoTable.from_columns(t_res, {"/forceset/m1/activation": 0.1 + 0.5 * t_res})
    c = compare(res, ref)
    assert c.t.tolist() == t_ref.tolist() and c.n_interpolated == 8
    assert "interpolated linearly at 8 of them" in c.note
    assert c["m1", "activation"].max_abs_diff < 1e-15  # linear data: linear interpolation is exact
    c = compare(res, ref, at="result")
    assert c.t.tolist() == t_res.tolist() and c.n_interpolated == 4 and "the reference is interpolated" in c.note
    # a quadratic: the interpolation error is the difference, as stated
    res = StoTable.from_columns(t_res, {"/forceset/m1/activation": t_res**2})
    ref = StoTable.from_columns(t_ref, {"m1.activation": t_ref**2})
    r = compare(res, ref)["m1", "activation"]
    expected = np.abs(np.interp(t_ref, t_res, t_res**2) - t_ref**2)
    assert r.max_abs_diff == pytest.approx(expected.max(), rel=1e-12)
    # only the overlap is compared; times within 1e-8 s are the same time
    ref = StoTable.from_columns(t_ref + 0.5 + 3e-9, {"m1.activation": np.zeros(11)})
    c = compare(res, ref)
    assert c.t.size == 6 and c.t[0] == pytest.approx(0.5) and c.n_interpolated == 4  # 0.5 and 1 are shared


def test_nan_values_are_left_out_and_counted():
    t = np.linspace(0, 1, 5)
    ref = StoTable.from_columns(t, {"m.fiber_length": np.full(5, 0.1)})
    res = SimulationResult(t, {"activation": np.zeros(5), "fiber_length": np.array([0.1, 0.1002, np.nan, np.nan, np.nan])},
                           {}, ["failed"], True, ["m"])
    r = compare(res, ref)["m", "fiber_length"]
    assert r.n_missing == 3 and r.max_abs_diff == pytest.approx(2e-4) and r.t_max == 0.25
    assert "left out (NaN)" in compare(res, ref).table() and "3 of 5" in compare(res, ref).table()
    res = SimulationResult(t, {"activation": np.zeros(5), "fiber_length": np.full(5, np.nan)}, {}, ["failed"], True, ["m"])
    r = compare(res, ref)["m", "fiber_length"]
    assert np.isnan(r.max_abs_diff) and np.isnan(r.rms_diff) and r.n_missing == 5


def test_a_simulation_result_against_opensim_and_bare_columns():
    """A SimulationResult (names = muscles) against CMC's Actuation_force (bare columns: tendon force)."""
    st = read_sto(STATES)
    act = read_sto(ACTUATION)
    names = ["soleus_r", "tib_ant_r"]
    data = {"activation": np.array([st.column(f"/forceset/{m}/activation") for m in names]),
            "fiber_length": np.array([st.column(f"/forceset/{m}/fiber_length") for m in names]),
            "tendon_force": np.array([act.column(m) + 1.0 for m in names])}
    res = SimulationResult(st.time, data, {}, ["success"] * 2, False, names)
    c = compare(res, ACTUATION)  # the file name says what its bare columns are
    assert [(r.muscle, r.quantity) for r in c.rows] == [("soleus_r", "tendon_force"), ("tib_ant_r", "tendon_force")]
    assert all(r.max_abs_diff == pytest.approx(1.0) and r.unit == "N" for r in c.rows)
    assert "glut_max2_r" in c.only_in_reference and c.only_in_result == []
    c = compare(res, STATES, muscles="soleus_r", quantities=["activation"])
    assert [(r.muscle, r.quantity, r.max_abs_diff) for r in c.rows] == [("soleus_r", "activation", 0.0)]
    # a bare-column table whose name says nothing: bare_quantity
    plain = StoTable.from_columns(act.time, {"soleus_r": act.column("soleus_r")}, name="forces")
    with pytest.raises(FileFormatError, match="no muscle in common.*bare columns named as muscles .soleus_r.*bare_quantity"):
        compare(res, plain)
    assert compare(res, plain, bare_quantity="tendon_force")["soleus_r", "tendon_force"].max_abs_diff == pytest.approx(1.0)


def test_mismatches_name_both_sides():
    t = np.linspace(0, 1, 3)
    a = StoTable.from_columns(t, {"/forceset/soleus_r/activation": t, "/forceset/tib_ant_r/activation": t})
    b = StoTable.from_columns(t, {"gastroc.activation": t, "vasti.fiber_length": t})
    with pytest.raises(FileFormatError, match="no muscle in common") as e:
        compare(a, b)
    assert all(n in str(e.value) for n in ("soleus_r", "tib_ant_r", "gastroc", "vasti"))
    c = StoTable.from_columns(t, {"soleus_r.fiber_length": t})
    with pytest.raises(FileFormatError, match="no quantity in common") as e:
        compare(a, c)
    assert "activation" in str(e.value) and "fiber_length" in str(e.value)
    with pytest.raises(FileFormatError, match="muscle 'vasti' is not in the result"):
        compare(a, b, muscles="vasti")
    with pytest.raises(FileFormatError, match="quantity 'fiber_length' is not on both sides"):
        compare(a, a, quantities="fiber_length")
    late = StoTable.from_columns(t + 2.0, {"soleus_r.activation": t})
    with pytest.raises(FileFormatError, match=r"no common times.*\[0, 1\] s.*\[2, 3\] s"):
        compare(a, late)
    with pytest.raises(ValueError, match="at must be"):
        compare(a, a, at="both")
    with pytest.raises(ValueError, match="given twice"):
        compare(a, a, muscles=["soleus_r", "soleus_r"])
    with pytest.raises(TypeError, match="StoTable"):
        compare(a, np.zeros(3))
    with pytest.raises(FileFormatError, match="no such file"):
        compare(a, DATA / "no_such_file.sto")


# -- the command line ---------------------------------------------------------------------------
def test_cli_compare_prints_the_table_and_plots(tmp_path):
    png = tmp_path / "cmp.png"
    res = run("compare", FORWARD, STATES, "--muscle", "soleus_r,tib_ant_r", "--plot", png)
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert "compared at the 427 reference times" in lines[0] and "no interpolation" in lines[0]
    assert lines[1].split()[:2] == ["muscle", "quantity"]
    assert [ln.split()[:2] for ln in lines[3:7]] == [["soleus_r", "activation"], ["soleus_r", "fiber_length"],
                                                    ["tib_ant_r", "activation"], ["tib_ant_r", "fiber_length"]]
    row = compare(FORWARD, STATES)["soleus_r", "fiber_length"]
    assert lines[4].split()[2] == f"{row.max_abs_diff:.3g}"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = run("compare", FORWARD, STATES_2X, "--quantity", "activation")  # 4.x labels against 2.x labels
    assert res.exit_code == 0 and "interpolated linearly" in res.stdout.splitlines()[0]
    assert len(res.stdout.splitlines()) == 3 + 9
    assert "compare" in run("--help").output and "Examples" in run("compare", "--help").output


def test_cli_compare_errors_are_one_line(tmp_path):
    one_line_error(run("compare", FORWARD, tmp_path / "none.sto"), "no such file")
    one_line_error(run("compare", FORWARD, STATES, "--muscle", "gastroc"), "gastroc", "bifemlh_r")
    odd = tmp_path / "odd.sto"
    write_sto(odd, (np.array([0.0, 1.0]), {"other.activation": [0.0, 1.0]}))
    one_line_error(run("compare", FORWARD, odd), "no muscle in common", "other", "soleus_r")
    odd_png = tmp_path / "result.png"  # a table under a figure's name: never overwritten by the figure
    odd_png.write_bytes(FORWARD.read_bytes())
    one_line_error(run("compare", odd_png, STATES, "--plot", odd_png), "refusing to overwrite")
    assert odd_png.read_bytes() == FORWARD.read_bytes()
    one_line_error(run("compare", FORWARD, STATES, "--plot", tmp_path / "x.txt"), ".png")


# -- a time window ----------------------------------------------------------------------------------------
def test_a_time_window_compares_only_its_times():
    """t0/t1: a start-up transient left out; the rows are those of the whole comparison inside the window."""
    full = compare(FORWARD, STATES)
    c = compare(FORWARD, STATES, t0=0.9, t1=1.1)
    assert c.t.size and c.t[0] >= 0.9 - 1e-8 and c.t[-1] <= 1.1 + 1e-8
    inside = (full.t >= 0.9 - 1e-8) & (full.t <= 1.1 + 1e-8)
    assert np.array_equal(c.t, full.t[inside]) and "(the window t0 = 0.9 s, t1 = 1.1 s)" in c.note
    for key in (("soleus_r", "fiber_length"), ("tib_ant_r", "activation")):
        d = np.abs(full.result_values[key] - full.reference_values[key])[inside]
        assert c[key].max_abs_diff == d.max() and c[key].n_times == inside.sum()
        assert c[key].rms_diff == float(np.sqrt(np.mean(d**2)))
    only_t0 = compare(FORWARD, STATES, t0=1.0)
    assert only_t0.t[0] >= 1.0 - 1e-8 and only_t0.t[-1] == full.t[-1] and "(the window t0 = 1 s)" in only_t0.note
    assert np.array_equal(compare(FORWARD, STATES, t1=5.0).t, full.t)  # a window wider than the span: the span
    one = compare(FORWARD, STATES, t0=float(full.t[10]), t1=float(full.t[10]))
    assert one.t.size == 1


def test_an_empty_or_inverted_window_is_refused():
    with pytest.raises(InputError, match=r"compare: the window is inverted: t1 = 0.9 s is before t0 = 1 s") as ei:
        compare(FORWARD, STATES, t0=1.0, t1=0.9)
    assert ei.value.field == "t1"
    st = read_sto(STATES).time
    with pytest.raises(InputError, match=r"the window t0 = 2 s holds none of the reference times in the span both sides "
                                         r"cover, \[0.83, 1.239\] s"):
        compare(FORWARD, STATES, t0=2.0)
    gap = (float(st[5]) + 1e-6, float(st[6]) - 1e-6)  # between two rows
    with pytest.raises(InputError, match="holds none of the reference times"):
        compare(FORWARD, STATES, t0=gap[0], t1=gap[1])
    with pytest.raises(InputError, match="t0 must be finite"):
        compare(FORWARD, STATES, t0=float("nan"))
    with pytest.raises(InputError, match="t1 must be a number"):
        compare(FORWARD, STATES, t1="1.0")


def test_cli_compare_window(tmp_path):
    res = run("compare", FORWARD, STATES, "--t0", "0.9", "--quantity", "activation")
    assert res.exit_code == 0, res.output
    assert "(the window t0 = 0.9 s)" in res.stdout.splitlines()[0]
    row = compare(FORWARD, STATES, t0=0.9)["soleus_r", "activation"]
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("soleus_r"))
    assert line.split()[2] == f"{row.max_abs_diff:.3g}"
    one_line_error(run("compare", FORWARD, STATES, "--t0", "1", "--t1", "0.9"), "window is inverted")
    one_line_error(run("compare", FORWARD, STATES, "--t0", "5"), "holds none of the reference times")
    one_line_error(run("compare", FORWARD, STATES, "--t1", "inf"), "--t1 must be a finite number")


# -- plots -------------------------------------------------------------------------------------
mpl = pytest.importorskip("matplotlib")


def _result(n, t=None):
    st = read_sto(STATES)
    t = st.time if t is None else t
    names = [MUSCLES[i % 9] if i < 9 else f"m{i}" for i in range(n)]
    src = [MUSCLES[i % 9] for i in range(n)]
    data = {"activation": np.array([np.interp(t, st.time, st.column(f"/forceset/{m}/activation")) for m in src]),
            "fiber_length": np.array([np.interp(t, st.time, st.column(f"/forceset/{m}/fiber_length")) for m in src])}
    data["excitation"] = data["activation"] * 0.9
    data["tendon_force"] = data["activation"] * 1000.0
    return SimulationResult(t, data, {}, ["success"] * n, False, names)


def test_plot_of_many_muscles_is_a_grid_of_small_panels(tmp_path):
    from thelen.plot import STACKED_MAX, plot_simulation

    r = _result(20)
    fig = plot_simulation(r, path=tmp_path / "grid.png", reference=STATES)
    # the panels are not Axes (thelen._grid: one LineCollection per trace style); fig.thelen_panels records them
    assert fig.get_axes() == []
    panels = fig.thelen_panels
    assert len(panels) == 3 * 20  # a cell of three panels per muscle
    titles = [p.title for p in panels[::3]]
    assert titles == r.names and [p.muscle for p in panels[::3]] == r.names
    for i, name in enumerate(r.names):
        a, lm, ft = panels[3 * i: 3 * i + 3]
        assert (a.quantity, lm.quantity, ft.quantity) == ("activation", "fiber_length", "tendon_force")
        assert np.array_equal(a.traces[1][2], r.activation[i])  # [excitation, activation, reference]
        assert np.allclose(lm.traces[0][2], r.fiber_length[i] * 1000)
        assert np.array_equal(ft.traces[0][2], r.tendon_force[i])
        has_ref = name in MUSCLES  # STATES has activation and fiber length of the 9 leg muscles, no tendon force
        assert len(a.traces) == 2 + has_ref and len(lm.traces) == 1 + has_ref and len(ft.traces) == 1
        if has_ref:
            st = read_sto(STATES)
            assert np.array_equal(lm.traces[1][2], st.column(f"/forceset/{name}/fiber_length") * 1000)
            assert lm.traces[1][0] == "reference"
        assert a.ylim == (-0.02, 1.05) and lm.ylim[0] < np.min(lm.traces[0][2]) and lm.ylim[1] > np.max(lm.traces[0][2])
    styles = {c.get_label(): c for c in fig.artists if c.get_label() in ("activation", "reference")}
    assert len(styles["activation"].get_segments()) == 20 and styles["reference"].get_linestyle() != [(None, None)]
    # 20 muscles: 4 rows of 6 cells, all panels inside the figure, none overlapping
    boxes = [p.box for p in panels]
    assert all(0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1 for x0, y0, x1, y1 in boxes)
    assert len({round(b[0], 6) for b in boxes}) == 6 and len({round(b[1], 6) for b in boxes}) == 12
    assert [t.get_text() for t in fig.legends[0].get_texts()][-1] == "reference"
    assert (tmp_path / "grid.png").stat().st_size > 50_000
    # up to STACKED_MAX muscles: one panel per quantity, as before; layout= chooses
    assert len(plot_simulation(_result(STACKED_MAX)).get_axes()) == 3
    assert len(plot_simulation(_result(2), layout="grid").thelen_panels) == 6
    assert len(plot_simulation(_result(8), layout="stacked").get_axes()) == 3
    with pytest.raises(ValueError, match="layout"):
        plot_simulation(r, layout="tiles")


def test_plot_simulation_stacked_overlays_the_reference():
    from thelen.plot import plot_simulation

    r = _result(3)
    fig = plot_simulation(r, reference=[STATES, ACTUATION])
    a, lm, ft = fig.get_axes()
    assert len(a.get_lines()) == 6 + 3 and len(lm.get_lines()) == 3 + 3 and len(ft.get_lines()) == 3 + 3
    act = read_sto(ACTUATION)
    assert np.array_equal(ft.get_lines()[3].get_ydata(), act.column(r.names[0]))
    assert ft.get_lines()[3].get_linestyle() == ":"
    t = np.linspace(0, 1, 3)
    with pytest.raises(FileFormatError, match="no reference trace"):
        plot_simulation(r, reference=StoTable.from_columns(t, {"gastroc.activation": t}))


def test_plot_comparison_grid():
    from thelen.plot import plot_comparison

    c = compare(FORWARD, STATES)
    fig = plot_comparison(c)
    panels = fig.thelen_panels
    assert len(panels) == 18 and [p.title for p in panels[::2]] == MUSCLES
    (_, _, res_y), (_, _, ref_y) = panels[1].traces
    assert np.allclose(res_y, c.result_values[("bifemlh_r", "fiber_length")] * 1000)
    assert np.allclose(ref_y, c.reference_values[("bifemlh_r", "fiber_length")] * 1000)
    assert "max |diff|" in panels[1].note and any("max |diff|" in t.get_text() for t in fig.texts)


def test_cli_simulate_reference_overlays_and_checks_before_work(tmp_path):
    out, png = tmp_path / "out.sto", tmp_path / "out.png"
    base = ["simulate", OS4 / "leg6dof9musc_RRA_adjusted.osim", "--excitation", OS4 / "leg6dof9musc_CMC_controls.xml",
            "--mtu-length", OS4 / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto", "--initial-state", STATES,
            "--muscle", "soleus_r,tib_ant_r", "--t1", 0.9, "-o", out, "-q"]
    res = run(*base, "--plot", png, "--reference", STATES, "--reference", ACTUATION)
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.exists()
    c = compare(out, STATES)
    assert c.muscles == ["soleus_r", "tib_ant_r"] and max(r.max_abs_diff for r in c.rows if r.quantity == "fiber_length") < 1e-6
    out.unlink()
    png.unlink()
    one_line_error(run(*base, "--reference", STATES), "--reference", "--plot")
    odd = tmp_path / "odd.sto"
    write_sto(odd, (np.array([0.0, 2.0]), {"other.activation": [0.0, 1.0]}))
    one_line_error(run(*base, "--plot", png, "--reference", odd), "no reference trace", "other")
    one_line_error(run(*base, "--plot", png, "--reference", tmp_path / "none.sto"), "no such file")
    assert not out.exists() and not png.exists()
