"""thelen.io.read_controls: the copied trials' ControlSets, fixtures, errors, OpenSim 4.6."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from thelen import FileFormatError, Signal, UnknownMuscleError
from thelen.io import control_name, controls_for, read_controls, read_osim, read_sto

from broken_files import assert_broken

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
TRIAL = DATA / "leg6dof9musc_os2x"

# the copied CMC trials (tests/data/ATTRIBUTION.md), relative to DATA:
# (controls.xml, controls.sto, model, tolerance of the .sto's printed values)
TRIALS = {
    "os2x": ("leg6dof9musc_os2x/leg6dof9musc_added_mass_controls.xml",
             "leg6dof9musc_os2x/leg6dof9musc_added_mass_controls.sto",
             "leg6dof9musc_os2x/leg6dof9musc_adjustedMass.osim", 0.0),
    "os4x": ("leg6dof9musc_os4x/leg6dof9musc_CMC_controls.xml",
             "leg6dof9musc_os4x/leg6dof9musc_CMC_controls.sto",
             "leg6dof9musc_os4x/leg6dof9musc_RRA_adjusted.osim", 5e-9),  # 8 decimals
    "os3x": ("gait2354_os3x/subject01_walk1_controls.xml",
             "gait2354_os3x/subject01_walk1_controls.sto",
             "gait2354_os3x/subject01_simbody_adjusted.osim", 1e-15),
}


def _import_opensim():
    """OpenSim's Python bindings, or skip the test (absent, or failing to import)."""
    try:
        import opensim
    except ImportError as exc:
        pytest.skip(f"OpenSim Python bindings (pip install opensim) not available: {exc}")
    opensim.Logger.removeFileSink()  # no opensim.log in the working directory
    return opensim


def regex_controls(path: Path) -> dict[str, tuple[bool, list[float], list[float]]]:
    """{name: (use_steps, times, values)} of the ControlLinear objects, read by regex."""
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"<defaults>.*?</defaults>", "", text, flags=re.S)
    out = {}
    for name, body in re.findall(r'<ControlLinear name="([^"]*)">(.*?)</ControlLinear>', text, re.S):
        steps = re.search(r"<use_steps>\s*(\w+)\s*</use_steps>", body).group(1) == "true"
        nodes = re.findall(r"<t>\s*([^<]*?)\s*</t>\s*<value>\s*([^<]*?)\s*</value>", body)
        out[name] = (steps, [float(t) for t, _ in nodes], [float(v) for _, v in nodes])
    return out


# -- the copied os2x trial ---------------------------------------------------------------------
def test_os2x_trial_controls():
    path = TRIAL / "leg6dof9musc_added_mass_controls.xml"
    controls = read_controls(path)
    want = regex_controls(path)
    assert list(controls) == list(want) and len(controls) == 15
    model = read_osim(TRIAL / "leg6dof9musc_adjustedMass.osim")
    for muscle in model.names:
        assert control_name(controls, muscle) == f"{muscle}.excitation"
    for name, (steps, times, values) in want.items():
        sig = controls[name]
        muscle = name.removesuffix(".excitation") in model
        assert steps == muscle  # muscles use_steps=true, the 6 reserves false
        assert sig.kind == ("steps" if steps else "linear") and len(times) == 42
        assert np.array_equal(sig.times, times) and np.array_equal(sig.values, values)
        assert sig.span == (0.83, 1.24)
        mid = (np.array(times[:-1]) + np.array(times[1:])) / 2
        if steps:  # node i+1's value holds on (t_i, t_i+1]
            assert np.array_equal(sig(mid), values[1:]) and np.array_equal(sig(times[1:]), values[1:])
        else:
            assert np.allclose(sig(mid), (np.array(values[:-1]) + values[1:]) / 2, rtol=0, atol=1e-12)


# -- all copied trials: against the regex reading and the .sto sampled at the state times ---------------
@pytest.mark.parametrize("key", sorted(TRIALS))
def test_trial_controls_match_regex_and_sto(key):
    xml, sto, osim_file, tol = TRIALS[key]
    controls = read_controls(DATA / xml)
    want = regex_controls(DATA / xml)
    assert list(controls) == list(want)
    for name, (steps, times, values) in want.items():
        assert controls[name].kind == ("steps" if steps else "linear")
        assert np.array_equal(controls[name].times, times) and np.array_equal(controls[name].values, values)
    table = read_sto(DATA / sto)
    for muscle in read_osim(DATA / osim_file).names:
        sig = controls_for(controls, muscle)
        lo, hi = sig.span
        # skip t_0 (see test_step_value_at_first_node) and times within 1e-9 s of a node, where CMC's
        # own clock (0.83 + k*0.01 in floating point) decides which side of the step a row is on
        near_node = np.min(np.abs(table.time[:, None] - sig.times[None, :]), axis=1) < 1e-9
        rows = (table.time > lo) & (table.time <= hi) & ~near_node
        assert rows.sum() > 0.8 * len(table)
        err = np.abs(sig(table.time[rows]) - table.muscle_column(muscle, "excitation")[rows])
        assert err.max() <= tol, (key, muscle, err.max())


# -- fixtures -------------------------------------------------------------------------------------------
def test_linear_defaults_block_single_node_and_constant():
    controls = read_controls(DATA / "controls_linear.xml")
    assert list(controls) == ["TRIlong.excitation", "TRIlat.excitation", "BRA", "r_shoulder_reserve.excitation"]
    lin = controls["TRIlong.excitation"]  # no use_steps: the <defaults> block's false
    assert lin.kind == "linear"
    assert np.allclose(lin([0.0, 0.05, 0.1, 0.15, 0.2]), [0.1, 0.3, 0.5, 0.4, 0.3], rtol=0, atol=1e-15)
    steps = controls["TRIlat.excitation"]
    assert steps.kind == "steps" and list(steps([0.05, 0.1, 0.15])) == [0.4, 0.4, 0.6]
    assert controls["BRA"].kind == "constant" and float(controls["BRA"](3.0)) == 0.25
    assert float(controls["r_shoulder_reserve.excitation"](0.0)) == -0.5
    assert controls_for(controls, "TRIlong") is lin  # NAME.excitation
    assert controls_for(controls, "BRA") is controls["BRA"]  # bare NAME
    assert isinstance(controls_for(controls, "TRIlat"), Signal)


def test_controls_for_unknown_muscle():
    controls = read_controls(DATA / "controls_linear.xml")
    with pytest.raises(UnknownMuscleError) as ei:
        controls_for(controls, "TRIlon")
    assert "'TRIlon'" in str(ei.value) and "did you mean 'TRIlong.excitation'" in str(ei.value)


@pytest.mark.parametrize(
    "name, problem",
    [
        ("controls_no_x_nodes.xml", "control 'TRIlong.excitation' (ControlLinear): no <x_nodes>"),
        ("controls_bad_value.xml", "node 1 <value>: value 'high' is not a number"),
        ("controls_unsorted_times.xml", "node times must be strictly increasing"),
        ("controls_bad_use_steps.xml", "<use_steps>: value 'maybe' is not 'true' or 'false'"),
        ("controls_truncated.xml", "malformed XML"),
        ("controls_no_controlset.xml", "no <ControlSet> element"),
    ],
)
def test_broken_controls(name, problem):
    assert_broken(read_controls, name, problem)


def test_missing_controls_file(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_controls(tmp_path / "controls.xml")


def test_unsupported_control_type(tmp_path):
    path = tmp_path / "c.xml"
    path.write_text('<OpenSimDocument Version="40000"><ControlSet name="c"><objects>'
                    '<ControlSetController name="x"/></objects></ControlSet></OpenSimDocument>')
    with pytest.raises(FileFormatError, match="ControlSetController is not supported"):
        read_controls(path)


# -- OpenSim 4.6 -------------------------------------------------------------------------------------------
_KEEP_ALIVE = []  # the ControlSets own their controls: keep them for the test session


def _opensim_control(path: Path, name: str):
    osim = _import_opensim()
    cset = osim.ControlSet(str(path))
    _KEEP_ALIVE.append(cset)
    return osim.ControlLinear.safeDownCast(cset.get(cset.getIndex(name)))


@pytest.mark.parametrize("name", ["bifemlh_r.excitation", "soleus_r.excitation", "FX.excitation"])
def test_values_agree_with_opensim(name):
    """Steps (muscles) and linear interpolation (the FX reserve) as OpenSim's ControlLinear."""
    path = TRIAL / "leg6dof9musc_added_mass_controls.xml"
    ocl = _opensim_control(path, name)
    sig = read_controls(path)[name]
    t = sig.times
    probes = np.concatenate([t[1:], (t[:-1] + t[1:]) / 2, t[1:] - 1e-6])
    ours = sig(probes)
    theirs = np.array([ocl.getControlValue(float(x)) for x in probes])
    assert np.allclose(ours, theirs, rtol=0, atol=1e-13)  # linear: different rounding
    if sig.kind == "steps":
        assert np.array_equal(ours, theirs)


def test_step_value_at_first_node():
    path = TRIAL / "leg6dof9musc_added_mass_controls.xml"
    sig = read_controls(path)["bifemlh_r.excitation"]
    assert float(sig(sig.times[0])) == sig.values[0] == _opensim_control(path, "bifemlh_r.excitation").getControlValue(0.83)


# -- roots: a bare <ControlSet> (no <OpenSimDocument> around it) ---------------------------------------------
def _bare(path: Path, tmp_path: Path) -> Path:
    text = re.sub(r"<OpenSimDocument[^>]*>", "", path.read_text(encoding="utf-8")).replace("</OpenSimDocument>", "")
    out = tmp_path / f"bare_{path.name}"
    out.write_text(text, encoding="utf-8")
    return out


@pytest.mark.parametrize("rel", ["controls_linear.xml", TRIALS["os4x"][0]])
def test_a_bare_controlset_is_read_as_opensim_reads_it(tmp_path, rel):
    """Older OpenSim wrote controls with <ControlSet> as the root (opensim-core's ForwardTool test
    resources are such files) and OpenSim 4.6 reads them; the document's version is then 10500,
    as OpenSim takes it (XMLDocument.cpp: "Old version pre 1.6")."""
    from thelen.io._xml import UNWRAPPED_VERSION, parse_document

    bare = _bare(DATA / rel, tmp_path)
    wrapped = read_controls(DATA / rel)
    got = read_controls(bare)
    assert list(got) == list(wrapped)
    for name, sig in wrapped.items():
        assert got[name].kind == sig.kind and np.array_equal(got[name].times, sig.times)
        assert np.array_equal(got[name].values, sig.values)
    p, version, cset = parse_document(bare, "ControlSet", bare=True)
    assert version == UNWRAPPED_VERSION == 10500 and cset.tag == "ControlSet"


def test_a_bare_controlset_agrees_with_opensim(tmp_path):
    bare = _bare(DATA / TRIALS["os4x"][0], tmp_path)
    sig = read_controls(bare)["soleus_r.excitation"]
    ocl = _opensim_control(bare, "soleus_r.excitation")
    probes = (sig.times[:-1] + sig.times[1:]) / 2
    assert np.allclose(sig(probes), [ocl.getControlValue(float(x)) for x in probes], rtol=0, atol=1e-13)


def test_other_roots_of_a_controls_file(tmp_path):
    path = tmp_path / "c.xml"
    path.write_text("<Model name='m'/>")
    with pytest.raises(FileFormatError, match=r"the root element is <Model>, expected <OpenSimDocument> or <ControlSet>"):
        read_controls(path)
