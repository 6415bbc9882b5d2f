"""The ``thelen`` command line: help texts, each command on small inputs, one-line errors, no partial outputs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import thelen
from thelen.cli import DEMO_PARAMS, demo_inputs
from thelen.io import read_osim, read_sto, write_sto

from cli_support import run_ok as run

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
BROKEN = DATA / "broken"
TRIAL = DATA / "leg6dof9musc_os2x"
MODEL = TRIAL / "leg6dof9musc_adjustedMass.osim"
CONTROLS = TRIAL / "leg6dof9musc_added_mass_controls.xml"
LENGTHS = TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto"
STATES = TRIAL / "leg6dof9musc_added_mass_states.sto"
ARM = DATA / "legacy_v20302_arm26.osim"
TRIAL_4X = DATA / "leg6dof9musc_os4x"




def assert_one_line_error(res, *needles):
    assert res.exit_code != 0
    err = res.stderr
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    assert lines[0].startswith("thelen: error: "), lines[0]
    assert "Traceback" not in res.output and res.exception is None or isinstance(res.exception, SystemExit)
    for n in needles:
        assert str(n) in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def _opensim():
    try:
        import opensim
    except ImportError as exc:
        pytest.skip(f"OpenSim Python bindings (pip install opensim) not available: {exc}")
    opensim.Logger.removeFileSink()
    return opensim


# -- help ------------------------------------------------------------------------------------
def test_main_help_lists_commands_with_examples():
    out = run("--help").output
    for cmd in ("demo", "info", "curves", "equilibrium", "simulate"):
        assert cmd in out
    assert "thelen demo -o demo.sto --plot demo.png" in out
    assert "Examples" in run("simulate", "--help").output or "Examples:" in run("simulate", "--help").output
    assert run("-h").output == out


@pytest.mark.parametrize("cmd", ["demo", "info", "curves", "equilibrium", "simulate"])
def test_command_help_has_examples(cmd):
    out = run(cmd, "--help").output
    assert "Examples:" in out and f"thelen {cmd}" in out


def test_simulate_help_documents_the_decisions():
    out = " ".join(run("simulate", "--help").output.split())
    for phrase in ("use_steps=true", "interpolated linearly", "natural cubic spline", "linear interpolation",
                   "/forceset/NAME/activation", "NAME.activation", "1e-8 s"):
        assert phrase in out, phrase


def test_version_and_python_dash_m():
    assert run("--version").output.strip() == f"thelen {thelen.__version__}"
    res = subprocess.run([sys.executable, "-m", "thelen", "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "Usage: thelen" in res.stdout


# -- demo --------------------------------------------------------------------------------------
def test_demo_prints_a_summary():
    out = run("demo").output
    for word in ("peak tendon force", "fiber length", "steps", "wall time", "soleus_r"):
        assert word in out


def test_demo_inputs_are_the_gait2392_soleus():
    params, t, u, lmt = demo_inputs()
    assert params.max_isometric_force == 3549 and params.optimal_fiber_length == 0.05
    assert params.tendon_slack_length == 0.25 and params.pennation_angle_at_optimal == 0.43633231
    assert params.vmax == 10 and params.flen == 1.8  # the seed's constants otherwise
    assert u.kind == "steps" and lmt.kind == "cubic" and t[0] == 0 and t[-1] == 1
    assert DEMO_PARAMS["max_isometric_force"] == 3549


def test_demo_writes_sto_and_png(tmp_path):
    sto, png = tmp_path / "demo.sto", tmp_path / "demo.png"
    run("demo", "-o", sto, "--plot", png)
    table = read_sto(sto)
    assert table.time[0] == 0 and table.time[-1] == 1 and len(table) == 1001
    for q in ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle"):
        assert f"/forceset/soleus_r/{q}" in table.labels
    assert len(table.labels) == len(thelen.SIM_OUTPUTS)
    # the same numbers as the Python API
    params, t, u, lmt = demo_inputs()
    r = thelen.simulate(params, t, u, lmt)
    assert np.array_equal(table.column("/forceset/soleus_r/tendon_force"), r.tendon_force)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left


# -- info ----------------------------------------------------------------------------------------
def test_info_table(tmp_path):
    out = run("info", ARM).output
    assert "20302 (2.x)" in out
    for name in read_osim(ARM).names:
        assert name in out
    assert "798.52" in out  # TRIlong's max isometric force
    assert "Unused properties" in out and "max_contraction_velocity" in out
    assert "Assumed values" in out and "Skipped" in out
    assert "opensim2: Thelen2003Muscle in a Version 20302 file (OpenSim 2.x)  (all 6 muscles)" in out


def test_info_reports_skipped_and_assumed():
    out = run("info", DATA / "mixed_v40600.osim").output
    assert "millard (Millard2012EquilibriumMuscle)" in out
    assert "activation_time_constant=0.015 [the OpenSim 4.x default]  (core_only, nested)" in out
    out = run("info", DATA / "defaults_block_v20302.osim").output
    assert "Inherited" in out


def test_info_one_muscle():
    out = run("info", ARM, "--muscle", "BRA").output
    assert "BRA" in out and "TRIlong" not in out.split("Shared")[0].split("muscle(s)")[1]


def test_info_says_which_formulation_and_why():
    out = run("info", DATA / "mixed_v40600.osim").output
    assert "opensim4: Thelen2003Muscle in a Version 40600 file (OpenSim 4.x)  (core_only, four_x_extras, nested)" in out
    assert "opensim2: Thelen2003Muscle_Deprecated (OpenSim 2.x's model) in a Version 40600 file  (deprecated)" in out
    row = next(x for x in out.splitlines() if x.startswith("deprecated "))
    assert "Thelen2003Muscle_Deprecated  opensim2" in row
    assert "Shared by the 3 opensim4 muscles:" in out and "Shared by the opensim2 muscle:" in out
    assert "Vmax=11  (four_x_extras)" in out  # a 2.x property of a 4.x muscle: unused, named


def test_info_formulation_override_wording():
    out = run("info", ARM, "--formulation", "opensim4").output
    assert "opensim4: formulation='opensim4' requested (the default for a Thelen2003Muscle in a Version 20302 file " \
           "(OpenSim 2.x) is 'opensim2')  (all 6 muscles)" in out
    assert "Vmax0=5.00000000  (all 6 muscles)" in out and "damping=0.05000000  (all 6 muscles)" in out
    assert "minimum_activation=0.01 [the OpenSim 4.6 default (not a property of the 2.x model)]" in out
    out = run("info", TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim", "--formulation", "opensim2").output
    assert "vmax0=5 [vmax / 2, OpenSim 2.x's ratio (thelen's opensim2 reading of a 4.x Thelen2003Muscle)]" in out
    assert "damping=0.05 [OpenSim 2.x's default (thelen's opensim2 reading of a 4.x Thelen2003Muscle)]" in out
    out = run("info", TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim").output
    assert "opensim4: Thelen2003Muscle in a Version 40000 file (OpenSim 4.x)  (all 9 muscles)" in out
    assert "fv_linear_extrap_threshold=0.95 [the OpenSim 4.x default]  (all 9 muscles)" in out
    assert "vmax0" not in out and "damping" not in out


@pytest.mark.parametrize("cmd", ["info", "curves", "equilibrium", "simulate"])
def test_every_model_command_takes_formulation(cmd, tmp_path):
    assert "--formulation opensim2|opensim3|opensim3.0|opensim4" in run(cmd, "--help").output
    extra = {"info": [], "curves": ["--muscle", "TRIlong", "-o", tmp_path / "c.png"],
             "equilibrium": ["--activation", "0.5", "--mtu-length", "0.25", "--muscle", "TRIlong"],
             "simulate": ["--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
                          "-o", tmp_path / "s.sto"]}[cmd]
    out = run(cmd, ARM, *extra, "--formulation", "opensim4").output
    if cmd in ("info", "simulate", "curves"):
        assert "opensim4" in out
    res = run(cmd, ARM, *extra, "--formulation", "opensim5", ok=False)
    assert res.exit_code == 2
    assert_one_line_error(res, "--formulation", "opensim5")


# -- curves ----------------------------------------------------------------------------------------
def test_curves_default_and_model(tmp_path):
    run("curves", "-o", tmp_path / "c.png")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    run("curves", ARM, "--muscle", "TRIlong", "--activation", "1", "--activation", "0.3", "-o", tmp_path / "t.svg")
    assert b"<svg" in (tmp_path / "t.svg").read_bytes()[:400]
    run("curves", ARM, "-o", tmp_path / "shared.png")  # all arm26 muscles share the constants


def test_curves_needs_a_muscle_when_constants_differ(tmp_path):
    res = run("curves", DATA / "mixed_v40600.osim", "-o", tmp_path / "c.png", ok=False)
    assert_one_line_error(res, "mixed_v40600.osim", "--muscle")
    assert not (tmp_path / "c.png").exists()


def test_curves_of_each_formulation_and_compare(tmp_path):
    out = run("curves", "--formulation", "opensim4", "-o", tmp_path / "four.png").output
    assert "(opensim4)" in out and (tmp_path / "four.png").read_bytes()[:4] == b"\x89PNG"
    out = run("curves", "--compare", "-o", tmp_path / "both.png").output
    assert "(opensim2 and opensim4)" in out and (tmp_path / "both.png").stat().st_size > 10_000
    out = run("curves", TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim", "--muscle", "soleus_r", "--compare",
              "-o", tmp_path / "sol.svg").output
    assert "(opensim2 and opensim4)" in out and b"<svg" in (tmp_path / "sol.svg").read_bytes()[:400]
    run("curves", TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim", "--compare", "-o", tmp_path / "shared.png")
    res = run("curves", "--compare", "--formulation", "opensim2", "-o", tmp_path / "x.png", ok=False)
    assert_one_line_error(res, "--compare", "--formulation")
    res = run("curves", DATA / "mixed_v40600.osim", "--formulation", "opensim2", "-o", tmp_path / "m.png", ok=False)
    assert_one_line_error(res, "curve constants", "--muscle")
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "m.png").exists()


def test_curves_mixed_formulations_need_a_muscle(tmp_path):
    res = run("curves", DATA / "mixed_v40600.osim", "-o", tmp_path / "c.png", ok=False)
    assert_one_line_error(res, "different formulations", "--muscle")
    run("curves", DATA / "mixed_v40600.osim", "--muscle", "deprecated", "--compare", "-o", tmp_path / "d.png")


# -- equilibrium ------------------------------------------------------------------------------------
def test_equilibrium_value():
    out = run("equilibrium", ARM, "--activation", "0.5", "--mtu-length", "0.25", "--muscle", "TRIlong").output
    line = next(x for x in out.splitlines() if x.startswith("TRIlong"))
    lm = float(line.split()[2])
    expect = thelen.equilibrium_fiber_length(read_osim(ARM)["TRIlong"], 0.5, 0.25)
    assert lm == pytest.approx(float(expect), abs=1e-9)


def test_equilibrium_table(tmp_path):
    out_sto = tmp_path / "eq.sto"
    out = run("equilibrium", MODEL, "--activation", "0.1", "--mtu-length", LENGTHS, "--muscle", "soleus_r,tib_ant_r",
              "-o", out_sto).output
    assert "soleus_r" in out and "tib_ant_r" in out
    table = read_sto(out_sto)
    lengths = read_sto(LENGTHS)
    assert np.array_equal(table.time, lengths.time)
    m = read_osim(MODEL)
    expect = thelen.equilibrium_fiber_length(m["soleus_r"], 0.1, lengths.muscle_column("soleus_r"))
    assert np.allclose(table.column("/forceset/soleus_r/fiber_length"), expect, rtol=0, atol=1e-12)


def test_equilibrium_formulation(tmp_path):
    out = run("equilibrium", ARM, "--activation", "0.5", "--mtu-length", "0.25", "--muscle", "TRIlong",
              "--formulation", "opensim4").output
    line = next(x for x in out.splitlines() if x.startswith("TRIlong"))
    assert line.split()[-1] == "opensim4"
    expect = thelen.equilibrium_fiber_length(read_osim(ARM, formulation="opensim4")["TRIlong"], 0.5, 0.25)
    assert float(line.split()[2]) == pytest.approx(float(expect), abs=1e-9)
    assert float(expect) != pytest.approx(float(thelen.equilibrium_fiber_length(read_osim(ARM)["TRIlong"], 0.5, 0.25)),
                                          abs=1e-6)


def test_equilibrium_mixed_model_uses_each_formulation():
    m = read_osim(DATA / "mixed_v40600.osim")
    out = run("equilibrium", DATA / "mixed_v40600.osim", "--activation", "0.3", "--mtu-length", "0.35").output
    for name in m.names:
        line = next(x for x in out.splitlines() if x.startswith(name + " "))
        assert line.split()[-1] == m.formulation[name][0]
        assert float(line.split()[2]) == pytest.approx(float(thelen.equilibrium_fiber_length(m[name], 0.3, 0.35)), abs=1e-9)


def test_equilibrium_method_opensim(tmp_path):
    model = TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim"
    lengths = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto"
    speeds = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"
    out = run("equilibrium", model, "--activation", "0.2", "--mtu-length", "0.35", "--muscle", "soleus_r",
              "--method", "opensim", "--mtu-speed", "0.1").output
    assert out.startswith("OpenSim 4.6's initial fiber equilibrium") and "speed 0.1 m/s" in out
    line = next(x for x in out.splitlines() if x.startswith("soleus_r"))
    p = read_osim(model)["soleus_r"]
    expect = thelen.equilibrium_fiber_length(p, 0.2, 0.35, 0.1, method="opensim")
    assert float(line.split()[2]) == pytest.approx(float(expect), abs=1e-9)
    assert float(expect) != pytest.approx(float(thelen.equilibrium_fiber_length(p, 0.2, 0.35)), abs=1e-7)
    # a table of lengths and one of speeds, row by row
    sto = tmp_path / "eq.sto"
    run("equilibrium", model, "--activation", "0.2", "--mtu-length", lengths, "--muscle", "soleus_r,tib_ant_r",
        "--method", "opensim", "--mtu-speed", speeds, "-o", sto)
    table, lt, st = read_sto(sto), read_sto(lengths), read_sto(speeds)
    assert table.metadata["method"] == "opensim" and "soleus_r: opensim4" in table.metadata["formulation"]
    want = thelen.equilibrium_fiber_length(read_osim(model)["tib_ant_r"], 0.2, lt.column("tib_ant_r"),
                                           st.column("tib_ant_r"), method="opensim")
    assert np.allclose(table.column("/forceset/tib_ant_r/fiber_length"), want, rtol=0, atol=1e-15)
    # opensim2 muscles cannot use it; --mtu-speed is for --method opensim
    res = run("equilibrium", ARM, "--activation", "0.5", "--mtu-length", "0.25", "--method", "opensim", ok=False)
    assert_one_line_error(res, "--method opensim", "opensim2: TRIlong", "--formulation opensim4")
    res = run("equilibrium", model, "--activation", "0.5", "--mtu-length", "0.25", "--mtu-speed", "0.1", ok=False)
    assert_one_line_error(res, "--mtu-speed", "--method opensim")
    res = run("equilibrium", model, "--activation", "0.5", "--mtu-length", "0.4", "--method", "opensim",
              "--mtu-speed", speeds, ok=False)
    assert_one_line_error(res, "--mtu-speed FILE.sto needs a --mtu-length table")


# -- simulate ----------------------------------------------------------------------------------------
def test_simulate_the_trial_writes_the_4x_labels(tmp_path):
    out, png = tmp_path / "out.sto", tmp_path / "out.png"
    res = run("simulate", MODEL, "--muscle", "soleus_r", "--muscle", "tib_ant_r", "--excitation", CONTROLS,
              "--mtu-length", LENGTHS, "--initial-state", STATES, "-o", out, "--plot", png)
    assert "soleus_r" in res.output and "wrote" in res.output
    table = read_sto(out)
    from thelen.cli import DEFAULT_OUTPUTS  # by default the states, the forces and the inputs (docs/speed.md)

    assert table.labels == [f"/forceset/{name}/{q}" for name in ("soleus_r", "tib_ant_r") for q in DEFAULT_OUTPUTS]
    assert table.labels[:5] == [f"/forceset/soleus_r/{q}" for q in
                                ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle")]
    assert table.metadata["outputs"] == ",".join(DEFAULT_OUTPUTS)
    assert png.exists() and png.stat().st_size > 10_000
    run("simulate", MODEL, "--muscle", "soleus_r,tib_ant_r", "--excitation", CONTROLS, "--mtu-length", LENGTHS,
        "--initial-state", STATES, "-o", out, "--outputs", "all", "-q")
    every = read_sto(out)
    for name in ("soleus_r", "tib_ant_r"):
        for q in thelen.SIM_OUTPUTS:
            assert f"/forceset/{name}/{q}" in every.labels
    assert "outputs" not in every.metadata
    assert np.array_equal(every.data[:, [every.labels.index(c) for c in table.labels]], table.data)  # the same bits


def test_simulate_all_muscles_by_default_on_a_dt_grid(tmp_path):
    out = tmp_path / "out.sto"
    run("simulate", MODEL, "--excitation", CONTROLS, "--mtu-length", LENGTHS, "--t0", "0.9", "--t1", "1.0",
        "--dt", "0.01", "-o", out, "-q")
    table = read_sto(out)
    assert np.allclose(table.time, np.linspace(0.9, 1.0, 11), atol=1e-12, rtol=0)
    assert {lab.split("/")[2] for lab in table.labels} == set(read_osim(MODEL).names)


def test_simulate_equilibrium_start_and_values(tmp_path):
    out = tmp_path / "out.sto"
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.2", "-o", out)
    table = read_sto(out)
    assert table.time[0] == 0 and table.time[-1] == 0.2 and len(table) == 201  # 1 ms default grid
    v = table.column("/forceset/TRIlong/fiber_velocity")
    assert abs(v[0]) < 1e-9  # isometric start
    lm0 = thelen.equilibrium_fiber_length(read_osim(ARM)["TRIlong"], 0.3, 0.27)
    assert table.column("/forceset/TRIlong/fiber_length")[0] == pytest.approx(float(lm0), abs=1e-15)


def test_simulate_excitation_sto_is_interpolated_linearly(tmp_path):
    exc = tmp_path / "controls.sto"
    write_sto(exc, ([0.0, 0.1, 0.2], {"TRIlong.excitation": [0.1, 0.5, 0.2], "BRA": [0.2, 0.2, 0.2]}))
    out = tmp_path / "out.sto"
    run("simulate", ARM, "--muscle", "TRIlong,BRA", "--excitation", exc, "--mtu-length", "0.25", "--dt", "0.05",
        "-o", out, "-q")
    u = read_sto(out).column("/forceset/TRIlong/excitation")
    assert np.allclose(u, [0.1, 0.3, 0.5, 0.35, 0.2], atol=1e-15)


def test_simulate_mixed_step_and_linear_controls(tmp_path):
    out = tmp_path / "out.sto"
    run("simulate", ARM, "--muscle", "TRIlong,TRIlat,BRA", "--excitation", DATA / "controls_linear.xml",
        "--mtu-length", "0.25", "-o", out, "-q")
    table = read_sto(out)
    controls = thelen.io.read_controls(DATA / "controls_linear.xml")
    for name in ("TRIlong", "TRIlat"):
        sig = thelen.io.controls_for(controls, name)
        assert np.allclose(table.column(f"/forceset/{name}/excitation"), sig(table.time), atol=1e-15)


def test_simulate_step_excitation_at_a_constant_length(tmp_path):
    """A trial step that leaves the domain after a quiet stretch is rejected and shortened, not fatal."""
    controls = tmp_path / "c.xml"
    controls.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<OpenSimDocument Version="20302"><ControlSet name="c"><objects>'
        '<ControlLinear name="TRIlong.excitation"><use_steps>true</use_steps><x_nodes>'
        + "".join(f"<ControlLinearNode><t>{t}</t><value>{v}</value></ControlLinearNode>"
                  for t, v in ((0, 0.05), (0.1, 0.05), (0.3, 0.8)))
        + "</x_nodes></ControlLinear></objects></ControlSet></OpenSimDocument>\n")
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", controls, "--mtu-length", "0.3", "-o", tmp_path / "o.sto")


def test_initial_state_between_rows_is_interpolated(tmp_path):
    states = read_sto(STATES)
    t0 = 0.5 * (states.time[1] + states.time[2])
    out = tmp_path / "out.sto"
    res = run("simulate", MODEL, "--muscle", "soleus_r", "--excitation", CONTROLS, "--mtu-length", LENGTHS,
              "--initial-state", STATES, "--t0", repr(float(t0)), "-o", out)
    assert "interpolated linearly" in res.stderr
    a = read_sto(out).column("/forceset/soleus_r/activation")[0]
    col = states.muscle_column("soleus_r", "activation")
    assert a == pytest.approx(0.5 * (col[1] + col[2]), abs=1e-15)


def test_initial_state_4x_labels(tmp_path):
    states = tmp_path / "states.sto"
    write_sto(states, ([0.0, 1.0], {"/forceset/TRIlong/activation": [0.2, 0.2], "/forceset/TRIlong/fiber_length": [0.15, 0.15]}))
    out = tmp_path / "out.sto"
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.2", "--mtu-length", "0.28", "--initial-state", states,
        "--t1", "0.1", "-o", out, "-q")
    t = read_sto(out)
    assert t.column("/forceset/TRIlong/activation")[0] == 0.2 and t.column("/forceset/TRIlong/fiber_length")[0] == 0.15


def test_simulate_reports_the_formulation(tmp_path):
    out = tmp_path / "out.sto"
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
              "-o", out)
    assert "opensim2: Thelen2003Muscle in a Version 20302 file (OpenSim 2.x)  (the muscle)" in res.output
    assert read_sto(out).metadata["formulation"] == "opensim2 (Thelen2003Muscle in a Version 20302 file (OpenSim 2.x))"
    res = run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
              "-o", out, "--formulation", "opensim4", "--outputs", "all")
    assert "opensim4: formulation='opensim4' requested" in res.output
    table = read_sto(out)
    assert table.metadata["formulation"].startswith("opensim4 (formulation='opensim4' requested")
    assert len(table.labels) == len(thelen.SIM_OUTPUTS_OPENSIM4)
    p = read_osim(ARM, formulation="opensim4")["TRIlong"]
    # without --initial-state the start is OpenSim's (4.6's computeInitialFiberEquilibrium, at speed 0 here)
    lm0 = thelen.equilibrium_fiber_length(p, 0.3, 0.27, mtu_speed=0.0, method="opensim")
    assert table.column("/forceset/TRIlong/fiber_length")[0] == float(lm0)
    run("simulate", ARM, "--muscle", "TRIlong", "--excitation", "0.3", "--mtu-length", "0.27", "--t1", "0.05",
        "-o", out, "--formulation", "opensim4", "--start", "equilibrium")
    lm0 = thelen.equilibrium_fiber_length(p, 0.3, 0.27)
    assert read_sto(out).column("/forceset/TRIlong/fiber_length")[0] == pytest.approx(float(lm0), abs=1e-15)


def test_simulate_a_model_of_both_formulations(tmp_path):
    out, png = tmp_path / "out.sto", tmp_path / "out.png"
    res = run("simulate", DATA / "mixed_v40600.osim", "--excitation", "0.3", "--mtu-length", "0.35", "--t1", "0.05",
              "-o", out, "--plot", png, "--outputs", "all")
    m = read_osim(DATA / "mixed_v40600.osim")
    for name in m.names:
        assert any(x.startswith(name + " ") and x.split()[-1] == m.formulation[name][0] for x in res.output.splitlines())
    table = read_sto(out)
    # each muscle's own quantities, in the model's order
    assert [lab.split("/")[2] for lab in table.labels][::len(thelen.SIM_OUTPUTS_OPENSIM4)][:2] == ["core_only", "four_x_extras"]
    assert sum(lab.startswith("/forceset/deprecated/") for lab in table.labels) == len(thelen.SIM_OUTPUTS)
    assert sum(lab.startswith("/forceset/nested/") for lab in table.labels) == len(thelen.SIM_OUTPUTS_OPENSIM4)
    assert "deprecated: opensim2" in table.metadata["formulation"] and "nested: opensim4" in table.metadata["formulation"]
    t = table.time
    r = thelen.simulate(m["deprecated"], t, 0.3, 0.35)
    assert np.allclose(table.column("/forceset/deprecated/tendon_force"), r.tendon_force, rtol=1e-12, atol=0)
    assert png.stat().st_size > 10_000


def test_simulate_mtu_speed_makes_a_hermite_length(tmp_path):
    lengths = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto"
    speeds = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"
    (tmp_path / "ok").mkdir()
    out = tmp_path / "ok" / "out.sto"
    run("simulate", TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim", "--muscle", "soleus_r", "--excitation",
        TRIAL_4X / "leg6dof9musc_CMC_controls.xml", "--mtu-length", lengths, "--mtu-speed", speeds,
        "--t0", "0.9", "--t1", "1.0", "-o", out, "-q")
    table, lt, st = read_sto(out), read_sto(lengths), read_sto(speeds)
    inside = (lt.time > 0.9) & (lt.time < 1.0)
    assert np.allclose(table.column("/forceset/soleus_r/mtu_length")[1:-1], lt.column("soleus_r")[inside], rtol=0, atol=1e-15)
    assert np.allclose(table.column("/forceset/soleus_r/mtu_speed")[1:-1], st.column("soleus_r")[inside], rtol=0, atol=1e-12)
    assert table.metadata["mtu_speed"] == str(speeds)
    res = _sim(tmp_path, "--mtu-speed", speeds, "--mtu-length", "0.3")
    assert_one_line_error(res, "--mtu-speed", "table")
    res = _sim(tmp_path, "--mtu-speed", "0.1")
    assert_one_line_error(res, "--mtu-speed")
    short = tmp_path / "speeds.sto"
    write_sto(short, ([0.83, 1.3], {m: [0.0, 0.0] for m in read_osim(MODEL).names}))
    res = _sim(tmp_path, "--mtu-speed", short)
    assert_one_line_error(res, "speeds.sto", "times are not those of")


def test_output_is_readable_by_opensim(tmp_path):
    osim = _opensim()
    out = tmp_path / "out.sto"
    run("demo", "-o", out)
    st = osim.Storage(str(out))
    assert st.getSize() == 1001
    labels = st.getColumnLabels()
    assert labels.get(1) == "/forceset/soleus_r/activation"


# -- errors: one line, the file named, exit status != 0, nothing written -------------------------------
def _sim(tmp_path, *over, model=MODEL):
    args = {"--excitation": CONTROLS, "--mtu-length": LENGTHS}
    extra = list(over)
    for k in list(args):
        if k in extra:
            i = extra.index(k)
            args[k] = extra[i + 1]
            del extra[i : i + 2]
    cmd = ["simulate", model, *[x for kv in args.items() for x in kv], *extra, "-o", tmp_path / "out.sto",
           "--plot", tmp_path / "out.png"]
    res = run(*cmd, ok=False)
    assert not (tmp_path / "out.sto").exists() and not (tmp_path / "out.png").exists()
    assert not list(tmp_path.glob(".*tmp")), "a temporary file was left behind"
    return res


def test_error_missing_model(tmp_path):
    assert_one_line_error(_sim(tmp_path, model=tmp_path / "nope.osim"), "nope.osim", "no such file")
    assert_one_line_error(run("info", "nope.osim", ok=False), "nope.osim", "no such file")


def test_error_missing_inputs(tmp_path):
    assert_one_line_error(_sim(tmp_path, "--excitation", tmp_path / "c.xml"), "c.xml", "no such file")
    assert_one_line_error(_sim(tmp_path, "--mtu-length", tmp_path / "l.sto"), "l.sto", "no such file")
    assert_one_line_error(_sim(tmp_path, "--initial-state", tmp_path / "s.sto"), "s.sto", "no such file")


def test_error_malformed_xml(tmp_path):
    assert_one_line_error(_sim(tmp_path, model=BROKEN / "truncated.osim"), "truncated.osim", "malformed XML")
    assert_one_line_error(_sim(tmp_path, "--excitation", BROKEN / "controls_truncated.xml"), "controls_truncated.xml")
    assert_one_line_error(_sim(tmp_path, "--excitation", BROKEN / "controls_bad_value.xml"), "controls_bad_value.xml")


@pytest.mark.parametrize("name", ["short_row.sto", "nonnumeric.sto", "no_endheader.sto", "time_decreasing.sto"])
def test_error_malformed_table(tmp_path, name):
    assert_one_line_error(_sim(tmp_path, "--mtu-length", BROKEN / name), name)


def test_error_unknown_muscle(tmp_path):
    line = assert_one_line_error(_sim(tmp_path, "--muscle", "soleus_l"), "soleus_l", MODEL.name)
    assert "soleus_r" in line  # the suggestion / the available muscles
    assert_one_line_error(run("info", MODEL, "--muscle", "nope", ok=False), "nope")


def test_error_no_control_for_a_muscle(tmp_path):
    res = run("simulate", ARM, "--muscle", "TRImed", "--excitation", DATA / "controls_linear.xml", "--mtu-length", "0.3",
              "-o", tmp_path / "o.sto", ok=False)
    assert_one_line_error(res, "controls_linear.xml", "no control for muscle 'TRImed'", "TRIlong.excitation")
    assert not (tmp_path / "o.sto").exists()


def test_error_table_without_the_columns(tmp_path):
    # a lengths table for other muscles
    other = tmp_path / "lengths.sto"
    write_sto(other, ([0.0, 1.0], {"muscle1": [0.3, 0.3]}))
    assert_one_line_error(_sim(tmp_path, "--mtu-length", other), "lengths.sto", "bifemlh_r")
    # a states table without fiber lengths
    states = tmp_path / "states.sto"
    write_sto(states, ([0.83, 1.3], {f"{m}.activation": [0.1, 0.1] for m in read_osim(MODEL).names}))
    assert_one_line_error(_sim(tmp_path, "--initial-state", states), "states.sto", "fiber_length")
    # an excitation table without the muscle
    exc = tmp_path / "exc.sto"
    write_sto(exc, ([0.83, 1.3], {"FX": [0.1, 0.1]}))
    assert_one_line_error(_sim(tmp_path, "--excitation", exc), "exc.sto", "bifemlh_r")


def test_error_times_do_not_cover_the_span(tmp_path):
    assert_one_line_error(_sim(tmp_path, "--t1", "2.0"), "do not cover", "[0.83, 2] s")
    assert_one_line_error(_sim(tmp_path, "--t0", "0.5"), "do not cover")
    states = tmp_path / "states.sto"
    write_sto(states, ([1.0, 1.1], {**{f"{m}.activation": [0.1, 0.1] for m in read_osim(MODEL).names},
                                    **{f"{m}.fiber_length": [0.1, 0.1] for m in read_osim(MODEL).names}}))
    assert_one_line_error(_sim(tmp_path, "--initial-state", states), "states.sto", "t0 = 0.83")


def test_error_bad_values(tmp_path):
    assert_one_line_error(_sim(tmp_path, "--excitation", "1.5"), "--excitation", "[0, 1]")
    assert_one_line_error(_sim(tmp_path, "--mtu-length", "-1"), "--mtu-length")
    assert_one_line_error(_sim(tmp_path, "--t0", "1.1", "--t1", "1.0"), "t1")
    assert_one_line_error(_sim(tmp_path, "--dt", "0"), "--dt")


def test_error_output_folder_missing(tmp_path):
    res = run("demo", "-o", tmp_path / "no" / "demo.sto", ok=False)
    assert_one_line_error(res, "does not exist")
    res = run("demo", "--plot", tmp_path / "demo.txt", ok=False)
    assert_one_line_error(res, "demo.txt", ".png")


def test_usage_errors_are_one_line_too():
    res = run("simulate", MODEL, ok=False)
    assert res.exit_code == 2
    assert_one_line_error(res, "--excitation")
    res = run("frobnicate", ok=False)
    assert res.exit_code == 2
    assert_one_line_error(res, "frobnicate")


def test_error_subprocess_has_no_traceback(tmp_path):
    env = {**os.environ}
    env.pop("THELEN_TRACEBACK", None)
    res = subprocess.run([sys.executable, "-m", "thelen", "info", str(tmp_path / "missing.osim")], capture_output=True,
                         text=True, timeout=60, env=env)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [f"thelen: error: {tmp_path / 'missing.osim'}: no such file (the model)"]
    assert res.stdout == ""


def test_simulate_takes_opensim4_excitations_outside_0_1(tmp_path):
    """OpenSim 4.6 uses an opensim4 muscle's excitation as given: the CLI
    takes 1.2 for it, and refuses it for the same muscle read as opensim2."""
    model = TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim"
    out = tmp_path / "u12.sto"
    run("simulate", model, "--muscle", "soleus_r", "--excitation", "1.2", "--mtu-length", "0.3", "--t1", "0.05", "-o", out)
    table = thelen.io.read_sto(out)
    assert np.all(table.muscle_column("soleus_r", "excitation") == 1.2)
    bad = run("simulate", model, "--formulation", "opensim2", "--muscle", "soleus_r", "--excitation", "1.2",
              "--mtu-length", "0.3", "--t1", "0.05", "-o", tmp_path / "no.sto", ok=False)
    assert bad.exit_code == 1 and "--excitation must be in [0, 1], got 1.2" in bad.output
    assert not (tmp_path / "no.sto").exists()


# -- a 3.x model file: opensim3 by default, every command (docs/trials.md) -----------------------------------
def _tug(tmp_path, version="30000"):
    path = tmp_path / f"tug_{version}.osim"
    path.write_text((DATA / "Tug_of_War.osim").read_text().replace('Version="40000"', f'Version="{version}"'))
    return path


def test_a_3x_model_file_is_opensim3_and_says_why(tmp_path):
    out = " ".join(run("info", _tug(tmp_path)).output.split())
    assert "opensim3: Thelen2003Muscle in a Version 30000 file (OpenSim 3.x: every 3.x release writes 30000" in out
    assert "cannot tell 3.0 from 3.1-3.3" in out and "formulation opensim3.0 follows OpenSim 3.0" in out
    out = run("info", _tug(tmp_path), "--formulation", "opensim3.0").output
    assert "opensim3.0: formulation='opensim3.0' requested (the default for a Thelen2003Muscle in a Version 30000" in out
    assert "opensim4: Thelen2003Muscle in a Version 30513 file" in run("info", _tug(tmp_path, "30513")).output
    assert "opensim3: Thelen2003Muscle in a Version 30512 file" in run("info", _tug(tmp_path, "30512")).output


def test_equilibrium_opensim_takes_3x_muscles(tmp_path):
    out = run("equilibrium", _tug(tmp_path), "--activation", "0.5", "--mtu-length", "0.31", "--method", "opensim").output
    assert out.startswith("OpenSim 3.x's initial fiber equilibrium") and "opensim3" in out
    p = read_osim(_tug(tmp_path))["muscle1"]
    assert f"{float(thelen.equilibrium_fiber_length(p, 0.5, 0.31, 0.0, method='opensim')):.9f}" in out


def test_simulate_a_3x_model_starts_as_3x_did(tmp_path):
    out = tmp_path / "o.sto"
    run("simulate", _tug(tmp_path), "--excitation", "0", "--mtu-length", "0.31", "--t1", "0.01", "-o", out, "-q")
    table = read_sto(out)
    assert table.metadata["formulation"].startswith("opensim3 (Thelen2003Muscle in a Version 30000 file")
    assert table.column("/forceset/muscle1/activation")[0] == 0.01  # the excitation 0 clamped and written back
    assert "clamped to [minimum_activation, 1]" in table.metadata["initial_state"]
