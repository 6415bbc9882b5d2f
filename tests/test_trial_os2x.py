"""End to end: ``thelen simulate`` replays the published OpenSim 2.x CMC trial.

The 2.x trial (tests/data/leg6dof9musc_os2x, OpenSim 2.x, whose
Thelen2003Muscle is the ``"opensim2"`` formulation: its Version 20302 model
file gets it by default) must match: driven by its own controls.xml
(use_steps=true), its muscle-tendon lengths (natural cubic spline through
the OpenSim 4.6 MuscleAnalysis values at the state times) and its first
states row, the activations within 3e-4 and the fiber lengths within
5e-6 m at every published state time. ``--formulation opensim2`` changes
nothing; read as ``"opensim4"`` (OpenSim's newer Thelen2003Muscle) the same
replay misses by far more than those tolerances.

The 3.x and 4.x trials (the ``"opensim4"`` formulation) are in
tests/test_trial_os3x_os4x.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from thelen.cli import main
from thelen.io import read_osim, read_sto

HERE = Path(__file__).resolve().parent
TRIAL = HERE / "data" / "leg6dof9musc_os2x"

ACT_TOL = 3e-4
FIBER_TOL = 5e-6  # m (0.005 mm)


def replay(tmp_path: Path, model: Path, controls: Path, lengths: Path, states: Path, *extra: str):
    """Run ``thelen simulate`` on a trial; return (model, output table, published states)."""
    out = tmp_path / "out.sto"
    args = ["simulate", str(model), "--excitation", str(controls), "--mtu-length", str(lengths),
            "--initial-state", str(states), "-o", str(out), *extra]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    return read_osim(model), read_sto(out), read_sto(states)


def worst_errors(model, out, states):
    """{muscle: (max |activation error|, max |fiber length error| in m)} at the published state times."""
    # the same instant may be written 0.83 in one file and 0.83000000000000007 in another
    io = np.clip(np.searchsorted(out.time, states.time - 1e-8), 0, out.time.size - 1)
    assert np.abs(out.time[io] - states.time).max() <= 1e-8, "the output must have every published state time"
    errs = {}
    for name in model.names:
        ea = np.abs(out.column(f"/forceset/{name}/activation")[io] - states.muscle_column(name, "activation"))
        el = np.abs(out.column(f"/forceset/{name}/fiber_length")[io] - states.muscle_column(name, "fiber_length"))
        errs[name] = (float(ea.max()), float(el.max()), float(states.time[int(np.argmax(ea))]),
                      float(states.time[int(np.argmax(el))]))
    return errs


def report(title, errs):
    print(f"\n{title}\n{'muscle':14s} {'max |da|':>10s} {'at t (s)':>9s} {'max |dlM| (mm)':>15s} {'at t (s)':>9s}")
    for name, (ea, el, ta, tl) in errs.items():
        print(f"{name:14s} {ea:10.2e} {ta:9.5f} {el * 1e3:15.6f} {tl:9.5f}")


def test_os2x_trial_matches_the_published_states(tmp_path):
    model, out, states = replay(
        tmp_path,
        TRIAL / "leg6dof9musc_adjustedMass.osim",
        TRIAL / "leg6dof9musc_added_mass_controls.xml",
        TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto",
        TRIAL / "leg6dof9musc_added_mass_states.sto",
    )
    assert model.opensim_version == "2.x" and len(model.names) == 9
    # default output times: the muscle-tendon length table's, which are the state times
    assert out.time.size == states.time.size and np.abs(out.time - states.time).max() <= 1e-8
    errs = worst_errors(model, out, states)
    report("2.x trial leg6dof9musc (thelen simulate vs published CMC states)", errs)
    bad = {n: e for n, e in errs.items() if e[0] > ACT_TOL or e[1] > FIBER_TOL}
    assert not bad, f"exceeds activation {ACT_TOL} / fiber length {FIBER_TOL} m: {bad}"
    # the first row is the initial state itself
    for name in model.names:
        assert out.column(f"/forceset/{name}/activation")[0] == states.muscle_column(name, "activation")[0]
        assert out.column(f"/forceset/{name}/fiber_length")[0] == states.muscle_column(name, "fiber_length")[0]


def test_os2x_trial_is_insensitive_to_the_tolerance(tmp_path):
    """The match is the model's, not the integrator's: rtol 1e-7 and 1e-10 agree far inside the tolerances
    (at rtol 1e-6, since cubic knots no longer end steps, the fiber lengths differ by up to 1.1e-6 m:
    still inside FIBER_TOL, not far inside)."""
    args = (TRIAL / "leg6dof9musc_adjustedMass.osim", TRIAL / "leg6dof9musc_added_mass_controls.xml",
            TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto", TRIAL / "leg6dof9musc_added_mass_states.sto")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _, coarse, _ = replay(tmp_path / "a", *args, "--rtol", "1e-7")
    _, fine, _ = replay(tmp_path / "b", *args, "--rtol", "1e-10")
    for j, label in enumerate(coarse.labels):
        if label.endswith("/activation"):
            assert np.abs(coarse.data[:, j] - fine.data[:, j]).max() < ACT_TOL / 10
        if label.endswith("/fiber_length"):
            assert np.abs(coarse.data[:, j] - fine.data[:, j]).max() < FIBER_TOL / 10


def test_os2x_trial_formulation(tmp_path):
    """The file's own formulation is opensim2; asking for it changes no bit; opensim4 does not match."""
    args = (TRIAL / "leg6dof9musc_adjustedMass.osim", TRIAL / "leg6dof9musc_added_mass_controls.xml",
            TRIAL / "leg6dof9musc_added_mass_CMC_MuscleTendonLength_opensim46.sto", TRIAL / "leg6dof9musc_added_mass_states.sto")
    for sub in ("a", "b", "c"):
        (tmp_path / sub).mkdir()
    model, default, states = replay(tmp_path / "a", *args)
    assert {f for f, _ in model.formulation.values()} == {"opensim2"}
    assert model.formulation["soleus_r"][1] == "Thelen2003Muscle in a Version 20302 file (OpenSim 2.x)"
    _, explicit, _ = replay(tmp_path / "b", *args, "--formulation", "opensim2")
    assert explicit.labels == default.labels and np.array_equal(explicit.data, default.data)
    _, four, _ = replay(tmp_path / "c", *args, "--formulation", "opensim4", "--outputs", "all")
    assert "/forceset/soleus_r/clamped_activation" in four.labels
    errs = worst_errors(model, four, states)
    report("2.x trial read as opensim4 (thelen simulate --formulation opensim4 vs published states)", errs)
    assert max(e[0] for e in errs.values()) > 10 * ACT_TOL
    assert max(e[1] for e in errs.values()) > 10 * FIBER_TOL
