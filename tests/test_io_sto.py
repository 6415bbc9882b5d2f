"""thelen.io.read_sto / write_sto: the copied OpenSim results, fixtures, errors, OpenSim 4.6 round trips."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from thelen import FileFormatError
from thelen.io import StoTable, read_sto, write_sto
from thelen.io import sto as sto_module

from broken_files import assert_broken

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
TRIAL = DATA / "leg6dof9musc_os2x"
# the copied CMC trials (tests/data/ATTRIBUTION.md): every .sto of each, relative to DATA
TRIAL_DIRS = ("leg6dof9musc_os2x", "leg6dof9musc_os4x", "gait2354_os3x")
TRIAL_STO = sorted(p.relative_to(DATA).as_posix() for d in TRIAL_DIRS for p in (DATA / d).glob("*.sto"))
MUSCLES9 = ["bifemlh_r", "bifemsh_r", "glut_max2_r", "psoas_r", "rect_fem_r", "vas_int_r", "med_gas_r",
            "soleus_r", "tib_ant_r"]


def _import_opensim():
    """OpenSim's Python bindings, or skip the test (absent, or failing to import)."""
    try:
        import opensim
    except ImportError as exc:
        pytest.skip(f"OpenSim Python bindings (pip install opensim) not available: {exc}")
    opensim.Logger.removeFileSink()  # no opensim.log in the working directory
    return opensim


def independent_read(path: Path):
    """Header dict, labels and data of a Storage file, by a different route (np.loadtxt)."""
    text = path.read_bytes().decode("utf-8").replace("\r\n", "\n")
    head, body = text.split("endheader\n", 1)
    keys = dict(line.split("=", 1) for line in head.split("\n") if "=" in line)
    label_line, rows = body.split("\n", 1)
    labels = [x for x in label_line.split("\t") if x.strip()]
    data = np.loadtxt(rows.splitlines(), ndmin=2)
    return keys, labels, data


# -- the copied trial files -------------------------------------------------------------
def test_every_trial_sto_is_there():
    # 5 (os2x) + 7 (os4x) + 6 (os3x) files, as ATTRIBUTION.md lists them (a short glob would pass silently)
    assert len(TRIAL_STO) == 18, TRIAL_STO


@pytest.mark.parametrize("rel", TRIAL_STO)
def test_every_trial_sto_parses_like_an_independent_reader(rel):
    path = DATA / rel
    table = read_sto(path)
    keys, labels, data = independent_read(path)
    assert ["time", *table.labels] == labels
    assert np.array_equal(table.time, data[:, 0])
    assert np.array_equal(table.data, data[:, 1:])
    assert table.version == int(keys["version"]) == 1
    assert len(table) == int(keys["nRows"]) and table.shape == (int(keys["nRows"]), int(keys["nColumns"]) - 1)
    assert table.in_degrees == (keys["inDegrees"].strip() == "yes")
    assert np.all(np.diff(table.time) > 0)
    assert table.path == path and rel.split("/")[-1] in repr(table)


def test_trial_label_conventions():
    t4 = read_sto(DATA / "leg6dof9musc_os4x/leg6dof9musc_CMC_states.sto")
    assert t4.muscle_label("soleus_r", "activation") == "/forceset/soleus_r/activation"
    assert t4.muscle_label("soleus_r", "fiber_length") == "/forceset/soleus_r/fiber_length"
    t3 = read_sto(DATA / "gait2354_os3x/subject01_walk1_states.sto")
    assert t3.muscle_label("glut_med1_r", "activation") == "glut_med1_r.activation"
    fwd = read_sto(DATA / "leg6dof9musc_os4x/leg6dof9musc_stance_forward_opensim46.sto")
    assert fwd.muscle_label("soleus_r", "tendon_force") == "soleus_r|tendon_force"
    assert fwd.metadata["comment"].startswith("OpenSim 4.6")
    act = read_sto(DATA / "leg6dof9musc_os4x/leg6dof9musc_CMC_Actuation_force.sto")
    assert act.name == "ActuatorForces" and "Units are S.I. units" in act.description
    q = read_sto(DATA / "leg6dof9musc_os4x/leg6dof9musc_CMC_Kinematics_q.sto")
    assert q.in_degrees is True


# -- the copied os2x trial -----------------------------------------------------------------
def test_os2x_trial_states_and_lengths():
    states = read_sto(TRIAL / "leg6dof9musc_added_mass_states.sto")  # CRLF line endings
    assert states.name == "leg6dof9musc_added_mass_states"
    assert states.shape == (373, 32) and states.version == 1 and not states.in_degrees
    assert (states.time[0], states.time[-1]) == (0.83, 1.239)
    lmt = read_sto(TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto")
    vmt = read_sto(TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLengtheningSpeed_opensim46.sto")
    assert lmt.labels == vmt.labels == MUSCLES9
    assert np.array_equal(lmt.time, states.time) and np.array_equal(vmt.time, states.time)
    for m in MUSCLES9:
        a = states.muscle_column(m, "activation")
        lm = states.muscle_column(m, "fiber_length")
        assert states.muscle_label(m, "activation") == f"{m}.activation"
        assert np.all((a >= 0.0) & (a <= 1.0)) and np.all((lm > 0.01) & (lm < 0.3))
        assert np.all((lmt.muscle_column(m) > 0.1) & (lmt.muscle_column(m) < 0.7))
    assert states.column("pelvis_tilt")[0] == 0.02705256
    assert states.muscle_column("soleus_r", "activation")[0] == states.column("soleus_r.activation")[0]


def test_missing_muscle_column_names_file_and_column():
    states = read_sto(TRIAL / "leg6dof9musc_added_mass_states.sto")
    with pytest.raises(FileFormatError) as ei:
        states.muscle_column("soleus_r", "tendon_force")
    msg = str(ei.value)
    assert str(TRIAL / "leg6dof9musc_added_mass_states.sto") in msg
    assert "'soleus_r.tendon_force'" in msg and "soleus_r.activation" in msg
    with pytest.raises(FileFormatError, match="no column 'pelvis_tlt'.*'pelvis_tilt'"):
        states.column("pelvis_tlt")
    with pytest.raises(FileFormatError, match="no column for muscle 'gastroc'"):
        states.muscle_column("gastroc")


# -- hand-made format variants -------------------------------------------------------------------
def test_version3_file_and_labels():
    t = read_sto(DATA / "v3_labels.sto")
    assert t.version == 3 and t.name == "emg fixture"
    assert t.metadata["subject"] == "none" and t.metadata["DataType"] == "double"
    assert t.metadata["OpenSimVersion"] == "4.6-2026-06-22-85aaf64"
    assert list(t.time) == [0.0, 0.5, 1.0]
    assert list(t.muscle_column("TRIlong", "activation")) == [0.1, 0.2, 0.3]
    assert list(t.muscle_column("TRIlong", "fiber_length")) == [0.12, 0.125, 0.13]
    assert list(t.muscle_column("TRIlat", "activation")) == [0.3, 0.35, 0.4]


def test_version1_mot_with_crlf_trailing_tabs_and_prose():
    t = read_sto(DATA / "v1_crlf_trailing_tabs.mot")
    assert t.name == "Coordinates" and t.version == 1 and t.in_degrees is True
    assert t.labels == ["knee_angle_r", "TRIlong"]
    assert t.description.splitlines()[-1] == "Angles are in degrees."
    assert list(t.column("knee_angle_r")) == [10.0, 11.5, 13.0]
    # a bare muscle-name column serves both quantity=None and "excitation" (controls files)
    assert list(t.muscle_column("TRIlong")) == list(t.muscle_column("TRIlong", "excitation")) == [0.5, 0.51, 0.52]


# -- broken files -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, problem",
    [
        ("short_row.sto", "line 9: 2 values, expected 3"),
        ("nonnumeric.sto", "line 9: value 'x2' in column 'b' is not a number"),
        ("no_endheader.sto", "no 'endheader' line"),
        ("duplicate_labels.sto", "line 7: duplicate column label 'a'"),
        ("nrows_mismatch.sto", "line 3: nRows=5 but the file has 3 data rows"),
        ("ncolumns_mismatch.sto", "line 4: nColumns=4 but the file has 3 columns"),
        ("time_repeated.sto", "line 10: time 0.1 does not increase"),
        ("time_decreasing.sto", "line 10: time 0.1 does not increase"),
        ("no_labels.sto", "line 7: expected the column labels"),
        ("first_not_time.sto", "line 7: the first column is 'frame', expected 'time'"),
        ("space_labels.sto", "line 7: the column labels are not tab-separated"),
        ("vec3.sto", "DataType=Vec3 is not supported"),
    ],
)
def test_broken_sto(name, problem):
    assert_broken(read_sto, name, problem)


def test_missing_sto(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_sto(tmp_path / "absent.sto")


# -- writing ---------------------------------------------------------------------------------------------
def _random_columns(n=40, seed=7):
    rng = np.random.default_rng(seed)
    t = 0.83 + np.cumsum(rng.random(n) * 1e-3)
    cols = {
        "soleus_r.activation": rng.random(n),
        "/forceset/TRIlong/fiber_length": rng.standard_normal(n) * 1e-9,
        "tendon|force": rng.standard_normal(n) * 1e4,
        "tiny": np.full(n, 5e-324),
        "third": np.full(n, 1.0 / 3.0),
        "negzero": np.full(n, -0.0),
        "extremes": np.where(np.arange(n) % 2 == 0, 1.7976931348623157e308, 2.2250738585072014e-308),
    }
    return t, cols


def test_write_read_round_trip_is_exact(tmp_path):
    t, cols = _random_columns()
    out = write_sto(tmp_path / "out.sto", (t, cols))
    assert out == tmp_path / "out.sto"
    text = out.read_text()
    head = text.split("endheader\n")[0].splitlines()
    assert head == ["out", "version=1", "nRows=40", f"nColumns={len(cols) + 1}", "inDegrees=no"]
    back = read_sto(out)
    assert back.labels == list(cols) and back.version == 1
    assert back.time.tobytes() == t.tobytes()
    for label, values in cols.items():
        assert back.column(label).tobytes() == values.tobytes(), label
    assert os.listdir(tmp_path) == ["out.sto"]


def test_write_a_read_table_keeps_metadata(tmp_path):
    src = read_sto(TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto")
    out = write_sto(tmp_path / "copy.sto", src)
    back = read_sto(out)
    assert back.name == "MuscleTendonLength" and back.labels == src.labels
    assert np.array_equal(back.data, src.data) and np.array_equal(back.time, src.time)
    assert back.metadata["comment"] == src.metadata["comment"]
    # the version of OpenSim that wrote it is kept (docs/reliability.md; it was dropped)
    assert back.metadata.get("OpenSimVersion") == src.metadata.get("OpenSimVersion")
    table = StoTable.from_columns([0.0, 1.0], {"a": [1.0, 2.0]}, name="deg", in_degrees=True)
    assert read_sto(write_sto(tmp_path / "deg.mot", table)).in_degrees is True


@pytest.mark.parametrize(
    "time, cols, match",
    [
        ([0.0, 0.1, 0.1], {"a": [1, 2, 3]}, "strictly increasing"),
        ([0.0, 0.1], {"a\tb": [1, 2]}, "invalid column label"),
        ([0.0, 0.1], {"time": [1, 2]}, "invalid column label"),
        ([0.0, 0.1], {"a": [1, np.nan]}, "non-finite value in column 'a'"),
        ([0.0, 0.1], {"a": [1, 2, 3]}, "column 'a' has shape"),
    ],
)
def test_write_rejects_bad_input_and_writes_nothing(tmp_path, time, cols, match):
    with pytest.raises(ValueError, match=match):
        write_sto(tmp_path / "bad.sto", (time, cols))
    assert os.listdir(tmp_path) == []


def test_write_is_atomic_when_formatting_fails(tmp_path, monkeypatch):
    target = tmp_path / "keep.sto"
    target.write_text("previous content\n")
    calls = {"n": 0}
    real = sto_module.format_rows

    def failing(rows, sep="\t"):  # the rows are formatted by blocks, after the header is written
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("disk full (simulated)")
        return real(rows, sep)

    monkeypatch.setattr(sto_module, "format_rows", failing)
    t, cols = _random_columns()
    with pytest.raises(RuntimeError, match="simulated"):
        write_sto(target, (t, cols))
    assert target.read_text() == "previous content\n"
    assert os.listdir(tmp_path) == ["keep.sto"]  # no temporary file left behind


def test_write_is_atomic_when_replace_fails(tmp_path, monkeypatch):
    def no_replace(src, dst):
        raise OSError("replace refused (simulated)")

    monkeypatch.setattr(sto_module.os, "replace", no_replace)
    with pytest.raises(OSError, match="simulated"):
        write_sto(tmp_path / "new.sto", ([0.0, 1.0], {"a": [1.0, 2.0]}))
    assert os.listdir(tmp_path) == []


def test_write_into_missing_directory_fails_cleanly(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_sto(tmp_path / "nope" / "x.sto", ([0.0, 1.0], {"a": [1.0, 2.0]}))
    assert os.listdir(tmp_path) == []


# -- OpenSim 4.6 reads what we write, and reads the copied files as we do ------------------------------
def _opensim():
    return _import_opensim()


def _storage_columns(osim, path, labels):
    s = osim.Storage(str(path))
    arr = osim.ArrayDouble()
    s.getTimeColumn(arr)
    time = np.array([arr.get(i) for i in range(arr.getSize())])
    cols = {}
    for label in labels:
        arr = osim.ArrayDouble()
        s.getDataColumn(label, arr)
        cols[label] = np.array([arr.get(i) for i in range(arr.getSize())])
    return time, cols


def test_opensim_reads_what_we_write_at_full_precision(tmp_path):
    osim = _opensim()
    t, cols = _random_columns()
    path = write_sto(tmp_path / "written.sto", (t, cols), metadata={"comment": "written by thelen"})
    time, got = _storage_columns(osim, path, list(cols))
    assert time.tobytes() == t.tobytes()
    for label in cols:
        assert np.array_equal(got[label], cols[label]), label
    table = osim.TimeSeriesTable(str(path))
    assert np.array_equal(np.array(table.getIndependentColumn()), t)
    assert list(table.getColumnLabels()) == list(cols)
    for label in cols:
        assert np.array_equal(table.getDependentColumn(label).to_numpy(), cols[label]), label
    assert table.getTableMetaDataAsString("comment") == "written by thelen"


def test_opensim_reads_the_copied_trial_as_we_do():
    osim = _opensim()
    path = TRIAL / "leg6dof9musc_added_mass_states.sto"
    ours = read_sto(path)
    time, got = _storage_columns(osim, path, ours.labels)
    assert np.array_equal(time, ours.time)
    for label in ours.labels:
        assert np.array_equal(got[label], ours.column(label)), label
