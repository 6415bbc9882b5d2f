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
