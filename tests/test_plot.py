"""thelen.plot: the curves figure and the simulation figure (Agg, saved files, labels, legends)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

import thelen
from thelen.cli import demo_inputs
from thelen.io import read_osim
from thelen.plot import curve_params, plot_curves, plot_simulation

DATA = Path(__file__).resolve().parent / "data"


def _labels(ax):
    return ax.get_xlabel(), ax.get_ylabel()


def test_import_thelen_does_not_import_matplotlib():
    code = "import sys, thelen, thelen.plot, thelen.cli; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_plot_curves_four_labelled_panels(tmp_path):
    path = tmp_path / "curves.png"
    fig = plot_curves(path=path)
    axes = fig.get_axes()
    assert len(axes) == 4
    titles = [ax.get_title() for ax in axes]
    for word in ("Active force-length", "Passive force-length", "Force-velocity", "Tendon force-strain"):
        assert any(word in t for t in titles), word
    for ax in axes:
        x, y = _labels(ax)
        assert x and y and ax.get_legend() is not None
    assert "(%)" in axes[3].get_xlabel()
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_curves_activations_and_values():
    fig = plot_curves(activations=(1.0, 0.4))
    ax = fig.get_axes()[0]
    lines = ax.get_lines()
    assert len(lines) == 2
    x, y = lines[1].get_data()
    assert np.allclose(y, 0.4 * thelen.curves.active_force_length(x))
    assert y.max() == pytest.approx(0.4, abs=1e-4)


def test_plot_curves_of_a_model_muscle():
    p = read_osim(DATA / "legacy_v20302_arm26.osim")["TRIlong"]  # opensim2
    fig = plot_curves(p)
    x, y = fig.get_axes()[2].get_lines()[0].get_data()  # a = 1: Vmax(1) = vmax
    assert np.allclose(y, thelen.curves.force_velocity(x, p.af, p.flen))
    x, y = fig.get_axes()[2].get_lines()[2].get_data()  # a = 0.25: spans Vmax(0.25) / vmax = (5 + 0.25 * 5) / 10
    assert x.min() == pytest.approx(-0.625) and y.max() < 0.25 * p.flen
    with pytest.raises(ValueError):
        plot_curves(read_osim(DATA / "mixed_v40600.osim").params(["core_only", "nested"]))  # a set, not one muscle
    with pytest.raises(ValueError):
        plot_curves(activations=(0.0,))


def test_plot_curves_opensim4_are_the_core_model():
    """The opensim4 curves come from thelen.evaluate: OpenSim 4.6's equations (docs/opensim4.md)."""
    p = thelen.MuscleParams4(max_isometric_force=1200.5, optimal_fiber_length=0.12, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.1)  # 4.6's defaults otherwise: Flen 1.4
    fig = plot_curves(p, activations=(1.0, 0.5))
    ax_a, ax_p, ax_v, ax_t = fig.get_axes()
    x, y = ax_a.get_lines()[1].get_data()
    assert np.allclose(y, 0.5 * np.exp(-((x - 1) ** 2) / p.kshape_active), rtol=1e-13)
    x, y = ax_p.get_lines()[0].get_data()
    k, e0 = p.kshape_passive, p.fmax_muscle_strain
    assert np.allclose(y, np.where(x > 1, (np.exp(k * (x - 1) / e0) - 1) / (np.exp(k) - 1), 0.0), rtol=1e-12, atol=0)
    x, y = ax_t.get_lines()[0].get_data()
    assert np.all(y[x <= 0] == 0)  # no offset at slack
    x, y = ax_t.get_lines()[1].get_data()
    assert y[0] == pytest.approx(1.0, abs=1e-12)  # f_SE(eps0) = 1
    for line, a in zip(ax_v.get_lines()[:2], (1.0, 0.5)):
        v, f = line.get_data()
        assert v.min() == pytest.approx(-(0.25 + 0.75 * a), rel=1e-12)  # F = 0: -(0.25 + 0.75 a) vmax l0
        assert np.interp(0.0, v, f) == pytest.approx(a, rel=1e-3)  # isometric: f_V = 1 (sampled)
        assert f.max() >= p.flen * a  # beyond the extrapolation threshold
    assert "opensim4" in fig._suptitle.get_text() and "4.6's defaults" in fig._suptitle.get_text()


def test_plot_curves_overlay_of_both_formulations(tmp_path):
    path = tmp_path / "both.png"
    fig = plot_curves([thelen.MuscleParams(), thelen.MuscleParams4()], path, activations=(1.0, 0.5))
    ax_a, ax_p, ax_v, ax_t = fig.get_axes()
    assert len(ax_a.get_lines()) == 4 and len(ax_v.get_lines()) >= 4
    labels = [t.get_text() for t in ax_a.get_legend().get_texts()]
    assert labels == ["opensim2, a = 1", "opensim2, a = 0.5", "opensim4, a = 1", "opensim4, a = 0.5"]
    styles = {line.get_linestyle() for line in ax_a.get_lines()}
    assert styles == {"-", "--"}
    assert "opensim2 (OpenSim 2.x) vs opensim4 (OpenSim 4.x)" in fig._suptitle.get_text()
    # the two tendon curves differ (2.x's offset and rounded constants)
    y2, y4 = ax_t.get_lines()[0].get_ydata(), ax_t.get_lines()[2].get_ydata()
    assert y2[0] > 0 and y4[0] == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = plot_curves((thelen.MuscleParams4(), thelen.MuscleParams4(flen=1.8)), labels=("4.6", "Flen 1.8"))
    assert [t.get_text() for t in fig.get_axes()[0].get_legend().get_texts()][0] == "4.6, a = 1"
    with pytest.raises(ValueError, match="labels"):
        plot_curves([thelen.MuscleParams(), thelen.MuscleParams4()], labels=["one"])
    with pytest.raises(ValueError, match="1 to 3"):
        plot_curves([thelen.MuscleParams()] * 4)


def test_plot_curves_of_opensim3_params(tmp_path):
    """OpenSim 3.x's formulations: opensim4's curves (only the activation dynamics differ), their
    own labels, their defaults named; curve_params gives their defaults; a 3.0 result plots."""
    four = plot_curves(thelen.MuscleParams4(), activations=(1.0, 0.5))
    for cls, label in [(thelen.MuscleParams3, "opensim3 (OpenSim 3.1-3.3)"), (thelen.MuscleParams30, "opensim3.0 (OpenSim 3.0)")]:
        fig = plot_curves(cls(), tmp_path / "c.png", activations=(1.0, 0.5))
        assert label in fig._suptitle.get_text() and "defaults" in fig._suptitle.get_text()
        assert "fv_linear_extrap_threshold" in fig._supxlabel.get_text()
        for ax, ax4 in zip(fig.get_axes(), four.get_axes()):
            for line, line4 in zip(ax.get_lines(), ax4.get_lines()):
                assert np.array_equal(line.get_xdata(), line4.get_xdata()) and np.array_equal(line.get_ydata(), line4.get_ydata())
        sets, title = curve_params(formulation=cls.FORMULATION)
        assert sets == [cls()] and title is None
    fig = plot_curves([thelen.MuscleParams3(), thelen.MuscleParams30(flen=1.8)])
    assert "opensim3 (OpenSim 3.1-3.3) vs opensim3.0 (OpenSim 3.0)" in fig._suptitle.get_text()
    p = thelen.MuscleParams30(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                              pennation_angle_at_optimal=0.4363)
    t = np.linspace(0, 0.2, 41)
    r = thelen.simulate(p, t, thelen.Signal.steps([0, 0.1, 0.2], [0.0, 0.0, 0.8]), 0.3)
    fig = plot_simulation(r, ["soleus30"], path=tmp_path / "s.png")
    assert np.allclose(fig.get_axes()[2].get_lines()[0].get_ydata(), r.tendon_force)


def test_plot_simulation_of_an_opensim4_result():
    p = thelen.MuscleParams4(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25,
                             pennation_angle_at_optimal=0.4363)
    t = np.linspace(0, 0.2, 41)
    r = thelen.simulate(p, t, thelen.Signal.steps([0, 0.1, 0.2], [0.05, 0.05, 0.8]), 0.3)
    fig = plot_simulation(r, ["soleus4"])
    assert np.allclose(fig.get_axes()[2].get_lines()[0].get_ydata(), r.tendon_force)


def test_plot_simulation_one_muscle(tmp_path):
    params, t, u, lmt = demo_inputs()
    r = thelen.simulate(params, t, u, lmt)
    path = tmp_path / "sim.png"
    fig = plot_simulation(r, ["soleus_r"], path)
    axes = fig.get_axes()
    assert len(axes) == 3
    assert [ax.get_ylabel() for ax in axes] == ["excitation, activation (0-1)", "fiber length (mm)", "tendon force (N)"]
    assert axes[2].get_xlabel() == "time (s)"
    assert np.allclose(axes[1].get_lines()[0].get_ydata(), r.fiber_length * 1000)
    assert path.stat().st_size > 10_000


def test_plot_simulation_many_muscles(tmp_path):
    m = read_osim(DATA / "legacy_v20302_arm26.osim")
    t = np.linspace(0, 0.3, 61)
    u = thelen.Signal.steps([0, 0.1, 0.2, 0.3], [0.05, 0.05, 0.8, 0.2])
    # h_max: without it the library's integrator fails here (a trial step leaving the domain is fatal; see test_cli)
    r = thelen.simulate(m.params(), t, u, 0.3 * np.ones(6), names=m.names, h_max=0.005)
    fig = plot_simulation(r, path=tmp_path / "six.pdf")
    assert len(fig.get_axes()[2].get_lines()) == 6
    assert fig.legends and [x.get_text() for x in fig.legends[0].get_texts()][:6] == m.names
    assert (tmp_path / "six.pdf").read_bytes()[:4] == b"%PDF"
    with pytest.raises(ValueError):
        plot_simulation(r, names=["a"])
