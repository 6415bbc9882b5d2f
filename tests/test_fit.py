"""thelen.fit: calibration of muscle parameters from synthetic traces of the Rust simulate.

Bounded work: 0.3 s traces, 3 free parameters, a few fits (each compiles its
simulation once; the fit then counts simulations, each with its Jacobian)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("jax", reason="jax is not installed (the jax extra: pip install thelen[jax])")
pytest.importorskip("diffrax", reason="diffrax is not installed (the jax extra: pip install thelen[jax])")

import thelen
from thelen import Signal

TRUE = thelen.MuscleParams(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.4363)
T = np.linspace(0.0, 0.3, 61)
EXC = Signal.steps([0.0, 0.05, 0.1, 0.17, 0.2, 0.26, 0.3], [0.05, 0.05, 0.8, 0.05, 1.0, 0.2, 0.6])
KNOTS = np.linspace(0.0, 0.3, 16)
MTU = Signal.cubic(KNOTS, 0.30 + 0.01 * np.sin(4 * np.pi * KNOTS))
FREE = ["max_isometric_force", "optimal_fiber_length", "tendon_slack_length"]
START = TRUE.replace(max_isometric_force=3100.0, optimal_fiber_length=0.054, tendon_slack_length=0.248)


@pytest.fixture(scope="module")
def truth():
    return thelen.simulate(TRUE, T, EXC, MTU, rtol=1e-12)


def test_recovers_known_parameters_noise_free(truth):
    r = thelen.fit(START, T, EXC, MTU, measured={"tendon_force": truth.tendon_force, "fiber_length": truth.fiber_length}, free=FREE, rtol=1e-10)
    assert r.success and r.status == "converged", r.message
    for k in FREE:
        assert abs(r.values[k] - getattr(TRUE, k)) <= 1e-6 * getattr(TRUE, k), (k, r.values[k])
        assert getattr(r.params, k) == r.values[k]
    assert r.params.pennation_angle_at_optimal == TRUE.pennation_angle_at_optimal  # the rest kept
    assert r.cost_history[-1] < 1e-10 * r.cost_history[0] and all(np.diff(r.cost_history) < 0)
    assert r.n_simulations <= 40
    assert set(r.residuals) == {"tendon_force", "fiber_length"} and r.residuals["tendon_force"].shape == T.shape


def test_with_noise_within_the_standard_errors(truth):
    rng = np.random.default_rng(11)
    sigma_f = 0.01 * truth.tendon_force.max()
    sigma_l = 0.002 * TRUE.optimal_fiber_length
    measured = {"tendon_force": truth.tendon_force + rng.normal(0, sigma_f, T.size),
                "fiber_length": truth.fiber_length + rng.normal(0, sigma_l, T.size)}
    r = thelen.fit(START, T, EXC, MTU, measured=measured, free=FREE,
                   weights={"tendon_force": 1 / sigma_f, "fiber_length": 1 / sigma_l})
    assert r.success, r.message
    for k in FREE:
        se = r.standard_errors[k]
        assert 0 < se < 0.05 * getattr(TRUE, k)
        assert abs(r.values[k] - getattr(TRUE, k)) <= 3 * se, (k, r.values[k], se)
    # the residuals are the noise: their spread is sigma
    assert 0.7 < np.std(r.residuals["tendon_force"]) / sigma_f < 1.3


def test_rank_deficient_is_reported(truth):
    """The activation does not depend on the force or the fiber: those are not identifiable from it."""
    r = thelen.fit(START, T, EXC, MTU, measured={"activation": truth.activation},
                   free=["max_isometric_force", "activation_time_constant"])
    assert r.status == "not_identifiable" and not r.success
    assert any("max_isometric_force" in comb for comb in r.non_identifiable)
    assert math.isinf(r.standard_errors["max_isometric_force"])
    assert "max_isometric_force" in r.message


def test_not_converged_says_so(truth):
    r = thelen.fit(START, T, EXC, MTU, measured={"tendon_force": truth.tendon_force}, free=FREE, max_iterations=1)
    assert r.status == "max_iterations" and not r.success
    assert "best point" in r.message and r.cost_history[-1] < r.cost_history[0]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(measured={"tendon_force": np.full(T.size, np.nan)}), r"measured\['tendon_force'\].*finite"),
        (dict(measured={"tendon_force": np.ones(5)}), r"measured\['tendon_force'\].*one per output time"),
        (dict(measured={"tendon_forse": np.ones(T.size)}), "measured: 'tendon_forse'"),
        (dict(free=["tendon_slack"]), r"free: \['tendon_slack'\]"),
        (dict(bounds={"optimal_fiber_length": (0.06, 0.1)}), r"bounds\['optimal_fiber_length'\].*excludes the start"),
        (dict(bounds={"vmax": (1, 2)}), "bounds: 'vmax' is not a free parameter"),
        (dict(weights={"tendon_force": -1.0}), r"weights\['tendon_force'\]"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    args = dict(measured={"tendon_force": np.ones(T.size)}, free=FREE)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        thelen.fit(START, T, EXC, MTU, **args)


# ---------------------------------------------------------------------------
# thelen fit (the command line)
# ---------------------------------------------------------------------------
def test_cli_fit_writes_the_fitted_values_into_a_copy(tmp_path):
    import difflib
    from pathlib import Path

    from click.testing import CliRunner

    from thelen.cli import main
    from thelen.io import read_osim, write_sto

    model_path = Path(__file__).parent / "data" / "models" / "arm26.osim"
    model = read_osim(model_path)
    name = "TRIlong"
    p = model[name]
    true = p.replace(optimal_fiber_length=p.optimal_fiber_length * 1.04)
    t = np.linspace(0.0, 0.3, 61)
    u = np.where(t < 0.1, 0.05, np.where(t < 0.2, 0.9, 0.3))
    exc = Signal.linear(t, u)
    lmt = true.tendon_slack_length * 1.02 + true.optimal_fiber_length * np.cos(true.pennation_angle_at_optimal) + 0.005 * np.sin(10 * t)
    truth = thelen.simulate(true, t, exc, Signal.cubic(t, lmt), rtol=1e-12)
    write_sto(tmp_path / "exc.sto", (t, {name: u}))
    write_sto(tmp_path / "len.sto", (t, {name: lmt}))
    write_sto(tmp_path / "meas.sto", (t, {f"/forceset/{name}/tendon_force": truth.tendon_force,
                                          f"/forceset/{name}/fiber_length": truth.fiber_length}))
    out = tmp_path / "fitted.osim"
    res = CliRunner().invoke(main, ["fit", str(model_path), "--muscle", name, "--excitation", str(tmp_path / "exc.sto"),
                                    "--mtu-length", str(tmp_path / "len.sto"), "--measured", str(tmp_path / "meas.sto"),
                                    "--free", "optimal_fiber_length", "--rtol", "1e-10", "-o", str(out),
                                    "--plot", str(tmp_path / "fit.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "fit.png").stat().st_size > 0
    assert "converged" in res.output
    fitted = read_osim(out)[name]
    assert abs(fitted.optimal_fiber_length - true.optimal_fiber_length) <= 1e-6 * true.optimal_fiber_length
    before = model_path.read_text(encoding="utf-8").splitlines()
    after = out.read_text(encoding="utf-8").splitlines()
    changed = [d for d in difflib.unified_diff(before, after, lineterm="", n=0) if d[:1] in "+-" and d[:3] not in ("+++", "---")]
    assert len(changed) == 2 and all("optimal_fiber_length" in d for d in changed), changed


def test_cli_fit_bad_free_name_is_one_line(tmp_path):
    from pathlib import Path

    from click.testing import CliRunner

    from thelen.cli import main
    from thelen.io import write_sto

    model_path = Path(__file__).parent / "data" / "models" / "arm26.osim"
    t = np.linspace(0.0, 0.1, 11)
    write_sto(tmp_path / "meas.sto", (t, {"/forceset/TRIlong/tendon_force": np.ones(t.size)}))
    res = CliRunner().invoke(main, ["fit", str(model_path), "--muscle", "TRIlong", "--excitation", "0.5", "--mtu-length", "0.3",
                                    "--measured", str(tmp_path / "meas.sto"), "--free", "optimal_fiber", "-o", str(tmp_path / "f.osim")])
    assert res.exit_code != 0
    assert "free" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "f.osim").exists()
