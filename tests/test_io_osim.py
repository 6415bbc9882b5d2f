"""thelen.io.read_osim against the copied OpenSim models, fixtures and OpenSim 4.6.

The expected values are read independently of the package: a regular
expression over the file text finds each muscle's block and its properties,
and OpenSim's version rules (document Version <= 20302: 2.x, 20303-39999: 3.x,
>= 40000: 4.x) are applied here, with the formulation of a Thelen2003Muscle by
Version (<= 20302: opensim2; 20303-30512, which every 3.x release and the 4.0
development builds that still clamped the excitation wrote: opensim3; from
30513 on: opensim4; docs/trials.md).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from thelen import FileFormatError, MuscleParams, MuscleParams3, MuscleParams30, MuscleParams4, UnknownMuscleError
from thelen.io import NEW_DEFAULTS, OsimModel, opensim_era, read_osim
from thelen.io.osim import VERSIONS, native_formulation, version_row

from broken_files import BROKEN, assert_broken

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
# the copied OpenSim models and trials (tests/data/ATTRIBUTION.md), relative to DATA:
# file -> (document Version, number of Thelen muscles)
MODELS = {
    "models/arm26.osim": (40000, 6),
    "models/gait2392_thelen2003muscle.osim": (40000, 92),
    "models/leg6dof9musc.osim": (40000, 9),
    "models/Tug_of_War.osim": (40000, 2),
    "models/legacy_v20302_arm26.osim": (20302, 6),
    "models/legacy_v20302_gait2392_simbody.osim": (20302, 92),
    "models/legacy_v20303_arm26.osim": (20303, 6),
    "leg6dof9musc_os4x/leg6dof9musc_RRA_adjusted.osim": (40000, 9),
    "gait2354_os3x/subject01_simbody_adjusted.osim": (40000, 54),
    "leg6dof9musc_os2x/leg6dof9musc_adjustedMass.osim": (20302, 9),
}

# -- an independent reading of the files ---------------------------------------------
SEED = dict(  # the seed's constants = OpenSim 2.x defaults
    activation_time_constant=0.01, deactivation_time_constant=0.04, vmax=10.0, vmax0=5.0,
    fmax_tendon_strain=0.033, fmax_muscle_strain=0.6, kshape_active=0.5, kshape_passive=4.0,
    damping=0.05, af=0.3, flen=1.8,
)
NEW = dict(  # OpenSim 3.x/4.x Thelen2003Muscle defaults (spec table)
    activation_time_constant=0.015, deactivation_time_constant=0.050, fmax_tendon_strain=0.04,
    fmax_muscle_strain=0.6, kshape_active=0.45, kshape_passive=5.0, af=0.25, flen=1.4,
)
NEW4 = dict(  # OpenSim 4.6 Thelen2003Muscle defaults of the opensim4-only fields (spec table)
    max_contraction_velocity=10.0, minimum_activation=0.01, fv_linear_extrap_threshold=0.95,
    maximum_pennation_angle=math.acos(0.1),
)
CORE = dict(max_isometric_force=1000.0, optimal_fiber_length=0.1, tendon_slack_length=0.2,
            pennation_angle_at_optimal=0.0)
XML = dict(
    max_isometric_force="max_isometric_force", optimal_fiber_length="optimal_fiber_length",
    tendon_slack_length="tendon_slack_length", pennation_angle_at_optimal="pennation_angle_at_optimal",
    activation_time_constant="activation_time_constant", deactivation_time_constant="deactivation_time_constant",
    vmax="Vmax", vmax0="Vmax0", fmax_tendon_strain="FmaxTendonStrain", fmax_muscle_strain="FmaxMuscleStrain",
    kshape_active="KshapeActive", kshape_passive="KshapePassive", damping="damping", af="Af", flen="Flen",
)
# the opensim4 fields and their OpenSim 3.x/4.x property names
XML4 = {
    **{k: v for k, v in XML.items() if k not in ("vmax", "vmax0", "damping")},
    "max_contraction_velocity": "max_contraction_velocity", "minimum_activation": "minimum_activation",
    "fv_linear_extrap_threshold": "fv_linear_extrap_threshold", "maximum_pennation_angle": "maximum_pennation_angle",
}
PROP = re.compile(r"<([A-Za-z_]\w*)>\s*([^<]*?)\s*</\1>")
MUSCLE = re.compile(r'<(Thelen2003Muscle(?:_Deprecated)?)\s+name="([^"]*)"\s*>(.*?)</\1>', re.S)


def _import_opensim():
    """OpenSim's Python bindings, or skip the test (absent, or failing to import)."""
    try:
        import opensim
    except ImportError as exc:
        pytest.skip(f"OpenSim Python bindings (pip install opensim) not available: {exc}")
    opensim.Logger.removeFileSink()  # no opensim.log in the working directory
    return opensim


def regex_read(path: Path) -> tuple[int, dict, dict]:
    """(Version, {muscle: (tag, {prop: text})}, {tag: {prop: text}} of the <defaults> block)."""
    text = re.sub(r"<!--.*?-->", "", path.read_text(encoding="utf-8"), flags=re.S)
    version = int(re.search(r'<OpenSimDocument\s+Version="(\d+)"', text).group(1))
    defaults = {}
    for block in re.findall(r"<defaults>(.*?)</defaults>", text, re.S):
        for tag, _name, body in MUSCLE.findall(block):
            defaults[tag] = dict(PROP.findall(body))
    text = re.sub(r"<defaults>.*?</defaults>", "", text, flags=re.S)
    muscles = {name: (tag, dict(PROP.findall(body))) for tag, name, body in MUSCLE.findall(text)}
    return version, muscles, defaults


def expected_values(version: int, tag: str, props: dict, dprops: dict, formulation: str | None = None) -> tuple[dict, set]:
    """(field -> value, fields not given by the file) by the rules of the spec and the module docstring.

    A 2.x Thelen2003Muscle or a _Deprecated is "old" (opensim2 by default), a 3.x/4.x
    Thelen2003Muscle "new" (opensim3 or opensim4 by default, the same fields and values);
    ``formulation`` overrides."""
    old = tag == "Thelen2003Muscle_Deprecated" or version <= 20302
    form = formulation or ("opensim2" if old else "opensim4")
    if form == "opensim2":
        names = {k: (v,) for k, v in XML.items()}
        if not old:  # the mapping of a 3.x/4.x element onto the 2.x model
            names["vmax"] = ("max_contraction_velocity",)
            del names["vmax0"], names["damping"]
        fallback = {**CORE, **(SEED if old else NEW), "vmax": 10.0}
    else:
        names = {k: (v,) for k, v in XML4.items()}
        if old:  # Vmax is the 2.x model's max contraction velocity
            names["max_contraction_velocity"] = ("Vmax", "max_contraction_velocity")
        fallback = {**CORE, **{k: v for k, v in (SEED if old else NEW).items() if k in XML4}, **NEW4}
    if old:
        names["pennation_angle_at_optimal"] += ("pennation_angle",)
    values, missing = {}, set()
    for field, xmls in names.items():
        for src in (props, dprops):
            hit = next((x for x in xmls if x in src), None)
            if hit is not None:
                values[field] = float(src[hit])
                break
        else:
            values[field] = fallback[field]
            missing.add(field)
    if form == "opensim2" and not old:
        values["vmax0"], values["damping"] = values["vmax"] / 2, 0.05
        missing |= {"vmax0", "damping"}
    return values, missing


# -- the copied models, every muscle and every property --------------------------------
CLASSES = {"opensim2": MuscleParams, "opensim3": MuscleParams3, "opensim3.0": MuscleParams30, "opensim4": MuscleParams4}


@pytest.mark.parametrize("formulation", [None, "opensim2", "opensim3", "opensim3.0", "opensim4"])
@pytest.mark.parametrize("rel", sorted(MODELS))
def test_copied_model_matches_independent_reading(rel, formulation):
    path = DATA / rel
    version, n = MODELS[rel]
    model = read_osim(path, formulation=formulation)
    rversion, rmuscles, rdefaults = regex_read(path)
    assert model.version == version == rversion
    assert model.opensim_version == opensim_era(version)
    assert len(model) == n
    assert model.names == list(rmuscles)  # file order
    for name, (tag, props) in rmuscles.items():
        assert model.muscle_types[name] == tag
        native = ("opensim2" if tag.endswith("_Deprecated") or version <= 20302 else
                  "opensim3" if version <= 30512 else "opensim4")
        form = formulation or native
        assert model.formulation[name][0] == form == model[name].formulation
        assert type(model[name]) is CLASSES[form]
        want, missing = expected_values(version, tag, props, rdefaults.get(tag, {}), formulation)
        got = model[name].as_dict()
        assert set(got) == set(want)
        for field, value in want.items():
            assert got[field] == value, (rel, name, field)
        assert set(model.assumed[name]) == missing, (rel, name)
        assert set(model.assumed_reason[name]) == missing
        for field in missing:
            assert model.assumed[name][field] == want[field]
        # nothing dropped silently: each Thelen property of the element is a field or unused
        known = set(XML.values()) | set(XML4.values()) | {"pennation_angle"}
        read = {x for x in known & set(props) if x not in model.unused[name]}
        assert len(read) == len(set(got) - missing - set(model.inherited[name])), (rel, name, read)


def test_opensim_version_of_each_copied_model():
    eras = {rel: read_osim(DATA / rel).opensim_version for rel in MODELS}
    assert eras["models/legacy_v20302_arm26.osim"] == "2.x"
    assert eras["models/legacy_v20303_arm26.osim"] == "3.x"  # 3.x-era format (ATTRIBUTION.md)
    assert eras["models/arm26.osim"] == "4.x"
    assert eras["leg6dof9musc_os2x/leg6dof9musc_adjustedMass.osim"] == "2.x"


def test_opensim_era_boundaries():
    assert [opensim_era(v) for v in (20301, 20302, 20303, 30000, 39999, 40000, 40600)] == [
        "2.x", "2.x", "3.x", "3.x", "3.x", "4.x", "4.x",
    ]


def test_known_values_arm26_and_2x_soleus():
    tri = read_osim(DATA / "models/arm26.osim")["TRIlong"]
    assert isinstance(tri, MuscleParams4)
    assert (tri.max_isometric_force, tri.optimal_fiber_length, tri.tendon_slack_length) == (798.52, 0.134, 0.143)
    assert tri.pennation_angle_at_optimal == 0.20943951
    # 4.x file: the file's own Thelen-specific values (the shipped 2.x-like ones), 4.6 defaults for the rest
    assert (tri.activation_time_constant, tri.fmax_tendon_strain, tri.kshape_active, tri.flen) == (0.01, 0.033, 0.5, 1.8)
    assert (tri.max_contraction_velocity, tri.minimum_activation, tri.fv_linear_extrap_threshold) == (10.0, 0.01, 0.95)
    sol = read_osim(DATA / "leg6dof9musc_os2x/leg6dof9musc_adjustedMass.osim")["soleus_r"]
    assert isinstance(sol, MuscleParams)
    assert (sol.max_isometric_force, sol.optimal_fiber_length, sol.tendon_slack_length) == (5137.0, 0.092647, 0.25477925)
    assert (sol.vmax, sol.vmax0, sol.damping, sol.af, sol.flen) == (10.0, 5.0, 0.05, 0.3, 1.8)


def test_legacy_gait2392_defaults_block():
    """legacy_v20302_gait2392_simbody.osim has a <defaults><Thelen2003Muscle name="default">.

    Properties a muscle omits come from that block. (In this file every muscle in
    fact writes all its properties, so nothing is inherited; the omitting case is
    exercised by the defaults_block_v20302.osim fixture below.)"""
    path = DATA / "models/legacy_v20302_gait2392_simbody.osim"
    model = read_osim(path)
    _, rmuscles, rdefaults = regex_read(path)
    block = rdefaults["Thelen2003Muscle"]
    assert float(block["Vmax"]) == 10.0 and float(block["max_isometric_force"]) == 546.0
    for name, (_tag, props) in rmuscles.items():
        for field, xml in XML.items():
            src = props if xml in props else block
            assert model[name].as_dict()[field] == float(src[xml]), (name, field)
        assert model.inherited[name] == {f: float(block[x]) for f, x in XML.items() if x not in props}
        assert model.assumed[name] == {}
    assert model.skipped == []


def test_4x_models_record_unused_and_assumed():
    model = read_osim(DATA / "models/leg6dof9musc.osim")
    for name in model:
        assert model.formulation[name] == ("opensim4", "Thelen2003Muscle in a Version 40000 file (OpenSim 4.x)")
        assert model.assumed[name] == {k: NEW4[k] for k in ("minimum_activation", "fv_linear_extrap_threshold",
                                                            "maximum_pennation_angle")}
        assert set(model.assumed_reason[name].values()) == {"the OpenSim 4.x default"}
        assert model.unused[name] == {"appliesForce": "true", "min_control": "0.01", "optimal_force": "1"}
    # the explicit opensim2 reading: the old mapping, said to be a mapping
    old = read_osim(DATA / "models/leg6dof9musc.osim", formulation="opensim2")
    for name in old:
        assert old.assumed[name] == {"vmax0": 5.0, "damping": 0.05}
        assert "vmax / 2" in old.assumed_reason[name]["vmax0"] and "opensim2 reading" in old.assumed_reason[name]["damping"]
        assert old.formulation[name][0] == "opensim2" and "formulation='opensim2' requested" in old.formulation[name][1]
        assert old.unused[name] == model.unused[name]


def test_2x_model_lists_max_contraction_velocity_as_unused():
    model = read_osim(DATA / "models/legacy_v20302_arm26.osim")
    for name in model:
        assert model.unused[name]["max_contraction_velocity"] == "10.00000000"
        assert set(model.unused[name]) == {"isDisabled", "min_control", "max_control", "optimal_force",
                                           "max_contraction_velocity"}
        assert model.assumed[name] == {}


# -- single files: fixtures and copied models ------------------------------------------
def test_tug_of_war_omitted_props_take_4x_defaults():
    model = read_osim(DATA / "Tug_of_War.osim")
    assert (model.name, model.version, model.opensim_version) == ("Tug_of_War", 40000, "4.x")
    assert model.names == ["muscle1", "muscle2"]
    want = {**NEW, **NEW4}
    for name in model:
        p = model[name]
        assert isinstance(p, MuscleParams4) and p == MuscleParams4(max_isometric_force=p.max_isometric_force)
        assert model.assumed[name] == {k: want[k] for k in p.as_dict() if k in want}
        for field, value in want.items():
            assert getattr(p, field) == value
        assert p.optimal_fiber_length == 0.1 and p.tendon_slack_length == 0.2
        assert model.unused[name]["default_fiber_length"] == "0.25"
        assert {"appliesForce", "ignore_tendon_compliance", "ignore_activation_dynamics",
                "default_activation"} <= set(model.unused[name])
    assert model.unused["muscle1"]["default_activation"] == "1"


def test_3x_file_takes_the_4x_defaults(tmp_path):
    """A Version 30000 (or 20303) Thelen2003Muscle is opensim3 (OpenSim 3.1-3.3) with 4.6's defaults (3.x's
    where verified); the why says that 30000 cannot tell 3.0 from 3.1-3.3 and that opensim3.0 follows 3.0."""
    four = read_osim(DATA / "Tug_of_War.osim")
    for version in ("30000", "20303"):
        path = tmp_path / f"tug_{version}.osim"
        path.write_text((DATA / "Tug_of_War.osim").read_text().replace('Version="40000"', f'Version="{version}"'))
        model = read_osim(path)
        assert model.opensim_version == "3.x"
        for name in model:
            form, why = model.formulation[name]
            assert form == "opensim3" and type(model[name]) is MuscleParams3
            assert why.startswith(f"Thelen2003Muscle in a Version {version} file (")
            assert "OpenSim 3.1-3.3's model, the excitation clamped to [minimum_activation, 1]" in why
            assert "formulation opensim3.0 follows OpenSim 3.0" in why
            assert model[name].as_dict() == four[name].as_dict()
            reasons = model.assumed_reason[name]
            assert reasons["flen"] == "the OpenSim 3.x default (v3.2.0's, = 4.6's)"
            assert reasons["minimum_activation"] == "fixed in OpenSim 3.x (= the 4.6 default)"
        assert "cannot tell 3.0 from 3.1-3.3" in model.formulation[model.names[0]][1] or version == "20303"
        three0 = read_osim(path, formulation="opensim3.0")
        assert {three0[n].formulation for n in three0} == {"opensim3.0"}
        assert all(three0[n].as_dict() == four[n].as_dict() for n in three0)


def test_the_version_map_is_one_table():
    """Every Version falls in one row of io/osim.VERSIONS, in order, and the formulation of a
    Thelen2003Muscle follows the spec's map: 2.x opensim2, 3.x and the clamping 4.0 builds opensim3,
    from 30513 (2017-03, the excitation clamp removed) opensim4."""
    assert VERSIONS[0][0] == 0 and all(a[1] + 1 == b[0] for a, b in zip(VERSIONS, VERSIONS[1:]))
    want = {20302: "opensim2", 20303: "opensim3", 30000: "opensim3", 30505: "opensim3", 30512: "opensim3",
            30513: "opensim4", 30517: "opensim4", 40000: "opensim4", 40600: "opensim4"}
    for version, form in want.items():
        assert native_formulation("Thelen2003Muscle", version)[0] == form == version_row(version)[3][0], version
        assert native_formulation("Thelen2003Muscle_Deprecated", version)[0] == "opensim2"
    assert version_row(30000)[3] == ("opensim3", "opensim3.0") and version_row(30512)[3] == ("opensim3",)
    assert "cannot tell 3.0 from 3.1-3.3" in native_formulation("Thelen2003Muscle", 30000)[1]
    for version in (30500, 30512):
        path_why = native_formulation("Thelen2003Muscle", version)[1]
        assert "OpenSim 4.0 development build" in path_why and "opensim3.0" not in path_why


def test_formulation_override_on_a_2x_file():
    """formulation="opensim4" on a 2.x file: Vmax is max_contraction_velocity; Vmax0, damping unused."""
    two = read_osim(DATA / "legacy_v20302_arm26.osim")
    four = read_osim(DATA / "legacy_v20302_arm26.osim", formulation="opensim4")
    for name in two:
        p2, p4 = two[name], four[name]
        assert isinstance(p4, MuscleParams4)
        assert p4.max_contraction_velocity == p2.vmax
        for f in set(p2.FIELDS) & set(p4.FIELDS):
            assert getattr(p4, f) == getattr(p2, f), f
        assert four.assumed[name] == {k: NEW4[k] for k in ("minimum_activation", "fv_linear_extrap_threshold",
                                                           "maximum_pennation_angle")}
        assert all("OpenSim 4.6 default" in r and "not a property of the 2.x model" in r
                   for r in four.assumed_reason[name].values())
        assert {"Vmax0", "damping", "max_contraction_velocity"} <= set(four.unused[name])
        assert "Vmax" not in four.unused[name]
        assert four.formulation[name] == (
            "opensim4", "formulation='opensim4' requested (the default for a Thelen2003Muscle in a Version 20302 "
            "file (OpenSim 2.x) is 'opensim2')")
    # asking for the file's own formulation changes nothing but the reason
    same = read_osim(DATA / "legacy_v20302_arm26.osim", formulation="opensim2")
    assert all(same[n] == two[n] for n in two)
    assert "also the default" in same.formulation["BRA"][1]


def test_formulation_override_on_omitted_2x_values(tmp_path):
    """The fields a 2.x element has keep its 2.x defaults under opensim4; the others take 4.6's."""
    model = read_osim(DATA / "defaults_block_v20302.osim", formulation="opensim4")
    p = model["omits_vmax"]
    assert p.max_contraction_velocity == 12.0  # the block's Vmax
    assert model.inherited["omits_vmax"]["max_contraction_velocity"] == 12.0
    assert (p.deactivation_time_constant, p.kshape_active, p.af) == (0.04, 0.5, 0.3)  # OpenSim 2.x's
    assert model.assumed_reason["omits_vmax"]["af"] == "the OpenSim 2.x default"
    assert p.minimum_activation == 0.01
    q = model["old_pennation_name"]
    assert q.pennation_angle_at_optimal == 0.1


def test_invalid_formulation():
    with pytest.raises(ValueError, match="opensim2.*opensim3.*opensim3.0.*opensim4"):
        read_osim(DATA / "Tug_of_War.osim", formulation="opensim5")


def test_new_defaults_constant_matches_spec_table():
    assert NEW_DEFAULTS == {**CORE, **NEW, "vmax": 10.0}


def test_defaults_block_fixture():
    model = read_osim(DATA / "defaults_block_v20302.osim")
    assert model.names == ["full", "omits_vmax", "old_pennation_name"]
    assert model.inherited["full"] == {} and model.assumed["full"] == {}
    assert model["full"].max_isometric_force == 798.52

    p = model["omits_vmax"]
    assert (p.vmax, p.vmax0, p.damping, p.flen, p.activation_time_constant) == (12.0, 6.0, 0.07, 1.7, 0.011)
    assert p.max_isometric_force == 624.3  # its own value wins over the block's 546
    assert model.inherited["omits_vmax"] == {
        "activation_time_constant": 0.011, "vmax": 12.0, "vmax0": 6.0, "damping": 0.07, "flen": 1.7,
    }
    # neither muscle nor block: the 2.x (seed) defaults
    assert model.assumed["omits_vmax"] == {
        "deactivation_time_constant": 0.04, "fmax_muscle_strain": 0.6, "kshape_active": 0.5,
        "kshape_passive": 4.0, "af": 0.3,
    }
    assert model.unused["omits_vmax"] == {"isDisabled": "false", "max_contraction_velocity": "10.00000000"}

    q = model["old_pennation_name"]
    assert q.pennation_angle_at_optimal == 0.1  # 2.x name 'pennation_angle'
    assert q.max_isometric_force == 546.0 and q.optimal_fiber_length == 0.09
    assert "pennation_angle" not in model.unused["old_pennation_name"]
    assert model.skipped == [("r_shoulder_reserve", "CoordinateActuator"), ("schutte", "Schutte1993Muscle")]


def test_mixed_4x_fixture_deprecated_nested_and_skipped():
    model = read_osim(DATA / "mixed_v40600.osim")
    assert model.version == 40600 and model.opensim_version == "4.x"
    assert model.names == ["core_only", "four_x_extras", "deprecated", "nested"]
    assert model.muscle_types == {"core_only": "Thelen2003Muscle", "four_x_extras": "Thelen2003Muscle",
                                  "deprecated": "Thelen2003Muscle_Deprecated", "nested": "Thelen2003Muscle"}
    assert {n: f for n, (f, _) in model.formulation.items()} == {
        "core_only": "opensim4", "four_x_extras": "opensim4", "deprecated": "opensim2", "nested": "opensim4"}
    assert model.formulation["deprecated"][1] == "Thelen2003Muscle_Deprecated (OpenSim 2.x's model) in a Version 40600 file"
    assert model.formulations == ["opensim4", "opensim2"]
    assert model.skipped == [("millard", "Millard2012EquilibriumMuscle"), ("reserve", "CoordinateActuator")]

    core = model["core_only"]
    assert core.max_isometric_force == 1200.5  # padded text
    assert model.assumed["core_only"] == {**{k: NEW[k] for k in NEW}, **NEW4}

    x = model["four_x_extras"]
    assert (x.max_contraction_velocity, x.minimum_activation, x.maximum_pennation_angle) == (8.0, 0.01, 1.4706289056333368)
    assert (x.fmax_tendon_strain, x.af, x.flen, x.kshape_active) == (0.033, 0.3, 1.8, 0.45)
    assert model.assumed["four_x_extras"] == {
        "pennation_angle_at_optimal": 0.0, "fmax_muscle_strain": 0.6, "kshape_active": 0.45, "kshape_passive": 5.0,
    }
    assert model.unused["four_x_extras"] == {  # the 2.x properties, which OpenSim 4.x ignores, are named
        "ignore_tendon_compliance": "false", "default_activation": "0.05", "default_fiber_length": "0.1",
        "Vmax": "11", "damping": "0.1",
    }

    d = model["deprecated"]  # _Deprecated in a 4.x file: the 2.x defaults, Vmax0 from the file
    assert d.as_dict() == {**MuscleParams().as_dict(), "max_isometric_force": 500.0,
                           "optimal_fiber_length": 0.08, "tendon_slack_length": 0.3, "vmax0": 4.0}
    assert model.unused["deprecated"] == {"max_contraction_velocity": "10"}
    assert "vmax0" not in model.assumed["deprecated"] and model.assumed["deprecated"]["damping"] == 0.05
    assert "Thelen2003Muscle_Deprecated default" in model.assumed_reason["deprecated"]["damping"]

    assert model["nested"].max_isometric_force == 300.0


def test_mixed_fixture_as_opensim2_is_the_old_mapping():
    model = read_osim(DATA / "mixed_v40600.osim", formulation="opensim2")
    assert model.formulations == ["opensim2"]
    x = model["four_x_extras"]
    assert (x.vmax, x.vmax0, x.damping) == (8.0, 4.0, 0.05)  # max_contraction_velocity; Vmax/damping ignored
    assert model.assumed["four_x_extras"] == {
        "pennation_angle_at_optimal": 0.0, "vmax0": 4.0, "fmax_muscle_strain": 0.6, "kshape_active": 0.45,
        "kshape_passive": 5.0, "damping": 0.05,
    }
    assert model.unused["four_x_extras"] == {
        "ignore_tendon_compliance": "false", "default_activation": "0.05", "default_fiber_length": "0.1",
        "fv_linear_extrap_threshold": "0.95", "maximum_pennation_angle": "1.4706289056333368",
        "minimum_activation": "0.01", "Vmax": "11", "damping": "0.1",
    }
    assert model.assumed["core_only"] == {**{k: NEW[k] for k in NEW}, "vmax": 10.0, "vmax0": 5.0, "damping": 0.05}
    reasons = model.assumed_reason["core_only"]
    assert reasons["flen"] == "the OpenSim 4.x default"
    assert reasons["vmax0"].startswith("vmax / 2") and "opensim2 reading of a 4.x Thelen2003Muscle" in reasons["vmax0"]
    assert model["deprecated"] == read_osim(DATA / "mixed_v40600.osim")["deprecated"]
    assert model.params().shape == (4,)


def test_mixed_fixture_as_opensim4():
    model = read_osim(DATA / "mixed_v40600.osim", formulation="opensim4")
    d = model["deprecated"]
    assert isinstance(d, MuscleParams4) and d.max_contraction_velocity == 10.0  # the element's own, no Vmax
    assert model.unused["deprecated"] == {"Vmax0": "4"}
    assert model.params().shape == (4,)


def test_params_refuses_to_mix_formulations():
    model = read_osim(DATA / "mixed_v40600.osim")
    with pytest.raises(ValueError) as ei:
        model.params()
    msg = str(ei.value)
    assert "opensim4: core_only, four_x_extras, nested" in msg and "opensim2: deprecated" in msg
    assert "params_by_formulation" in msg and "formulation=" in msg
    assert isinstance(model.params(["core_only", "nested"]), MuscleParams4)
    assert isinstance(model.params("deprecated"), MuscleParams)
    split = model.params_by_formulation()
    assert list(split) == ["opensim4", "opensim2"]
    assert split["opensim4"][0] == ["core_only", "four_x_extras", "nested"] and split["opensim4"][1].shape == (3,)
    assert split["opensim2"][0] == ["deprecated"] and split["opensim2"][1][0] == model["deprecated"]
    assert list(model.params_by_formulation(["nested", "deprecated", "core_only"])["opensim4"][0]) == ["nested", "core_only"]
    assert "3 opensim4, 1 opensim2" in repr(model)


def test_joint_rule_and_opensim4_rules_in_a_file(tmp_path):
    base = (DATA / "Tug_of_War.osim").read_text()
    flen = "<Flen>1.8</Flen><fv_linear_extrap_threshold>0.6</fv_linear_extrap_threshold>"
    ok = tmp_path / "ok.osim"
    ok.write_text(base.replace("<max_isometric_force>1000</max_isometric_force>",
                               f"<max_isometric_force>1000</max_isometric_force>{flen}", 1))
    assert read_osim(ok)["muscle1"].fv_linear_extrap_threshold == 0.6  # > 1/1.8: valid with this muscle's Flen
    bad = tmp_path / "bad.osim"
    bad.write_text(base.replace("<max_isometric_force>1000</max_isometric_force>",
                                "<max_isometric_force>1000</max_isometric_force><fv_linear_extrap_threshold>0.6"
                                "</fv_linear_extrap_threshold>", 1))
    with pytest.raises(FileFormatError) as ei:
        read_osim(bad)  # > 1/1.4 is needed with the default Flen
    assert "muscle 'muscle1'" in str(ei.value) and "must be > 1/flen" in str(ei.value)
    low = tmp_path / "low.osim"
    low.write_text(base.replace("<max_isometric_force>1000</max_isometric_force>",
                                "<max_isometric_force>1000</max_isometric_force><minimum_activation>0.005"
                                "</minimum_activation>", 1))
    with pytest.raises(FileFormatError, match=r"<minimum_activation> = '0.005' is invalid: .*0.01"):
        read_osim(low)
    # the same value is no field of opensim2: unused, not an error
    assert read_osim(low, formulation="opensim2").unused["muscle1"]["minimum_activation"] == "0.005"


# -- the OsimModel API -----------------------------------------------------------------------
def test_params_stacks_in_the_given_order():
    model = read_osim(DATA / "legacy_v20302_arm26.osim")
    allp = model.params()
    assert allp.shape == (6,)
    assert list(allp.max_isometric_force) == [model[n].max_isometric_force for n in model.names]
    two = model.params(["BRA", "TRIlong"])
    assert two.shape == (2,)
    assert two[0] == model["BRA"] and two[1] == model["TRIlong"]
    assert model.params("BRA").shape == (1,)
    assert "TRIlong" in model and "nope" not in model
    assert model.names == ["TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"]
    assert isinstance(model, OsimModel)
    r = repr(model)
    assert "arm26" in r and "20302" in r and "2.x" in r and "6 muscles" in r and "TRIlong" in r


def test_unknown_muscle_names_close_matches():
    model = read_osim(DATA / "legacy_v20302_arm26.osim")
    with pytest.raises(UnknownMuscleError) as ei:
        model.params(["TRIlong", "TRIlnog"])
    msg = str(ei.value)
    assert "'TRIlnog'" in msg and "did you mean 'TRIlong'" in msg and "BRA" in msg
    with pytest.raises(KeyError):  # UnknownMuscleError is a KeyError
        model["soleus_r"]


def test_unknown_muscle_that_is_skipped_says_its_type():
    model = read_osim(DATA / "defaults_block_v20302.osim")
    with pytest.raises(UnknownMuscleError, match="Schutte1993Muscle"):
        model["schutte"]


def test_model_without_thelen_muscles(tmp_path):
    path = tmp_path / "reserves_only.osim"
    path.write_text(
        '<OpenSimDocument Version="40000"><Model name="r"><ForceSet name="forceset"><objects>'
        '<CoordinateActuator name="tau"><coordinate>q</coordinate></CoordinateActuator>'
        "</objects><groups /></ForceSet></Model></OpenSimDocument>"
    )
    model = read_osim(path)
    assert len(model) == 0 and model.skipped == [("tau", "CoordinateActuator")]
    with pytest.raises(FileFormatError, match="no Thelen2003Muscle"):
        model.params()
    with pytest.raises(UnknownMuscleError, match="CoordinateActuator"):
        model["tau"]


# -- errors --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, problem",
    [
        ("truncated.osim", "malformed XML"),
        ("no_forceset.osim", "no <ForceSet>"),
        ("not_opensim.osim", "root element is <Model> with no <OpenSimDocument Version=...> around it"),
        ("negative_optimal_fiber_length.osim", "<optimal_fiber_length> = '-0.05' is invalid"),
        ("nonnumeric_property.osim", "<tendon_slack_length>: value 'abc' is not a number"),
        ("flen_below_one.osim", "MuscleParams4.flen must be > 1"),
        ("duplicate_muscle.osim", "two muscles are named 'twice'"),
    ],
)
def test_broken_models(name, problem):
    msg = assert_broken(read_osim, name, problem)
    if "bad_muscle" in (BROKEN / name).read_text():
        assert "muscle 'bad_muscle'" in msg


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(FileFormatError, match="no such file") as ei:
        read_osim(tmp_path / "absent.osim")
    assert "absent.osim" in str(ei.value)
    with pytest.raises(FileFormatError, match="is a directory"):
        read_osim(tmp_path)


def test_invalid_value_in_defaults_block_names_the_block(tmp_path):
    text = (DATA / "defaults_block_v20302.osim").read_text().replace(
        "<Vmax>      12.00000000 </Vmax>", "<Vmax> -1 </Vmax>"
    )
    path = tmp_path / "bad_defaults.osim"
    path.write_text(text)
    with pytest.raises(FileFormatError) as ei:
        read_osim(path)
    assert "<defaults>" in str(ei.value) and "omits_vmax" in str(ei.value) and "<Vmax>" in str(ei.value)


# -- OpenSim 4.6 itself -------------------------------------------------------------------------
OPENSIM_CHECKED = ["models/arm26.osim", "models/Tug_of_War.osim", "models/legacy_v20303_arm26.osim",
                   "models/leg6dof9musc.osim"]


@pytest.mark.parametrize("rel", OPENSIM_CHECKED)
def test_values_agree_with_opensim(rel):
    """For 3.x/4.x files, OpenSim 4.6's own Thelen2003Muscle has every value we read."""
    osim = _import_opensim()
    model = read_osim(DATA / rel, formulation="opensim4")  # the 20303 file is opensim3 by default: 4.6 reads it as 4.x
    om = osim.Model(str(DATA / rel))
    muscles = om.getMuscles()
    assert muscles.getSize() == len(model)
    for i in range(muscles.getSize()):
        m = osim.Thelen2003Muscle.safeDownCast(muscles.get(i))
        p = model[m.getName()]
        assert isinstance(p, MuscleParams4)
        for field, xml in XML4.items():
            assert getattr(p, field) == getattr(m, f"get_{xml}")(), (rel, m.getName(), field)


def test_values_agree_with_opensim_fixture():
    """Tug_of_War (every Thelen-specific property omitted): OpenSim 4.6's defaults are ours."""
    osim = _import_opensim()
    model = read_osim(DATA / "Tug_of_War.osim")
    om = osim.Model(str(DATA / "Tug_of_War.osim"))
    for i in range(om.getMuscles().getSize()):
        m = osim.Thelen2003Muscle.safeDownCast(om.getMuscles().get(i))
        for field, xml in XML4.items():
            assert getattr(model[m.getName()], field) == getattr(m, f"get_{xml}")(), field


def test_degrees_sanity():
    # the 2.x arm26 pennation of TRIlong is 12 degrees in radians
    model = read_osim(DATA / "legacy_v20302_arm26.osim")
    assert math.isclose(math.degrees(model["TRIlong"].pennation_angle_at_optimal), 12.0, rel_tol=1e-7)
    assert np.all(model.params().pennation_angle_at_optimal < math.pi / 2)


# -- contact forces: element names with '::' (files OpenSim 4.6 reads) ------------------------------
CONTACT = ["contact_v30000.osim", "contact_v40000.osim"]


@pytest.mark.parametrize("name", CONTACT)
def test_a_model_with_contact_forces_is_read(name):
    """OpenSim writes a contact force's parameters as <HuntCrossleyForce::ContactParametersSet> and
    <ElasticFoundationForce::ContactParametersSet>: names XML 1.0 allows (read as 'malformed XML'
    before, with namespace processing). Seven official models with Thelen muscles have them."""
    path = DATA / name
    model = read_osim(path, formulation="opensim4")
    assert model.version == int(name[9:14]) and model.names == ["lifter"]
    assert sorted(model.skipped) == [("ball_floor_ef", "ElasticFoundationForce"), ("ball_floor_hc", "HuntCrossleyForce")]
    p = model["lifter"]
    assert (p.max_isometric_force, p.optimal_fiber_length, p.tendon_slack_length, p.fmax_tendon_strain) == (400.0, 0.12, 0.15, 0.035)
    version, muscles, _ = regex_read(path)
    want, missing = expected_values(version, *muscles["lifter"], {}, "opensim4")
    assert {f: float(getattr(p, f)) for f in want} == want and set(model.assumed["lifter"]) == missing
    assert read_osim(path).names == ["lifter"]  # and by the file's own version


@pytest.mark.parametrize("name", CONTACT)
def test_a_model_with_contact_forces_agrees_with_opensim(name):
    osim = _import_opensim()
    om = osim.Model(str(DATA / name))
    m = osim.Thelen2003Muscle.safeDownCast(om.getForceSet().get("lifter"))
    p = read_osim(DATA / name, formulation="opensim4")["lifter"]
    for field, xml in XML4.items():
        assert getattr(p, field) == getattr(m, f"get_{xml}")(), field
    assert om.getForceSet().getSize() == 3


def test_other_roots_of_a_model_file(tmp_path):
    """OpenSim reads a document without <OpenSimDocument> as Version 10500 (XMLDocument.cpp) and
    then refuses it as a model (below 10901, Model.cpp); the message says so and how to upgrade."""
    text = (DATA / "contact_v40000.osim").read_text()
    bare = tmp_path / "bare.osim"
    bare.write_text(text.replace('<OpenSimDocument Version="40000">', "").replace("</OpenSimDocument>", ""))
    with pytest.raises(FileFormatError) as ei:
        read_osim(bare)
    msg = str(ei.value)
    assert str(bare) in msg and "version 10500" in msg and "OpenSim 4.6 refuses too" in msg and "OpenSim 3.3" in msg
    other = tmp_path / "other.osim"
    other.write_text("<ControlSet><objects/></ControlSet>")
    with pytest.raises(FileFormatError, match=r"root element is <ControlSet>, expected <OpenSimDocument> \(not an"):
        read_osim(other)


def test_opensim_refuses_a_bare_model_too(tmp_path):
    osim = _import_opensim()
    for rel in ("contact_v40000.osim", "models/legacy_v20302_arm26.osim"):
        text = (DATA / rel).read_text()
        bare = tmp_path / f"bare_{Path(rel).name}"
        bare.write_text(re.sub(r"<OpenSimDocument[^>]*>", "", text).replace("</OpenSimDocument>", ""))
        with pytest.raises(RuntimeError):
            osim.Model(str(bare))
        with pytest.raises(FileFormatError, match="OpenSim 4.6 refuses too"):
            read_osim(bare)
