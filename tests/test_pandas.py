"""pandas and xarray: results as DataFrames and Datasets, DataFrames and DataArrays as inputs (aligned by
column name and time index), write_sto of a DataFrame, and the typed errors of bad frames."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import thelen
from thelen.errors import FileFormatError, MissingExtraError, NameMismatchError
from thelen.io import load_trial, read_sto, write_sto

pd = pytest.importorskip("pandas", reason="pandas is not installable here (pip install 'thelen[pandas]')")

DATA = Path(__file__).resolve().parent / "data"
TRIAL = DATA / "leg6dof9musc_os2x"
MODEL = TRIAL / "leg6dof9musc_adjustedMass.osim"
CONTROLS = TRIAL / "leg6dof9musc_added_mass_controls.xml"
CONTROLS_STO = TRIAL / "leg6dof9musc_added_mass_controls.sto"
LENGTHS = TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto"
STATES = TRIAL / "leg6dof9musc_added_mass_states.sto"
ARM = DATA / "legacy_v20302_arm26.osim"
MUSCLES = ["soleus_r", "tib_ant_r", "med_gas_r"]


@pytest.fixture(scope="module")
def result():
    return load_trial(MODEL, excitation=CONTROLS, mtu_length=LENGTHS, initial_state=STATES, muscles=MUSCLES).simulate(rtol=1e-6)


def test_to_pandas_has_the_sto_labels_and_a_time_index(result, tmp_path):
    df = result.to_pandas()
    assert df.index.name == "time" and np.array_equal(df.index.to_numpy(), result.t)
    out = tmp_path / "r.sto"
    thelen.io.results.write_result(out, result)
    table = read_sto(out)
    assert list(df.columns) == table.labels
    assert np.array_equal(df.to_numpy(), table.data)
    assert np.array_equal(df["/forceset/tib_ant_r/tendon_force"].to_numpy(), result.tendon_force[1])
    small = result.to_pandas(outputs=["tendon_force"])
    assert list(small.columns) == [f"/forceset/{m}/tendon_force" for m in MUSCLES]


def test_to_xarray_dims_units_formulation(result):
    pytest.importorskip("xarray")
    ds = result.to_xarray()
    assert ds["tendon_force"].dims == ("muscle", "time")
    assert list(ds["muscle"].values) == MUSCLES
    assert ds["tendon_force"].attrs["units"] == "N" and ds["fiber_length"].attrs["units"] == "m"
    assert ds.attrs["formulation"] == "opensim2" and list(ds["formulation"].values) == ["opensim2"] * 3
    assert np.array_equal(ds["activation"].sel(muscle="med_gas_r").values, result.activation[2])


def test_write_sto_takes_a_dataframe_and_read_sto_gives_one_back(tmp_path, result):
    df = result.to_pandas(outputs=["tendon_force"])
    write_sto(tmp_path / "df.sto", df)
    back = read_sto(tmp_path / "df.sto", as_pandas=True)
    assert list(back.columns) == list(df.columns) and np.array_equal(back.to_numpy(), df.to_numpy())
    assert np.array_equal(back.index.to_numpy(), df.index.to_numpy())
    assert read_sto(tmp_path / "df.sto").to_pandas().equals(back)


def _frame(path):
    return read_sto(path).to_pandas()


def test_dataframes_are_aligned_by_name_not_position(result):
    lengths = _frame(LENGTHS)
    states = _frame(STATES)
    # reversed columns: the same trial
    tr = load_trial(MODEL, excitation=CONTROLS, mtu_length=lengths[lengths.columns[::-1]],
                    initial_state=states[states.columns[::-1]], muscles=MUSCLES)
    r = tr.simulate(rtol=1e-6)
    for k in ("activation", "fiber_length", "tendon_force"):
        assert np.array_equal(r[k], result[k])


def test_a_dataframe_excitation_equals_its_sto_file():
    a = load_trial(MODEL, excitation=CONTROLS_STO, mtu_length=LENGTHS, muscles=MUSCLES)
    df = _frame(CONTROLS_STO)
    b = load_trial(MODEL, excitation=df[df.columns[::-1]], mtu_length=LENGTHS, muscles=MUSCLES)
    assert np.array_equal(a.simulate(rtol=1e-6).activation, b.simulate(rtol=1e-6).activation)
    assert any("DataFrame" in x for x in b.assumed)


def test_dataarrays_in_either_order():
    xr = pytest.importorskip("xarray")
    table = read_sto(LENGTHS)
    cols = [table.labels.index(m) for m in MUSCLES]
    da = xr.DataArray(table.data[:, cols], dims=("time", "muscle"), coords={"time": table.time, "muscle": MUSCLES})
    base = load_trial(MODEL, excitation=0.1, mtu_length=LENGTHS, muscles=MUSCLES).simulate(rtol=1e-6)
    for arr in (da, da.transpose("muscle", "time")):
        r = load_trial(MODEL, excitation=0.1, mtu_length=arr, muscles=MUSCLES).simulate(rtol=1e-6)
        assert np.array_equal(r.fiber_length, base.fiber_length)
    with pytest.raises(FileFormatError, match="'time'"):
        load_trial(MODEL, excitation=0.1, mtu_length=da.rename(time="t"), muscles=MUSCLES)


def test_a_time_column_with_a_default_index():
    df = pd.DataFrame({"time": [0.0, 0.5, 1.0], "TRIlong": [0.3, 0.31, 0.3]})
    tr = load_trial(ARM, excitation=0.2, mtu_length=df, muscles=["TRIlong"])
    assert tr.t[0] == 0.0 and tr.t[-1] == 1.0


def test_bad_frames_are_typed_errors_naming_the_column_or_row():
    t = [0.0, 0.5, 1.0]
    dup = pd.DataFrame([[0.3, 0.3], [0.3, 0.3], [0.3, 0.3]], index=t, columns=["TRIlong", "TRIlong"])
    with pytest.raises(FileFormatError, match="duplicate column 'TRIlong' \\(column 1\\)"):
        load_trial(ARM, excitation=0.2, mtu_length=dup, muscles=["TRIlong"])
    unsorted = pd.DataFrame({"TRIlong": [0.3, 0.3, 0.3]}, index=[0.0, 1.0, 0.5])
    with pytest.raises(FileFormatError, match="not strictly increasing: row 2 has time 0.5 after 1.0"):
        load_trial(ARM, excitation=0.2, mtu_length=unsorted, muscles=["TRIlong"])
    repeated = pd.DataFrame({"TRIlong": [0.3, 0.3, 0.3]}, index=[0.0, 0.5, 0.5])
    with pytest.raises(FileFormatError, match="row 2"):
        load_trial(ARM, excitation=0.2, mtu_length=repeated, muscles=["TRIlong"])
    missing = pd.DataFrame({"BRA": [0.3, 0.3, 0.3]}, index=t)
    with pytest.raises(NameMismatchError, match="no column for muscle 'TRIlong'.*its columns: BRA"):
        load_trial(ARM, excitation=0.2, mtu_length=missing, muscles=["TRIlong"])
    text = pd.DataFrame({"TRIlong": ["a", "b", "c"]}, index=t)
    with pytest.raises(FileFormatError, match="column 'TRIlong' holds"):
        load_trial(ARM, excitation=0.2, mtu_length=text, muscles=["TRIlong"])
    by_date = pd.DataFrame({"TRIlong": [0.3, 0.3]}, index=pd.to_datetime(["2020-01-01", "2020-01-02"]))
    with pytest.raises(FileFormatError, match="index must be the time in seconds"):
        load_trial(ARM, excitation=0.2, mtu_length=by_date, muscles=["TRIlong"])
    with pytest.raises(FileFormatError, match="duplicate column"):
        write_sto("never-written.sto", dup)
    assert not Path("never-written.sto").exists()


def test_missing_pandas_names_the_extra(monkeypatch, result):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'thelen\[pandas\]'"):
        result.to_pandas()
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(MissingExtraError, match="xarray"):
        result.to_xarray()


def test_one_muscle_results_too():
    r = thelen.simulate(thelen.MuscleParams(), np.linspace(0, 0.1, 11), 0.5, 0.3, names=["m"])
    df = r.to_pandas(outputs=["tendon_force"])
    assert list(df.columns) == ["/forceset/m/tendon_force"] and len(r.to_pandas().columns) == len(thelen.SIM_OUTPUTS)
    pytest.importorskip("xarray")
    assert r.to_xarray()["tendon_force"].shape == (1, 11)
