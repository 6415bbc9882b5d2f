"""The documentation's figures, made from the repository's own files each time
the site is built (``make docs`` runs ``python docs/make_figures.py docs/img``;
the PNGs are not committed).

* ``curves.png`` (docs/formulations.md): the normalized curves of gait2392's
  soleus in both formulations, overlaid (``thelen.plot.plot_curves``);
* ``trial.png`` (docs/workflow.md): three muscles of the bundled OpenSim 4.x
  CMC trial simulated from its files, against OpenSim's CMC states
  (``thelen.plot.plot_simulation`` with ``reference=``), and ``compare.png``:
  the same against OpenSim's states, muscle by muscle (``thelen.compare``,
  ``thelen.plot.plot_comparison``);
* ``sweep.png`` (docs/sweeps.md): the sweep of the sweeps page (200 Latin-
  hypercube sets of the soleus), each summary against each parameter
  (``thelen.sensitivity.plot_summary``).

Needs the ``plot`` and ``sweep`` extras (matplotlib, xarray, scipy). Each
figure is written to a temporary name and renamed, so a figure is complete
or absent.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRIAL = ROOT / "tests" / "data" / "leg6dof9musc_os4x"
SOLEUS = dict(max_isometric_force=3549.0, optimal_fiber_length=0.05, tendon_slack_length=0.25, pennation_angle_at_optimal=0.43633231)


def _write(path: Path, draw) -> None:
    import matplotlib.pyplot as plt

    tmp = path.with_name(path.stem + ".partial.png")
    fig = draw(tmp)
    if fig is not None:  # plot_summary closes its own
        plt.close(fig)
    os.replace(tmp, path)
    print(f"  {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


def curves(path: Path) -> None:
    import thelen
    from thelen.plot import plot_curves

    both = [thelen.MuscleParams(**SOLEUS), thelen.MuscleParams4(**SOLEUS)]
    _write(path, lambda p: plot_curves(both, p, labels=["opensim2", "opensim4"], title="gait2392 soleus: the curves of both formulations"))


def _trial_result():
    import thelen

    t = thelen.io.load_trial(
        TRIAL / "leg6dof9musc_RRA_adjusted.osim",
        excitation=TRIAL / "leg6dof9musc_CMC_controls.xml",
        mtu_length=TRIAL / "leg6dof9musc_CMC_MuscleTendonLength_opensim46.sto",
        initial_state=TRIAL / "leg6dof9musc_CMC_states.sto",
        muscles=["soleus_r", "tib_ant_r", "med_gas_r"],
    )
    return thelen.simulate(t, rtol=1e-7)


def trial(path: Path) -> None:
    from thelen.plot import plot_simulation

    result = _trial_result()
    states = str(TRIAL / "leg6dof9musc_CMC_states.sto")
    _write(path, lambda p: plot_simulation(result, path=p, reference=states, title="leg6dof9musc stance (OpenSim 4.x CMC): thelen, and OpenSim's states dotted"))


def compare(path: Path) -> None:
    import thelen
    from thelen.plot import plot_comparison

    c = thelen.compare(_trial_result(), str(TRIAL / "leg6dof9musc_CMC_states.sto"))
    _write(path, lambda p: plot_comparison(c, p, title="thelen against OpenSim's CMC states (leg6dof9musc, OpenSim 4.x)"))


def sweep(path: Path) -> None:
    import numpy as np

    import thelen
    from thelen import sampling
    from thelen.sensitivity import plot_summary

    soleus = thelen.MuscleParams(**SOLEUS)
    u = thelen.Signal.steps([0.0, 0.2, 0.5, 1.0], [0.05, 0.05, 1.0, 0.05])
    knots = np.linspace(0.0, 1.0, 51)
    lmt = thelen.Signal.cubic(knots, 0.295 + 0.01 * np.sin(2 * np.pi * knots))
    sets = sampling.latin_hypercube(soleus, {"optimal_fiber_length": "±10%", "tendon_slack_length": "±5%"}, 200, rng=1)
    ds = thelen.sweep(sets, thelen.Scenario(np.linspace(0.0, 1.0, 101), u, lmt), chunk=100)

    _write(path, lambda p: plot_summary(ds, p, format="png"))


FIGURES = {"curves.png": curves, "trial.png": trial, "compare.png": compare, "sweep.png": sweep}


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python docs/make_figures.py OUTPUT_DIR", file=sys.stderr)
        return 2
    import matplotlib

    matplotlib.use("Agg")
    out = Path(argv[0]).resolve()
    out.mkdir(parents=True, exist_ok=True)
    print(f"make_figures: {len(FIGURES)} figures in {out}")
    for name, make in FIGURES.items():
        make(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
