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
from thelen.plot import plot_curves, plot_simulation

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
    p = read_osim(DATA / "mixed_v40600.osim")["core_only"]  # 4.x constants: Flen 1.4
    fig = plot_curves(p)
    x, y = fig.get_axes()[2].get_lines()[0].get_data()
    assert np.allclose(y, thelen.curves.force_velocity(x, p.af, p.flen))
    with pytest.raises(ValueError):
        plot_curves(read_osim(DATA / "mixed_v40600.osim").params())
    with pytest.raises(ValueError):
        plot_curves(activations=(0.0,))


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
