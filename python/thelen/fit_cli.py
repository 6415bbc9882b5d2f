"""``thelen fit``: fit parameters of one muscle to measured traces and write
them into a copy of the model file (the jax extra). A thin layer: the muscle's
inputs come from :func:`thelen.io.load_trial`, the fit is :func:`thelen.fit`,
the copy :func:`thelen.fit.write_fitted_osim`."""

from __future__ import annotations

import click

from ._click import FORMULATION_CHOICES, FORMULATION_METAVAR, Finite, fail
from ._outputs import PendingFiles, check_input, check_output, refuse_overwriting_inputs
from ._text import table

FIT_HELP = """Fit parameters of one muscle to measured traces, and write them into a copy of MODEL.

The muscle is simulated with thelen.jax (the jax extra: pip install
thelen[jax]) under --excitation (a value, a controls .xml or a .sto table, as
for `thelen simulate`) and --mtu-length (a value or a .sto table, natural
cubic spline), and its --free parameters (comma-separated field names, e.g.
optimal_fiber_length,tendon_slack_length) are estimated by least squares
against every quantity of the muscle in --measured (a .sto table with columns
such as /forceset/NAME/tendon_force and /forceset/NAME/fiber_length, as
`thelen simulate` writes them), at its rows' times. The output is a copy of
MODEL with the fitted values in the muscle's properties, every other byte
unchanged; --plot draws measured against fitted. A fit that does not
converge, or whose parameters the traces do not determine, writes nothing
and exits with status 1.

\b
Example:
  thelen fit arm26.osim --muscle TRIlong --excitation 0.5 --mtu-length lengths.sto \\
      --measured trial.sto --free optimal_fiber_length,tendon_slack_length -o fitted.osim
"""


@click.command("fit", help=FIT_HELP, short_help="Fit a muscle's parameters to measured traces (the jax extra).")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", required=True, metavar="NAME", help="The muscle to fit.")
@click.option("--excitation", required=True, metavar="FILE.xml|FILE.sto|VALUE", help="Its excitation.")
@click.option("--mtu-length", "mtu_length", required=True, metavar="FILE.sto|VALUE", help="Its muscle-tendon length, m.")
@click.option("--measured", required=True, metavar="FILE.sto", help="The measured quantities of the muscle.")
@click.option("--free", required=True, metavar="NAMES", help="Comma-separated fields to fit.")
@click.option("--rtol", type=Finite(), default=1e-8, show_default=True, help="Relative tolerance of the simulations.")
@click.option("-o", "--output", "output", required=True, metavar="FITTED.osim", help="The model with the fitted values.")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw measured against fitted (.png, .pdf or .svg).")
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
@click.option("--formulation", type=click.Choice(FORMULATION_CHOICES), default=None, metavar=FORMULATION_METAVAR,
              help="Read the muscle as this formulation (default: by element and file version, as thelen simulate).")
def fit_command(model, muscle, excitation, mtu_length, measured, free, rtol, output, plot_path, quiet, formulation):
    import numpy as np

    from .cli import _plot_module, _read_model, _value_or_path
    from .errors import FileFormatError
    from .fit import fit as run_fit, plot_fit, write_fitted_osim
    from .io import load_trial, read_sto
    from .simulation import SIM_OUTPUTS_OF

    out = check_output(output, (".osim",), "fitted model")
    assert out is not None  # -o is required
    png = check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    refuse_overwriting_inputs({"-o": output, "--plot": plot_path},
                              {"MODEL": model, "--excitation": _value_or_path(excitation),
                               "--mtu-length": _value_or_path(mtu_length), "--measured": measured})
    if png is not None:
        _plot_module()
    m = _read_model(model, formulation)
    names = [n.strip() for n in muscle.split(",") if n.strip()]
    if len(names) != 1:
        raise fail(f"--muscle: name one muscle, got {', '.join(names) or 'none'}")
    name = names[0]
    params = m[name]
    tab = read_sto(check_input(measured, "the measured traces"))
    t = np.asarray(tab.time, dtype=float)
    traces = {}
    for q in SIM_OUTPUTS_OF[params.formulation]:
        if q in ("excitation", "mtu_length", "mtu_speed"):  # inputs, not measurements
            continue
        try:
            traces[q] = np.asarray(tab.muscle_column(name, q), dtype=float)
        except (FileFormatError, ValueError, KeyError):
            continue
    if not traces:
        raise fail(f"{tab.path}: no column of muscle {name!r} is a quantity of the model (e.g. /forceset/{name}/tendon_force)")
    # the muscle's inputs as thelen simulate reads them (matched by name, the same interpolation)
    # (only the inputs are used: the fit starts from its own state, so the start is the one that needs no speed)
    trial = load_trial(m, excitation=_value_or_path(excitation), mtu_length=_value_or_path(mtu_length), muscles=[name],
                       formulation=formulation, t=t, start="equilibrium")
    _, _, exc_sig, mtu_sig = trial.groups[0]
    exc_sig = exc_sig.row(0) if exc_sig.n_muscles else exc_sig
    mtu_sig = mtu_sig.row(0) if mtu_sig.n_muscles else mtu_sig
    free_names = [f.strip() for f in free.split(",") if f.strip()]
    try:
        result = run_fit(params, t, exc_sig, mtu_sig, measured=traces, free=free_names, rtol=rtol)
    except ImportError as exc:
        raise fail(str(exc)) from None
    except ValueError as exc:
        raise fail(str(exc)) from None
    if not result.success:
        raise fail(f"fit of {name!r}: {result.status}: {result.message}")
    with PendingFiles() as files:
        if png is not None:
            files.figure(lambda p, fmt: plot_fit(t, traces, result, p, format=fmt, title=f"{m.path.name}: {name}"), png)
        fields = {k: v for k, v in result.values.items() if k in params.FIELDS}
        write_fitted_osim(m, name, fields, out)
        files.publish()
    if not quiet:
        rows = [[k, f"{getattr(params, k):.6g}", f"{v:.6g}", f"{result.standard_errors[k]:.3g}"] for k, v in result.values.items()]
        click.echo(f"fitted {name} of {m.path.name} to {', '.join(traces)} ({t.size} rows): {result.status}, "
                   f"{result.n_simulations} simulations")
        click.echo(table(["parameter", "start", "fitted", "standard error"], rows, "lrrr"))
        click.echo(f"wrote {out}" + (f" and {png}" if png is not None else ""))
