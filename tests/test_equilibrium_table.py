"""thelen.io.equilibrium_table: what ``thelen equilibrium`` prints, as a library call."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import thelen
from thelen.errors import EquilibriumError, FileFormatError, InputError, NameMismatchError, UnknownMuscleError
from thelen.io import EquilibriumTable, StoTable, equilibrium_table, read_osim, read_sto

DATA = Path(__file__).resolve().parent / "data"
ARM = DATA / "legacy_v20302_arm26.osim"
MODEL = DATA / "leg6dof9musc_os2x" / "leg6dof9musc_adjustedMass.osim"
LENGTHS = DATA / "leg6dof9musc_os2x" / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto"
TRIAL_4X = DATA / "leg6dof9musc_os4x"
MODEL_4X = TRIAL_4X / "leg6dof9musc_RRA_adjusted.osim"
LENGTHS_4X = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto"
SPEEDS_4X = TRIAL_4X / "leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto"


def test_a_value_gives_one_fiber_length_per_muscle():
    r = equilibrium_table(ARM, 0.5, 0.25, muscles="TRIlong")
    assert isinstance(r, EquilibriumTable) and r.names == ["TRIlong"] and r.time is None and r.notes == []
    p = read_osim(ARM)["TRIlong"]
    assert r.fiber_length.shape == (1,)
    assert r.fiber_length[0] == pytest.approx(float(thelen.equilibrium_fiber_length(p, 0.5, 0.25)), abs=1e-12)
    assert r.norm_fiber_length[0] == pytest.approx(r.fiber_length[0] / p.optimal_fiber_length)
    assert r.formulations == {"TRIlong": "opensim2"} and r.mtu_length.tolist() == [0.25]
    lines = r.table().splitlines()  # what thelen equilibrium prints
    assert lines[0] == "isometric fiber length at activation 0.5, muscle-tendon length 0.25 m:"
    assert lines[-1].split()[0] == "TRIlong" and float(lines[-1].split()[2]) == pytest.approx(r.fiber_length[0], abs=1e-9)


def test_each_muscle_uses_its_formulation():
    m = read_osim(DATA / "mixed_v40600.osim")
    r = equilibrium_table(m, 0.3, 0.35)
    assert r.names == m.names and len(set(r.formulations.values())) == 2
    for i, n in enumerate(m.names):
        assert r.formulations[n] == m.formulation[n][0] and r.formulation_reasons[n] == m.formulation[n][1]
        assert r.fiber_length[i] == pytest.approx(float(thelen.equilibrium_fiber_length(m[n], 0.3, 0.35)), abs=1e-12)
    # formulation= reads a model file as one formulation
    r4 = equilibrium_table(ARM, 0.5, 0.25, muscles=["TRIlong"], formulation="opensim4")
    assert r4.formulations == {"TRIlong": "opensim4"}
    want = thelen.equilibrium_fiber_length(read_osim(ARM, formulation="opensim4")["TRIlong"], 0.5, 0.25)
    assert r4.fiber_length[0] == pytest.approx(float(want), abs=1e-12)


def test_a_table_gives_a_row_per_time_and_writes_a_sto(tmp_path):
    r = equilibrium_table(MODEL, 0.1, LENGTHS, muscles=["soleus_r", "tib_ant_r"])
    lengths = read_sto(LENGTHS)
    assert np.array_equal(r.time, lengths.time) and r.fiber_length.shape == (2, lengths.time.size)
    want = thelen.equilibrium_fiber_length(read_osim(MODEL)["tib_ant_r"], 0.1, lengths.muscle_column("tib_ant_r"))
    assert np.allclose(r.fiber_length[1], want, rtol=0, atol=1e-12)
    assert r.source == LENGTHS
    out = r.write(tmp_path / "eq.sto")
    table = read_sto(out)
    assert np.allclose(table.column("/forceset/tib_ant_r/fiber_length"), want, rtol=0, atol=1e-12)
    assert table.metadata["activation"] == "0.10000000000000001" and table.metadata["method"] == "exact"
    assert "soleus_r: opensim2" in table.metadata["formulation"]
    # never onto the input; a single length has no table to write
    with pytest.raises(ValueError, match="input"):
        r.write(LENGTHS)
    with pytest.raises(ValueError, match="table"):
        equilibrium_table(ARM, 0.5, 0.25, muscles="TRIlong").write(tmp_path / "x.sto")
    assert not (tmp_path / "x.sto").exists()


def test_method_opensim_with_speeds_and_its_notes():
    r = equilibrium_table(MODEL_4X, 0.2, LENGTHS_4X, method="opensim", mtu_speed=SPEEDS_4X, muscles=["tib_ant_r"])
    lt, st = read_sto(LENGTHS_4X), read_sto(SPEEDS_4X)
    want = thelen.equilibrium_fiber_length(read_osim(MODEL_4X)["tib_ant_r"], 0.2, lt.column("tib_ant_r"),
                                           st.column("tib_ant_r"), method="opensim")
    assert np.allclose(r.fiber_length[0], want, rtol=0, atol=1e-15) and r.method == "opensim"
    assert r.mtu_speed.shape == (1, lt.time.size)
    # where OpenSim ends at the minimum fiber length with a warning: a note, no Python warning
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        short = equilibrium_table(MODEL_4X, 0.2, 0.2, method="opensim", muscles="soleus_r")
    assert len(short.notes) == 1 and short.notes[0].startswith("soleus_r: OpenSim's initialisation did not converge")
    assert short.notes[0].endswith(".")


def _as_formulation(m, cls):
    """The model ``m`` with every muscle's values as ``cls`` (OpenSim 3.x's formulations)."""
    from thelen.io.osim import OsimModel

    muscles = {n: cls(**p.as_dict()) for n, p in m.muscles.items()}
    return OsimModel(m.path, m.name, m.version, muscles, m.muscle_types, m.skipped, m.unused, m.assumed, m.inherited)


@pytest.mark.parametrize("cls", [thelen.MuscleParams3, thelen.MuscleParams30])
def test_method_opensim_of_opensim3_muscles(cls):
    """opensim3 and opensim3.0 muscles take method="opensim" (OpenSim 3.x's initialisation): the
    values of thelen.equilibrium_fiber_length, 3.x's warnings as notes; opensim2 muscles are refused."""
    m = _as_formulation(read_osim(MODEL_4X), cls)
    r = equilibrium_table(m, 0.2, LENGTHS_4X, method="opensim", mtu_speed=SPEEDS_4X, muscles=["tib_ant_r"])
    lt, st = read_sto(LENGTHS_4X), read_sto(SPEEDS_4X)
    want = thelen.equilibrium_fiber_length(m["tib_ant_r"], 0.2, lt.column("tib_ant_r"), st.column("tib_ant_r"), method="opensim")
    assert np.array_equal(r.fiber_length[0], want) and r.formulations == {"tib_ant_r": cls.FORMULATION}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        short = equilibrium_table(m, 0.2, 0.2, method="opensim", muscles="soleus_r")
    assert len(short.notes) == 1 and "OpenSim 3.x" in short.notes[0] and short.notes[0].startswith("soleus_r: ")
    with pytest.raises(ValueError, match="needs opensim3, opensim3.0 or opensim4 muscles; these are opensim2: TRIlong"):
        equilibrium_table(ARM, 0.5, 0.25, method="opensim", muscles="TRIlong")


def test_bad_inputs_are_typed_errors_naming_the_argument():
    with pytest.raises(InputError, match="activation must be in") as e:
        equilibrium_table(ARM, 1.5, 0.25, muscles="TRIlong")
    assert e.value.field == "activation"
    with pytest.raises(InputError, match="mtu_length must be a finite number > 0") as e:
        equilibrium_table(ARM, 0.5, -0.1, muscles="TRIlong")
    assert e.value.field == "mtu_length"
    with pytest.raises(ValueError, match="method must be"):
        equilibrium_table(ARM, 0.5, 0.25, method="newton")
    with pytest.raises(ValueError, match="method='opensim'.*opensim2: TRIlong.*formulation='opensim4'"):
        equilibrium_table(ARM, 0.5, 0.25, method="opensim", muscles="TRIlong")
    with pytest.raises(ValueError, match="mtu_speed is used by method='opensim' only"):
        equilibrium_table(ARM, 0.5, 0.25, mtu_speed=0.1)
    with pytest.raises(ValueError, match="mtu_speed FILE.sto needs a mtu_length table"):
        equilibrium_table(MODEL_4X, 0.5, 0.3, method="opensim", mtu_speed=SPEEDS_4X)
    with pytest.raises(UnknownMuscleError):
        equilibrium_table(ARM, 0.5, 0.25, muscles="nope")
    with pytest.raises(ValueError, match="given twice"):
        equilibrium_table(ARM, 0.5, 0.25, muscles=["TRIlong", "TRIlong"])
    with pytest.raises(FileFormatError, match="no such file"):
        equilibrium_table(ARM.parent / "missing.osim", 0.5, 0.25)
    with pytest.raises(NameMismatchError):
        equilibrium_table(ARM, 0.5, LENGTHS, muscles="TRIlong")
    # the command line's names for the arguments
    with pytest.raises(InputError, match="--activation must be in"):
        equilibrium_table(ARM, 1.5, 0.25, argument_names={"activation": "--activation"})


def test_no_equilibrium_names_the_muscle_the_table_and_the_time():
    tab = StoTable(np.array([0.0, 0.1, 0.2]), np.array([[0.3, 0.3], [0.3, 0.01], [0.3, 0.3]]), ["TRIlong", "BIClong"],
                   name="lengths")
    with pytest.raises(EquilibriumError, match=r"lengths: at t = 0.1 s \(row 1\): muscle 'BIClong'") as e:
        equilibrium_table(ARM, 0.5, tab, muscles=["TRIlong", "BIClong"])
    assert e.value.index == (1, 1) and e.value.t == pytest.approx(0.1)
