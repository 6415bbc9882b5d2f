"""thelen.io.mtu_lengths / ``thelen mtu-lengths``: muscle-tendon lengths and speeds from joint kinematics,
through OpenSim 4.6's own path geometry, checked against OpenSim 4.6's MuscleAnalysis output of a CMC trial.

The trial (tests/data/leg6dof9musc_os4x, tests/data/ATTRIBUTION.md): CMC's coordinates as a ``.mot``
(``leg6dof9musc_CMC_Kinematics_q.sto``, degrees, 8 decimals), its states (``_CMC_states.sto``: the
coordinates in radians and their speeds), and the lengths and lengthening speeds that OpenSim 4.6
computed from those states (``_MuscleTendonLength_opensim46.sto``, ``_LengtheningSpeed_opensim46.sto``,
10 significant digits). Measured: from the states (their own speeds) lengths and speeds agree to 5e-11;
from the ``.mot`` lengths agree to 5.2e-10 m, and speeds obtained by differentiating the coordinates
(the motion has none) within 1.1e-3 m/s (spline; RMS 3.0e-5) or 3.0e-3 m/s (central differences; RMS
2.1e-4) of OpenSim's from the exact coordinate speeds: the ankle's speed changes by 1.3 rad/s within
3 ms near t = 0.952 s, which no differentiation of samples recovers exactly.

The opensim tests skip only when the ``opensim`` package cannot be imported (``make setup`` installs it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from cli_support import one_line_error, run
from thelen.errors import FileFormatError, UnknownMuscleError
from thelen.io import StoTable, read_sto

DATA = Path(__file__).resolve().parent / "data"
OS4 = DATA / "leg6dof9musc_os4x"
MODEL = OS4 / "leg6dof9musc_RRA_adjusted.osim"
MOT = OS4 / "leg6dof9musc_CMC_Kinematics_q.sto"
STATES = OS4 / "leg6dof9musc_CMC_states.sto"
LENGTHS = OS4 / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto"
SPEEDS = OS4 / "leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"
CONTROLS = OS4 / "leg6dof9musc_CMC_controls.xml"
ARM = DATA / "models" / "arm26.osim"
MUSCLES = ["bifemlh_r", "bifemsh_r", "glut_max2_r", "psoas_r", "rect_fem_r", "vas_int_r", "med_gas_r", "soleus_r",
           "tib_ant_r"]



def test_without_opensim_a_one_line_error_naming_the_extra(monkeypatch, tmp_path):
    """Runs everywhere: the opensim package hidden, the library and the CLI say what to install."""
    from thelen.io import mtu_lengths

    monkeypatch.setitem(sys.modules, "opensim", None)  # import opensim -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'thelen\[opensim\]'"):
        mtu_lengths(MODEL, MOT)
    one_line_error(run("mtu-lengths", MODEL, MOT, "-o", tmp_path / "unused.sto"), "thelen[opensim]")
    assert not (tmp_path / "unused.sto").exists()


@pytest.fixture(scope="module")
def opensim():
    try:
        import opensim as osim
    except ImportError as exc:  # pragma: no cover - make setup installs it
        pytest.skip(f"the opensim package (pip install 'thelen[opensim]') cannot be imported: {exc}")
    return osim


@pytest.fixture(scope="module")
def reference():
    lt, st = read_sto(LENGTHS), read_sto(SPEEDS)
    return lt.time, np.array([lt.column(m) for m in MUSCLES]), np.array([st.column(m) for m in MUSCLES])


def test_from_the_mot_as_opensims_muscle_analysis(opensim, reference):
    from thelen.io import MtuLengths, mtu_lengths

    t, lengths, speeds = reference
    r = mtu_lengths(MODEL, MOT)
    assert isinstance(r, MtuLengths) and r.names == MUSCLES and np.array_equal(r.t, t)
    assert r.mtu_length.shape == r.mtu_speed.shape == (9, 427)
    assert "degrees to radians" in " ".join(r.notes) and "spline" in r.speed_source
    assert np.abs(r.mtu_length - lengths).max() < 1e-9  # measured 5.2e-10 m
    err = np.abs(r.mtu_speed - speeds)
    assert err.max() < 1.5e-3 and np.sqrt(np.mean(err**2)) < 5e-5  # measured 1.1e-3, RMS 3.0e-5 m/s
    c = mtu_lengths(MODEL, MOT, speed_method="central")
    assert np.array_equal(c.mtu_length, r.mtu_length) and "finite differences" in c.speed_source
    err = np.abs(c.mtu_speed - speeds)
    assert err.max() < 4e-3 and np.sqrt(np.mean(err**2)) < 3e-4  # measured 3.0e-3, RMS 2.1e-4 m/s
    # the same motion in radians (inDegrees=no) gives the same lengths
    mot = read_sto(MOT)
    rotational = ["pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    data = mot.data.copy()
    for name in rotational:
        data[:, mot.labels.index(name)] = np.radians(data[:, mot.labels.index(name)])
    rad = StoTable(mot.time, data, mot.labels, metadata={"inDegrees": "no"}, in_degrees=False)
    assert np.abs(mtu_lengths(MODEL, rad).mtu_length - r.mtu_length).max() < 1e-12


def test_from_states_with_their_speeds(opensim, reference):
    from thelen.io import mtu_lengths

    t, lengths, speeds = reference
    r = mtu_lengths(MODEL, STATES, ["soleus_r", "bifemlh_r"])
    assert r.names == ["soleus_r", "bifemlh_r"] and "speeds in" in r.speed_source
    idx = [MUSCLES.index("soleus_r"), MUSCLES.index("bifemlh_r")]
    assert np.abs(r.mtu_length - lengths[idx]).max() < 1e-10  # the files' 10 digits
    assert np.abs(r.mtu_speed - speeds[idx]).max() < 1e-10
    with pytest.raises(FileFormatError, match="speed_method 'motion': no speed column for coordinates pelvis_tilt"):
        mtu_lengths(MODEL, MOT, speed_method="motion")


def test_write_both_tables_and_read_them_back(opensim, tmp_path):
    from thelen.io import mtu_lengths

    r = mtu_lengths(MODEL, MOT, "soleus_r")
    a, b = tmp_path / "len.sto", tmp_path / "spd.sto"
    assert r.write(a, b) == [a, b]
    la, sb = read_sto(a), read_sto(b)
    assert la.labels == sb.labels == ["soleus_r"] and np.array_equal(la.column("soleus_r"), r.mtu_length[0])
    assert np.array_equal(sb.column("soleus_r"), r.mtu_speed[0]) and "OpenSim" in la.metadata["computed_by"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["len.sto", "spd.sto"]  # no temporary files left
    with pytest.raises(ValueError, match="both be written"):
        r.write(a, a)


def test_bad_input_is_a_clear_error(opensim, tmp_path):
    from thelen.io import mtu_lengths

    with pytest.raises(UnknownMuscleError, match="no muscle 'gastroc'.*soleus_r"):
        mtu_lengths(MODEL, MOT, ["gastroc"])
    with pytest.raises(ValueError, match="given twice"):
        mtu_lengths(MODEL, MOT, ["soleus_r", "soleus_r"])
    with pytest.raises(ValueError, match="speed_method"):
        mtu_lengths(MODEL, MOT, speed_method="gcv")
    # a motion for another model: every coordinate named, and said
    with pytest.raises(FileFormatError, match="r_shoulder_elev, r_elbow_flex of the model.*another model") as e:
        mtu_lengths(ARM, MOT)
    assert "pelvis_tilt" in str(e.value)  # the motion's columns
    mot = read_sto(MOT)
    keep = [j for j, x in enumerate(mot.labels) if x != "knee_angle_r"]
    short = StoTable(mot.time, mot.data[:, keep], [mot.labels[j] for j in keep], in_degrees=True,
                     metadata={"inDegrees": "yes"}, name="ik")
    with pytest.raises(FileFormatError, match="the motion table 'ik': no column for coordinate knee_angle_r of the model") as e:
        mtu_lengths(MODEL, short)
    assert "another model" not in str(e.value)
    # times that do not increase: in a file (read_sto names the line), in a table (the row)
    lines = MOT.read_text().splitlines()
    head = next(i for i, x in enumerate(lines) if x.startswith("time")) + 1
    lines[head + 2], lines[head + 3] = lines[head + 3], lines[head + 2]
    bad = tmp_path / "swapped.mot"
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match=f"{bad.name}: line {head + 4}: time .* does not increase"):
        mtu_lengths(MODEL, bad)
    t = mot.time.copy()
    t[5] = t[4]
    with pytest.raises(FileFormatError, match="row 6: time .* does not increase"):
        mtu_lengths(MODEL, StoTable(t, mot.data, mot.labels, in_degrees=True))
    data = mot.data.copy()
    data[7, mot.labels.index("hip_flexion_r")] = np.nan
    with pytest.raises(FileFormatError, match="column 'hip_flexion_r', row 8 .*not a finite"):
        mtu_lengths(MODEL, StoTable(mot.time, data, mot.labels, in_degrees=True))
    # no inDegrees line and angles beyond 2 pi: most likely degrees, refused
    with pytest.raises(FileFormatError, match="no inDegrees line and rotational coordinate .* more than 2 pi"):
        mtu_lengths(MODEL, StoTable(mot.time, mot.data, mot.labels))
    with pytest.raises(FileFormatError, match="OpenSim cannot read the model"):
        mtu_lengths(DATA / "broken" / "truncated.osim", MOT)
    with pytest.raises(FileFormatError, match="no such file"):
        mtu_lengths(tmp_path / "none.osim", MOT)


def test_quiet_no_opensim_log_and_the_level_kept(opensim, tmp_path, monkeypatch, capfd):
    from thelen.io import mtu_lengths

    monkeypatch.chdir(tmp_path)
    before = opensim.Logger.getLevelString()
    try:
        opensim.Logger.setLevelString("error")
        mtu_lengths(MODEL, MOT, "soleus_r")
        out = capfd.readouterr()
        assert out.out == "" and out.err == "" and not (tmp_path / "opensim.log").exists()
        assert opensim.Logger.getLevelString().lower() == "error"
    finally:
        opensim.Logger.setLevelString(before if before.lower() != "info" else "warn")


def test_cli_three_commands_mtu_lengths_simulate_compare(opensim, tmp_path):
    """The flow of docs/workflow.md: kinematics -> lengths and speeds -> simulation -> comparison with OpenSim's states."""
    lengths, speeds, out = tmp_path / "lengths.sto", tmp_path / "speeds.sto", tmp_path / "out.sto"
    res = run("mtu-lengths", MODEL, MOT, "-o", lengths, "--speed-output", speeds)
    assert res.exit_code == 0, res.output
    assert "9 muscle(s)" in res.stdout and "spline" in res.stdout and f"wrote {lengths} and {speeds}" in res.stdout
    res = run("simulate", MODEL, "--excitation", CONTROLS, "--mtu-length", lengths, "--mtu-speed", speeds,
              "--initial-state", STATES, "-o", out, "-q")
    assert res.exit_code == 0, res.output
    res = run("compare", out, STATES, "--quantity", "fiber_length")
    assert res.exit_code == 0, res.output
    rows = [ln.split() for ln in res.stdout.splitlines()[3:]]
    assert [r[0] for r in rows] == MUSCLES
    # the same as simulating from OpenSim's own lengths and speeds (test_trial_os3x_os4x: < 1e-6 m)
    assert max(float(r[2]) for r in rows) < 1e-6


def test_cli_errors_and_no_partial_output(opensim, tmp_path):
    out = tmp_path / "lengths.sto"
    one_line_error(run("mtu-lengths", ARM, MOT, "-o", out), "r_shoulder_elev", "another model")
    one_line_error(run("mtu-lengths", MODEL, MOT, "-o", out, "--muscle", "gastroc"), "gastroc")
    one_line_error(run("mtu-lengths", MODEL, MOT, "-o", MOT), "refusing to overwrite")
    one_line_error(run("mtu-lengths", MODEL, tmp_path / "none.mot", "-o", out), "no such file")
    one_line_error(run("mtu-lengths", MODEL, MOT, "-o", out, "--speed-output", out), "refusing to overwrite")
    assert not out.exists()
    assert "Examples" in run("mtu-lengths", "--help").output and "mtu-lengths" in run("--help").output


# -- a lying inDegrees header -----------------------------------------------------------------------------------
def _lying_copy(tmp_path):
    """CMC's coordinates in degrees under a header that says inDegrees=no, as some OpenSim versions wrote them."""
    text = MOT.read_text()
    assert "inDegrees=yes" in text
    lying = tmp_path / "lying_Kinematics_q.sto"
    lying.write_text(text.replace("inDegrees=yes", "inDegrees=no"))
    return lying


def test_a_lying_indegrees_header_is_refused_naming_the_file_column_and_fix(opensim, tmp_path):
    """Before: read as radians, lengthening speeds of 15 m/s, exit 0. Now a FileFormatError."""
    from thelen.io import mtu_lengths

    lying = _lying_copy(tmp_path)
    with pytest.raises(FileFormatError) as ei:
        mtu_lengths(MODEL, lying)
    msg = str(ei.value)
    assert str(lying) in msg and "the header says inDegrees=no" in msg and "column 'knee_angle_r'" in msg
    assert "cannot be radians" in msg and "--in-degrees yes" in msg and "in_degrees=True" in msg
    # the CLI: one line, nothing written
    out = tmp_path / "lengths.sto"
    one_line_error(run("mtu-lengths", MODEL, lying, "-o", out), str(lying), "knee_angle_r", "--in-degrees yes")
    assert not out.exists()


def test_in_degrees_overrides_the_header(opensim, reference, tmp_path):
    from thelen.io import mtu_lengths

    lying = _lying_copy(tmp_path)
    r = mtu_lengths(MODEL, lying, in_degrees=True)
    assert np.array_equal(r.mtu_length, mtu_lengths(MODEL, MOT).mtu_length)
    assert any("in_degrees=True overrides its header (inDegrees=no)" in n for n in r.notes)
    # radians anyway, unchecked (a crank may turn past 2 pi): what the user asked, said in the notes
    rad = mtu_lengths(MODEL, lying, ["soleus_r"], in_degrees=False)
    assert any("in_degrees=False: rotational values read as radians, as its header says" in n for n in rad.notes)
    assert np.abs(rad.mtu_length[0] - r.mtu_length[MUSCLES.index("soleus_r")]).max() > 1e-3
    with pytest.raises(TypeError, match="in_degrees must be True, False or None"):
        mtu_lengths(MODEL, MOT, in_degrees="yes")
    res = run("mtu-lengths", MODEL, lying, "-o", tmp_path / "l.sto", "--in-degrees", "yes")
    assert res.exit_code == 0, res.output
    assert "overrides its header" in res.stdout
    assert np.array_equal(read_sto(tmp_path / "l.sto").column("soleus_r"), r.mtu_length[MUSCLES.index("soleus_r")])


def test_values_far_outside_a_coordinates_range_cannot_be_radians(opensim, tmp_path):
    """Small angles in degrees (within 2 pi) are caught by the model's ranges: knee_angle_r's range is
    [-2.094, 0.1745] rad, and 3 'rad' is more than 1 rad beyond it."""
    from thelen.io import mtu_lengths

    mot = read_sto(MOT)
    data = mot.data.copy()
    for name in ("pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
        data[:, mot.labels.index(name)] = np.radians(data[:, mot.labels.index(name)])
    data[:, mot.labels.index("knee_angle_r")] = 3.0
    table = StoTable(mot.time, data, mot.labels, metadata={"inDegrees": "no"}, in_degrees=False, name="q")
    with pytest.raises(FileFormatError, match=r"the motion table 'q': the header says inDegrees=no .* knee_angle_r .*reaches 3, "
                                              r"more than 1 rad outside its range in the model, \[-2.094, 0.1745\] rad"):
        mtu_lengths(MODEL, table)


# -- --speeds: the coordinates' speeds from a file, as CMC's ---------------------------------------------------------
ROTATIONAL = ("pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r")


def _kinematics_u(tmp_path, in_degrees=True, header=True):
    """CMC's *_Kinematics_u.sto of the trial: a column per coordinate (degrees/s), from the states' speeds
    (8 decimals, as CMC writes)."""
    from thelen.io import write_sto

    st = read_sto(STATES)
    cols = {}
    for label in st.labels:
        if label.endswith("/speed"):
            name = label.split("/")[-2]
            v = st.column(label)
            cols[name] = np.round(np.degrees(v), 8) if name in ROTATIONAL else v
    path = tmp_path / "leg6dof9musc_CMC_Kinematics_u.sto"
    write_sto(path, StoTable.from_columns(st.time, cols, name="Speeds"), name="Speeds", in_degrees=in_degrees if header else False)
    return path


def test_speeds_from_a_kinematics_u_file_are_opensims(opensim, reference, tmp_path):
    """With CMC's speeds the lengthening speeds are OpenSim's MuscleAnalysis's to the files' digits
    (measured 3.5e-10 m/s), where the spline of the coordinates was 1.1e-3 m/s off."""
    from thelen.io import mtu_lengths

    t, lengths, speeds = reference
    u = _kinematics_u(tmp_path)
    r = mtu_lengths(MODEL, MOT, speeds=u)
    assert r.speed_source == f"the coordinates' speeds in {u} (at the motion's rows)"
    assert "speeds: inDegrees=yes: rotational values converted from degrees to radians" in r.notes
    assert np.abs(r.mtu_speed - speeds).max() < 1e-9
    assert np.array_equal(r.mtu_length, mtu_lengths(MODEL, MOT).mtu_length)
    # a states file's '.../speed' columns work the same (and its rows beyond the motion's are ignored)
    s = mtu_lengths(MODEL, StoTable(t[:100], read_sto(MOT).data[:100], read_sto(MOT).labels, in_degrees=True), speeds=STATES)
    assert np.abs(s.mtu_speed - speeds[:, :100]).max() < 1e-9
    # the CLI
    out, spd = tmp_path / "l.sto", tmp_path / "s.sto"
    res = run("mtu-lengths", MODEL, MOT, "--speeds", u, "-o", out, "--speed-output", spd)
    assert res.exit_code == 0, res.output
    assert f"speeds: the coordinates' speeds in {u}" in res.stdout
    assert np.array_equal(read_sto(spd).column("soleus_r"), r.mtu_speed[MUSCLES.index("soleus_r")])


def test_speeds_file_errors(opensim, tmp_path):
    from thelen.io import mtu_lengths

    u = _kinematics_u(tmp_path)
    with pytest.raises(ValueError, match="speeds= gives the coordinates' speeds; speed_method='spline'"):
        mtu_lengths(MODEL, MOT, speed_method="spline", speeds=u)
    # degrees per second under inDegrees=no: 57 times the coordinate's rate of change
    wrong = _kinematics_u(tmp_path, in_degrees=False)
    with pytest.raises(FileFormatError, match=r"column 'pelvis_tilt': the speeds of rotational coordinate pelvis_tilt, read as "
                                              r"radians, are 57.3 times its rate of change .* degrees per second"):
        mtu_lengths(MODEL, MOT, speeds=wrong)
    # a missing coordinate, a time not in the file, a non-finite speed
    st = read_sto(u)
    keep = [j for j, x in enumerate(st.labels) if x != "ankle_angle_r"]
    with pytest.raises(FileFormatError, match=r"the speeds table 'u': no speed column for coordinate ankle_angle_r \(tried"):
        mtu_lengths(MODEL, MOT, speeds=StoTable(st.time, st.data[:, keep], [st.labels[j] for j in keep], in_degrees=True, name="u"))
    with pytest.raises(FileFormatError, match=r"no row at t = 0.83 s \(row 1 of the motion"):
        mtu_lengths(MODEL, MOT, speeds=StoTable(st.time[1:], st.data[1:], st.labels, in_degrees=True, name="u"))
    data = st.data.copy()
    data[3, st.labels.index("knee_angle_r")] = np.inf
    with pytest.raises(FileFormatError, match=r"column 'knee_angle_r', row 4 .*inf is not a finite speed"):
        mtu_lengths(MODEL, MOT, speeds=StoTable(st.time, data, st.labels, in_degrees=True, name="u"))
    out = tmp_path / "l.sto"
    one_line_error(run("mtu-lengths", MODEL, MOT, "--speeds", u, "--speed-method", "central", "-o", out), "leave out --speed-method")
    one_line_error(run("mtu-lengths", MODEL, MOT, "--speeds", tmp_path / "none.sto", "-o", out), "no such file (the speeds)")
    one_line_error(run("mtu-lengths", MODEL, MOT, "--speeds", u, "-o", u), "refusing to overwrite")
    assert not out.exists()


# -- a lengths table that jumps between rows, with no speeds ----------------------------------------------------
OS3 = DATA / "gait2354_os3x"
OS3_MODEL = OS3 / "subject01_simbody_adjusted.osim"
OS3_CONTROLS = OS3 / "subject01_walk1_controls.xml"
OS3_LENGTHS = OS3 / "subject01_walk1_CMC_MuscleTendonLength_opensim46.sto"
OS3_SPEEDS = OS3 / "subject01_walk1_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"


def test_find_jumps_on_smooth_and_jumping_columns():
    """Unevenly spaced rows (a cluster microseconds apart, as CMC writes near an event), a turning point,
    a column that stands still but for its 8th decimal: no jump. A 0.3 mm step within 2 us, or spread
    over two such rows: found, where it is."""
    from thelen.io.jumps import JUMP_MIN_STEP, JUMP_RATIO, find_jumps

    t = np.sort(np.concatenate([np.linspace(0.0, 1.0, 400), 0.5 + np.array([1e-6, 3e-6, 5e-6, 2.2e-5])]))
    smooth = 0.3 + 0.02 * np.sin(2 * np.pi * t)  # turning points at 0.25 and 0.75 s
    still = np.round(0.25 + 1e-9 * np.cos(50 * t), 8)
    assert find_jumps(t, np.array([smooth, still]), ["a", "b"]) == []
    k = int(np.searchsorted(t, 0.5 + 1e-6))
    jumping = smooth.copy()
    jumping[k + 1:] += 3e-4
    spread = smooth.copy()
    spread[k + 1:] += 1.5e-4
    spread[k + 2:] += 1.5e-4
    js = find_jumps(t, np.array([smooth, jumping, spread]), ["a", "jump", "spread"])
    assert [j.muscle for j in js] == ["jump", "spread"]
    assert js[0].row == k and js[0].t0 == t[k] and js[0].t1 == t[k + 1] and abs(js[0].step - 3e-4) < 1e-6
    assert js[0].ratio > 100 * JUMP_RATIO and js[1].row in (k, k + 1)
    tiny = smooth.copy()
    tiny[k + 1:] += 0.5 * JUMP_MIN_STEP  # below the smallest step that counts
    assert find_jumps(t, tiny, ["tiny"]) == []
    assert find_jumps(t[:2], smooth[:2], ["two rows"]) == []


def test_load_trial_notes_a_jump_when_no_speeds_are_given():
    """gait2354's med_gas_l jumps by 0.45 mm in 1.5 us (a wrapping surface engaging): with no mtu_speed the
    spline spreads it, silently before; now trial.assumed says so, and not when the speeds are given."""
    from thelen.io import load_trial

    tr = load_trial(OS3_MODEL, OS3_CONTROLS, OS3_LENGTHS)
    notes = [a for a in tr.assumed if a.startswith("note: mtu_length")]
    assert len(notes) == 1
    assert (f"note: mtu_length: the lengths of {OS3_LENGTHS.name} jump between two rows for 1 muscle: med_gas_l by "
            "+0.455 mm between t = 1.041925981 and 1.041927521 s") in notes[0]
    assert "give the lengthening speeds (mtu_speed," in notes[0]
    with_speeds = load_trial(OS3_MODEL, OS3_CONTROLS, OS3_LENGTHS, mtu_speed=OS3_SPEEDS)
    assert not [a for a in with_speeds.assumed if a.startswith("note: mtu_length")]
    assert not [a for a in load_trial(OS3_MODEL, OS3_CONTROLS, OS3_LENGTHS, muscles=["soleus_r"]).assumed
                if a.startswith("note: mtu_length")]
    # the smooth os4x and os2x trials: no note
    assert not [a for a in load_trial(MODEL, CONTROLS, LENGTHS).assumed if a.startswith("note: mtu_length")]
    os2 = DATA / "leg6dof9musc_os2x"
    assert not [a for a in load_trial(os2 / "leg6dof9musc_adjustedMass.osim", os2 / "leg6dof9musc_added_mass_controls.xml",
                                      os2 / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto").assumed
                if a.startswith("note: mtu_length")]


def test_cli_simulate_prints_the_jump_note_on_stderr(tmp_path):
    out = tmp_path / "out.sto"
    args = ("simulate", OS3_MODEL, "--muscle", "med_gas_l", "--excitation", OS3_CONTROLS, "--mtu-length", OS3_LENGTHS,
            "--t0", "1.0", "--t1", "1.01", "-o", out)
    res = run(*args)
    assert res.exit_code == 0, res.output
    notes = [ln for ln in res.stderr.splitlines() if ln.startswith("thelen: note: mtu_length:")]
    assert len(notes) == 1 and "med_gas_l by +0.455 mm" in notes[0] and "(--mtu-speed, e.g." in notes[0]
    assert "note: mtu_length: the lengths of" in res.stdout  # and in the summary's assumed list
    res = run(*args, "-q")
    assert res.exit_code == 0 and "jump" not in res.stderr
    res = run(*args, "--mtu-speed", OS3_SPEEDS)
    assert res.exit_code == 0 and "jump" not in res.output
