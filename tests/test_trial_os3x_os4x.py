"""End to end: ``thelen simulate`` replays the published OpenSim 3.x and 4.x CMC trials.

Two trials (tests/data/ATTRIBUTION.md), written by OpenSim's newer
``Thelen2003Muscle`` (the ``"opensim4"`` formulation, which ``read_osim``
gives their Version 40000 model files by default):

* ``leg6dof9musc_os4x``: OpenSim 4.x, 9 muscles, stance, 427 state rows;
* ``gait2354_os3x``: OpenSim 3.x (the model re-saved in 4.0 format
  since), 54 muscles, walking, 522 state rows.

Each is run through the CLI with its own controls.xml (use_steps=true), the
muscle-tendon lengths and lengthening speeds that OpenSim 4.6's
MuscleAnalysis gives at the published state times (``--mtu-speed``: a
cubic Hermite interpolation through both, see below) and its first
published state row as the initial state, as OpenSim 4.6's own forward
re-simulation of the same trial was run (``*_forward_opensim46.sto``:
coordinates prescribed by a natural cubic spline through the published
coordinates, excitations from controls.xml, the first published row as the
initial state with no equilibration, accuracy 1e-9).

The published activations and fiber lengths came out of CMC's own
integration (tolerance 1e-5), so neither OpenSim 4.6 nor thelen reproduces
them exactly. The yardstick is OpenSim 4.6's own discrepancy, measured here
per muscle from the forward file: for every muscle, thelen's worst error
against the published states must not exceed ``max(1.1 x OpenSim's,
OpenSim's + 1e-6)`` (activation; fiber length in m). Measured (rtol 1e-8):
thelen's error is within 0.05 % of OpenSim's for every muscle but one;
med_gas_l of gait2354 misses by 5.1e-7 m where OpenSim misses by 2.2e-7 m
(the 1e-6 margin), at the instant its muscle-tendon length jumps (below).

thelen must also agree with the forward re-simulation itself, far more
closely: activation within 1e-6 and fiber length within 1e-7 m at every
published time, except in muscles whose muscle-tendon length jumps between
two rows (a wrapping surface engaging: med_gas_l by 0.45 mm within 1.5 us at
t = 1.04193 s, grac_l by 0.08 mm near 1.0963 s; found below from the tables
themselves), where the two interpolate the jump differently (OpenSim
evaluates the path at each step; thelen has only the samples) and the fiber
lengths may differ by up to 5e-6 m.

Why ``--mtu-speed``: a natural cubic spline through samples with such a
jump rings around it; at low activation the fiber follows the spline's
overshoot, and med_gas_l then misses OpenSim by 0.2 mm. The Hermite
interpolation (each row's length and lengthening speed) has no overshoot.
leg6dof9musc has no jump and passes with the plain spline too (tested).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from thelen.cli import main
from thelen.io import read_osim, read_sto

DATA = Path(__file__).resolve().parent / "data"

TRIALS = {
    "leg6dof9musc_os4x": dict(
        model="leg6dof9musc_RRA_adjusted.osim",
        controls="leg6dof9musc_CMC_controls.xml",
        lengths="leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto",
        speeds="leg6dof9musc_CMC_MuscleTendonLengtheningSpeed_opensim46.sto",
        states="leg6dof9musc_CMC_states.sto",
        forward="leg6dof9musc_stance_forward_opensim46.sto",
        version=40000, muscles=9, rows=427,
    ),
    "gait2354_os3x": dict(
        model="subject01_simbody_adjusted.osim",
        controls="subject01_walk1_controls.xml",
        lengths="subject01_walk1_CMC_MuscleTendonLength_opensim46.sto",
        speeds="subject01_walk1_CMC_MuscleTendonLengtheningSpeed_opensim46.sto",
        states="subject01_walk1_states.sto",
        forward="gait2354_walk1_forward_opensim46.sto",
        version=40000, muscles=54, rows=522,
    ),
}

MARGIN = 1e-6  # activation, and fiber length in m: thelen <= max(1.1 x OpenSim's error, OpenSim's + MARGIN)
FORWARD_ACT = 1e-6  # thelen vs OpenSim 4.6's forward re-simulation: activation
FORWARD_FIBER = 1e-7  # m, fiber length
FORWARD_FIBER_AT_A_JUMP = 5e-6  # m, in a muscle whose muscle-tendon length jumps between two rows
JUMP = 1e-5  # m: a step of the length table this far from the trapezoid of its speeds is a jump (smooth steps: <= 2.8e-6)


def files(trial: str) -> dict[str, Path]:
    return {k: DATA / trial / v for k, v in TRIALS[trial].items() if isinstance(v, str)}


def replay(tmp_path: Path, trial: str, *extra: str, speeds: bool = True):
    """``thelen simulate`` with the default formulation; returns (model, output table, CLI output)."""
    f = files(trial)
    out = tmp_path / "out.sto"
    args = ["simulate", str(f["model"]), "--excitation", str(f["controls"]), "--mtu-length", str(f["lengths"]),
            "--initial-state", str(f["states"]), "-o", str(out), *extra]
    if speeds:
        args += ["--mtu-speed", str(f["speeds"])]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    return read_osim(f["model"]), read_sto(out), res.output


def at_rows(table, times: np.ndarray) -> np.ndarray:
    """Row indices of ``table`` at ``times`` (the same instant may be written 0.83 and 0.83000000000000007)."""
    i = np.clip(np.searchsorted(table.time, times - 1e-8), 0, table.time.size - 1)
    assert np.abs(table.time[i] - times).max() <= 1e-8, "the table must have every published state time"
    return i


def errors(trial: str, out) -> dict[str, dict[str, tuple[float, float]]]:
    """{muscle: {"thelen", "opensim", "thelen_vs_opensim": (max |activation error|, max |fiber length error| m)}}."""
    f = files(trial)
    model, states, fwd = read_osim(f["model"]), read_sto(f["states"]), read_sto(f["forward"])
    io, jf = at_rows(out, states.time), at_rows(fwd, states.time)
    res = {}
    for n in model.names:
        pub = (states.muscle_column(n, "activation"), states.muscle_column(n, "fiber_length"))
        th = (out.column(f"/forceset/{n}/activation")[io], out.column(f"/forceset/{n}/fiber_length")[io])
        os_ = (fwd.column(f"{n}|activation")[jf], fwd.column(f"{n}|fiber_length")[jf])
        worst = lambda x, y: tuple(float(np.abs(a - b).max()) for a, b in zip(x, y))  # noqa: E731
        res[n] = {"thelen": worst(th, pub), "opensim": worst(os_, pub), "thelen_vs_opensim": worst(th, os_)}
    return res


def jumps(trial: str) -> set[str]:
    """Muscles whose muscle-tendon length jumps between two rows (wrapping), from the two tables."""
    f = files(trial)
    lengths, speeds = read_sto(f["lengths"]), read_sto(f["speeds"])
    dt = np.diff(lengths.time)
    out = set()
    for n in read_osim(f["model"]).names:
        y, v = lengths.column(n), speeds.column(n)
        if np.abs(np.diff(y) - 0.5 * (v[1:] + v[:-1]) * dt).max() > JUMP:
            out.add(n)
    return out


def report(title: str, errs) -> None:
    print(f"\n{title}\n{'muscle':14s} {'thelen |da|':>11s} {'OpenSim |da|':>12s} {'th-OS |da|':>11s} "
          f"{'thelen |dlM| m':>14s} {'OpenSim |dlM| m':>15s} {'th-OS |dlM| m':>14s}")
    for n, e in errs.items():
        print(f"{n:14s} {e['thelen'][0]:11.2e} {e['opensim'][0]:12.2e} {e['thelen_vs_opensim'][0]:11.2e} "
              f"{e['thelen'][1]:14.2e} {e['opensim'][1]:15.2e} {e['thelen_vs_opensim'][1]:14.2e}")
    for j, what in ((0, "activation"), (1, "fiber length (m)")):
        for key in ("thelen", "opensim", "thelen_vs_opensim"):
            n = max(errs, key=lambda m: errs[m][key][j])
            print(f"worst {what:16s} {key:18s} {errs[n][key][j]:.3e} ({n})")


def check_against_opensim(trial: str, errs) -> None:
    bad = []
    for n, e in errs.items():
        for j, what in ((0, "activation"), (1, "fiber length")):
            limit = max(1.1 * e["opensim"][j], e["opensim"][j] + MARGIN)
            if not e["thelen"][j] <= limit:
                bad.append(f"{n} {what}: thelen {e['thelen'][j]:.3e} > {limit:.3e} (OpenSim {e['opensim'][j]:.3e})")
    assert not bad, f"{trial}: thelen is further from the published states than OpenSim 4.6: {bad}"
    jumping = jumps(trial)
    for n, e in errs.items():
        da, dl = e["thelen_vs_opensim"]
        assert da <= FORWARD_ACT, (trial, n, da)
        assert dl <= (FORWARD_FIBER_AT_A_JUMP if n in jumping else FORWARD_FIBER), (trial, n, dl, n in jumping)


@pytest.mark.parametrize("trial", list(TRIALS))
def test_trial_matches_the_published_states_as_closely_as_opensim(tmp_path, trial):
    spec = TRIALS[trial]
    model, out, text = replay(tmp_path, trial, "--outputs", "all")  # every quantity (the default writes 8)
    assert model.version == spec["version"] and len(model) == spec["muscles"]
    # the default formulation: opensim4, from the file, and the CLI says so
    assert {f for f, _ in model.formulation.values()} == {"opensim4"}
    assert "opensim4: Thelen2003Muscle in a Version 40000 file (OpenSim 4.x)" in text
    assert out.metadata["formulation"] == "opensim4 (Thelen2003Muscle in a Version 40000 file (OpenSim 4.x))"
    for q in ("tendon_force", "fiber_velocity", "clamped_activation", "fiber_clamped"):
        assert f"/forceset/{model.names[0]}/{q}" in out.labels
    # default output times: the lengths table's, which are the state times
    assert out.time.size == spec["rows"]
    errs = errors(trial, out)
    report(f"{trial}: thelen simulate (opensim4) and OpenSim 4.6's forward run vs the published CMC states", errs)
    check_against_opensim(trial, errs)
    # the first row is the initial state itself
    states = read_sto(files(trial)["states"])
    for n in model.names:
        assert out.column(f"/forceset/{n}/activation")[0] == states.muscle_column(n, "activation")[0]
        assert out.column(f"/forceset/{n}/fiber_length")[0] == states.muscle_column(n, "fiber_length")[0]


def test_jumps_are_found_where_expected():
    assert jumps("leg6dof9musc_os4x") == set()
    assert jumps("gait2354_os3x") == {"med_gas_l", "grac_l"}


def test_4x_trial_with_the_plain_spline(tmp_path):
    """Without --mtu-speed (the natural cubic spline through the lengths) the 4.x trial passes too."""
    _, out, _ = replay(tmp_path, "leg6dof9musc_os4x", speeds=False)
    errs = errors("leg6dof9musc_os4x", out)
    report("leg6dof9musc_os4x without --mtu-speed", errs)
    check_against_opensim("leg6dof9musc_os4x", errs)


def test_4x_trial_is_insensitive_to_the_tolerance(tmp_path):
    """The agreement is the model's, not the integrator's: rtol 1e-7 and 1e-10 agree far inside it
    (at rtol 1e-6, since cubic knots no longer end steps, the fiber lengths differ by up to 2.4e-7 m)."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _, coarse, _ = replay(tmp_path / "a", "leg6dof9musc_os4x", "--rtol", "1e-7", "-q")
    _, fine, _ = replay(tmp_path / "b", "leg6dof9musc_os4x", "--rtol", "1e-10", "-q")
    for j, label in enumerate(coarse.labels):
        if label.endswith("/activation"):
            assert np.abs(coarse.data[:, j] - fine.data[:, j]).max() < 1e-6
        if label.endswith("/fiber_length"):
            assert np.abs(coarse.data[:, j] - fine.data[:, j]).max() < 1e-7


@pytest.mark.parametrize("trial", list(TRIALS))
def test_the_2x_formulation_does_not_match(tmp_path, trial):
    """Read as opensim2 (the old decision: a 4.x muscle mapped onto the 2.x model), the same
    replay misses the published states by far more than OpenSim 4.6 does."""
    model, out, text = replay(tmp_path, trial, "--formulation", "opensim2")
    assert {f for f, _ in model.formulation.values()} == {"opensim4"}  # the file's default ...
    assert "formulation='opensim2' requested" in text  # ... overridden, and said
    assert out.metadata["formulation"].startswith("opensim2 (formulation='opensim2' requested")
    f = files(trial)
    states = read_sto(f["states"])
    io = at_rows(out, states.time)
    worst_a = max(float(np.abs(out.column(f"/forceset/{n}/activation")[io] - states.muscle_column(n, "activation")).max())
                  for n in model.names)
    worst_l = max(float(np.abs(out.column(f"/forceset/{n}/fiber_length")[io] - states.muscle_column(n, "fiber_length")).max())
                  for n in model.names)
    print(f"\n{trial} as opensim2: worst activation error {worst_a:.3e}, fiber length {worst_l * 1e3:.3f} mm")
    assert worst_a > 1e-2 and worst_l > 5e-4
