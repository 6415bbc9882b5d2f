"""The ``thelen`` command line (also ``python -m thelen``): a thin layer over the library.

Commands: ``demo``, ``info``, ``curves``, ``equilibrium``, ``simulate``,
``compare``, ``mtu-lengths``, ``sweep``; ``thelen COMMAND --help`` explains each. ``simulate`` is
:func:`thelen.io.load_trial` then :meth:`Trial.simulate` then
:func:`thelen.io.results.write_result`. Every problem with the input ends
the run with one line ``thelen: error: ...`` on stderr and exit status 1 (2
for a misused option), and nothing is written: outputs are written only once
everything has been computed, each atomically. ``THELEN_TRACEBACK=1`` shows
the Python traceback instead; anything unforeseen is reported the same way,
as ``thelen: error: internal error: ...``. Before any work, an output that
is an input is refused (``thelen._outputs``), and so are non-finite times
and tolerances and a result beyond the memory limit.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

import click

from . import __version__
from . import _text as text
from ._outputs import PendingFiles, check_input, check_output, refuse_overwriting_inputs
from ._progress import Progress
from ._click import Finite, Group, Threads, as_number as _as_number, fail as _fail, formulation_option as _formulation_option

if TYPE_CHECKING:
    from .demo import DEMO_PARAMS, demo_inputs

__all__ = ["main", "DEMO_PARAMS", "demo_inputs"]


def __getattr__(name: str):
    """DEMO_PARAMS and demo_inputs, from thelen.demo, loaded when asked for (thelen.demo needs numpy, and
    ``thelen --help`` should not)."""
    if name in ("DEMO_PARAMS", "demo_inputs"):
        from . import demo

        return getattr(demo, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

#: The options of ``thelen simulate``, as its messages name them.
CLI_ARGS = {"model": "MODEL", "muscles": "--muscle", "excitation": "--excitation", "mtu_length": "--mtu-length",
            "mtu_speed": "--mtu-speed", "initial_state": "--initial-state", "start": "--start", "t0": "--t0", "t1": "--t1",
            "dt": "--dt", "t": "--dt", "outputs": "--outputs", "formulation": "--formulation"}
#: What ``thelen simulate -o`` writes per muscle without --outputs (``--outputs all``: every quantity): the
#: states and the forces a user compares with OpenSim's (activation and fiber length as in *_states.sto,
#: tendon force as in *_Actuation_force.sto, fiber velocity and pennation angle as MuscleAnalysis reports them)
#: and the inputs that drove them (excitation, muscle-tendon length and lengthening speed), so that the file
#: can be checked and replotted on its own: 8 of the 22 (opensim2) or 44 (opensim4) quantities.
DEFAULT_OUTPUTS = ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle", "excitation",
                   "mtu_length", "mtu_speed")
#: Above this size (bytes) an output table gets a warning before it is written.
LARGE_OUTPUT = 100e6


FINITE = Finite()
def _value_or_path(spec: str | None) -> Any:
    """A VALUE argument as a float, a file name as it is."""
    if spec is None:
        return None
    value = _as_number(spec)
    return spec if value is None else value


def _read_model(path: str, formulation: str | None = None):
    from pathlib import Path

    from .io import read_osim

    p = Path(path)
    if not p.exists() or p.is_dir():
        raise _fail(f"{p}: {'no such file' if not p.exists() else 'is a directory, expected a file'} (the model)")
    model = read_osim(p, formulation=formulation)
    if not model.muscles:
        others = ", ".join(f"{n} ({t})" for n, t in model.skipped[:8]) or "no forces"
        raise _fail(f"{model.path}: the model has no Thelen2003Muscle (it has {others})")
    return model


def _names(muscles: Sequence[str]) -> list[str]:
    return [m.strip() for item in muscles for m in item.split(",") if m.strip()]


def _select(model, muscles: Sequence[str]) -> list[str]:
    names = _names(muscles)
    if not names:
        return model.names
    for n in names:
        model[n]  # UnknownMuscleError naming the model and the available muscles
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise _fail(f"--muscle {dup!r} is given twice")
    return names


def _plot_module():
    try:
        from . import plot
        import matplotlib  # noqa: F401
    except ImportError:
        raise _fail("--plot / curves need matplotlib: pip install 'thelen[plot]'") from None
    return plot


def _mb(nbytes: float) -> str:
    return f"{nbytes / 1e3:.0f} kB" if nbytes < 1e6 else f"{nbytes / 1e6:.1f} MB" if nbytes < 1e9 else f"{nbytes / 1e9:.2f} GB"


# -- the group -------------------------------------------------------------------------------------
MAIN_HELP = """\
thelen: the Thelen 2003 muscle model as OpenSim computes it, exact and fast.

Four formulations: opensim2 (OpenSim 2.x Thelen2003Muscle, 4.x
Thelen2003Muscle_Deprecated), opensim3 (OpenSim 3.1-3.3 Thelen2003Muscle),
opensim3.0 (OpenSim 3.0's) and opensim4 (OpenSim 4.x Thelen2003Muscle).
Each muscle of a model file gets the one its element and the file's version
say (thelen info shows which and why); --formulation overrides.
Simulates muscle-tendon units driven by excitations and muscle-tendon
lengths, reading and writing OpenSim files (.osim models, .sto tables,
controls .xml).

\b
Start here:
  thelen demo                      simulate a bundled soleus for 1 s, print a summary
  thelen demo -o demo.sto --plot demo.png
  thelen info MODEL.osim           the model's muscles and their parameters
  thelen curves -o curves.png      the model's normalized curves (force-length...)
  thelen curves --compare -o both.png   the two formulations' curves overlaid
  thelen equilibrium MODEL.osim --activation 0.5 --mtu-length 0.3
  thelen simulate MODEL.osim --excitation controls.xml \\
      --mtu-length MuscleAnalysis_Length.sto -o out.sto --plot out.png
  thelen mtu-lengths MODEL.osim ik.mot -o lengths.sto --speed-output speeds.sto
  thelen compare out.sto opensim_states.sto --plot compare.png
  thelen sweep MODEL.osim --muscle NAME --vary optimal_fiber_length=±10% \\
      --samples 1000 --excitation 0.5 --mtu-length 0.3 --t1 1 -o sweep.zarr
  thelen sweep --summary sweep.zarr --plot summary.png

Run 'thelen COMMAND --help' for the details and more examples of a command.
Units are SI throughout: s, m, N, rad.
"""



@click.group(cls=Group, help=MAIN_HELP, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="thelen", message="%(prog)s %(version)s")
def main() -> None:
    pass


def _simulate_quietly(work: Callable[[], Any], label: str, quiet: bool) -> tuple[Any, float]:
    """work() under a progress line (a terminal only, after 1 s); (its value, wall seconds)."""
    with Progress(label, 1.0, enabled=not quiet) as bar:
        value = work()
    return value, bar.elapsed


# -- demo ----------------------------------------------------------------------------------------
@main.command(short_help="Simulate the bundled soleus for 1 s and print a summary.")
@click.option("-o", "--output", "output", metavar="OUT.sto", help="Also write the trajectories (.sto, .csv or .parquet).")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw excitation, activation, fiber length and tendon force.")
@click.option("--rtol", type=FINITE, default=1e-8, show_default=True, help="Relative tolerance of the integrator.")
def demo(output: str | None, plot_path: str | None, rtol: float) -> None:
    """Simulate a bundled default muscle for 1 s and print a short summary.

    \b
    The muscle is gait2392's soleus_r: max_isometric_force 3549 N,
    optimal_fiber_length 0.05 m, tendon_slack_length 0.25 m,
    pennation_angle_at_optimal 0.4363 rad (25 deg), the opensim2 constants otherwise.
    Excitation: 0.05, with pulses to 1.0 on (0.1, 0.3] s and to 0.5 on (0.5, 0.7] s
    (OpenSim step controls). Muscle-tendon length: 0.30 m - 10 mm cos(2 pi 2 t)
    (a natural cubic spline through 10 ms samples). The fiber starts isometric.

    \b
    Examples:
      thelen demo
      thelen demo -o demo.sto --plot demo.png
    """
    import numpy as np

    from .demo import DEMO_NAME, demo_inputs
    from .io.results import FORMATS, write_result
    from .simulation import simulate

    out = check_output(output, tuple(FORMATS), "output table")
    png = check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse({"-o": output, "--plot": plot_path}, {})
    params, t, excitation, mtu = demo_inputs()
    result, wall = _simulate_quietly(lambda: simulate(params, t, excitation, mtu, rtol=rtol, names=[DEMO_NAME]),
                                     "simulating", quiet=False)
    tf, lm, act = result.tendon_force, result.fiber_length, result.activation
    k = int(np.argmax(tf))
    st = result.stats
    click.echo(f"thelen demo: {DEMO_NAME} (gait2392), 1 s, rtol {rtol:g}\n"
               f"  peak tendon force   {tf[k]:8.1f} N at t = {t[k]:.3f} s  (max isometric force {params.max_isometric_force:g} N)\n"
               f"  fiber length        {lm.min() * 1e3:8.2f} .. {lm.max() * 1e3:.2f} mm  (optimal {params.optimal_fiber_length * 1e3:g} mm)\n"
               f"  activation          {act.min():8.3f} .. {act.max():.3f}\n"
               f"  steps               {int(st['n_accepted'])} accepted, {int(st['n_rejected'])} rejected, "
               f"{int(st['n_fev'])} evaluations, {int(st['n_events'])} events\n"
               f"  wall time           {wall * 1e3:.1f} ms")
    with PendingFiles() as files:
        if png is not None:
            plot = _plot_module()
            files.figure(lambda p, fmt: plot.plot_simulation(result, [DEMO_NAME], p, format=fmt,
                                                             title="thelen demo: soleus_r, 1 s"), png)
        if out is not None:
            write_result(out, result, [DEMO_NAME], description="thelen demo: the bundled soleus_r",
                         metadata={"thelen": __version__})
        files.publish()
    for p in (out, png):
        if p is not None:
            click.echo(f"  wrote {p}")


# -- info ------------------------------------------------------------------------------------------
@main.command(short_help="List a model's Thelen muscles, their formulation and parameters.")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate).")
@_formulation_option
def info(model: str, muscles: Sequence[str], formulation: str | None) -> None:
    """Show the Thelen 2003 muscles of MODEL.osim, their formulation and parameters.

    \b
    Prints the OpenSim version that wrote the file; which formulation each
    muscle is read as and why (opensim2: OpenSim 2.x Thelen2003Muscle =
    4.x Thelen2003Muscle_Deprecated; opensim3: OpenSim 3.1-3.3
    Thelen2003Muscle, for a 3.x file; opensim3.0: OpenSim 3.0's; opensim4:
    OpenSim 4.x Thelen2003Muscle; --formulation overrides); a table of the muscles (F0
    max isometric force, l0 optimal fiber length, lTs tendon slack length,
    alpha0 pennation at optimal length, and any other parameter that differs
    between muscles of a formulation); the parameters shared by the muscles
    of each formulation; the forces that are not Thelen muscles (skipped);
    the properties the formulation does not have (unused); and the values
    that were not in the file (assumed), each with where it comes from.

    \b
    Examples:
      thelen info gait2392.osim
      thelen info arm26.osim --muscle TRIlong,BIClong
      thelen info arm26.osim --formulation opensim2
    """
    m = _read_model(model, formulation)
    click.echo("\n".join(text.model_summary(m, _select(m, muscles))))


# -- curves ------------------------------------------------------------------------------------------
@main.command(short_help="Plot the four normalized curves (force-length, force-velocity, tendon).")
@click.argument("model", metavar="[MODEL.osim]", required=False)
@click.option("--muscle", metavar="NAME", help="The muscle of MODEL whose constants to use.")
@click.option("--activation", "activations", multiple=True, type=FINITE, metavar="A",
              help="Activations drawn in the active force-length and force-velocity panels (repeat; default 1, 0.5, 0.25).")
@_formulation_option
@click.option("--compare", is_flag=True,
              help="Overlay both formulations: the muscle read as opensim2 and as opensim4 (without MODEL: the "
                   "defaults of each), to see how the two models differ.")
@click.option("-o", "--output", "output", required=True, metavar="OUT.png", help="The figure to write (.png, .pdf or .svg).")
def curves(model: str | None, muscle: str | None, activations: Sequence[float], formulation: str | None, compare: bool,
           output: str) -> None:
    """Plot the normalized curves of a muscle to OUT.png, for either formulation or both.

    \b
    A 2x2 figure: (a) active force-length, (b) passive force-length,
    (c) force-velocity, (d) tendon force-strain, all normalized (forces by the
    max isometric force, lengths by the optimal fiber length, velocities by
    the maximum contraction velocity at full activation). Without MODEL, the
    defaults of --formulation (opensim2, OpenSim 2.x's, unless given); with
    MODEL, the constants of --muscle (optional when all the model's muscles
    share the formulation and the curve constants), read as the file says
    or as --formulation. --compare overlays opensim2 (solid) and opensim4
    (dashed): the same muscle read both ways, or both formulations'
    defaults.

    \b
    Examples:
      thelen curves -o curves.png
      thelen curves --compare -o both.png
      thelen curves gait2392.osim --muscle soleus_r -o soleus_curves.png
      thelen curves gait2392.osim --muscle soleus_r --compare -o soleus_both.png
      thelen curves --formulation opensim4 --activation 1 --activation 0.3 -o curves.pdf
    """
    png = check_output(output, (".png", ".pdf", ".svg"), "figure")
    assert png is not None  # -o is required
    _refuse({"-o": output}, {"MODEL": model})
    plot = _plot_module()
    sets, title = plot.curve_params(_read_model(model, formulation) if model is not None else None, muscle,
                                    formulation=formulation, compare=compare, argument_names=CURVES_ARGS)
    acts = tuple(activations) or (1.0, 0.5, 0.25)
    bad = [a for a in acts if not 0 < a <= 1]
    if bad:
        raise _fail(f"--activation must be in (0, 1], got {bad[0]:g}")
    with PendingFiles() as files:
        files.figure(lambda p, fmt: plot.plot_curves(sets if compare else sets[0], p, activations=acts, title=title,
                                                     format=fmt), png)
        files.publish()
    click.echo(f"wrote {png} ({' and '.join(p.formulation for p in sets)})")


#: The arguments of plot.curve_params, as ``thelen curves``'s messages name them.
CURVES_ARGS = {"model": "MODEL.osim", "muscle": "--muscle", "formulation": "--formulation", "compare": "--compare"}


# -- equilibrium -----------------------------------------------------------------------------------------
@main.command(short_help="Isometric (equilibrium) fiber length per muscle.")
@click.argument("model", metavar="MODEL.osim")
@click.option("--activation", required=True, type=FINITE, metavar="A", help="Activation, in [0, 1].")
@click.option("--mtu-length", "mtu_length", required=True, metavar="FILE.sto|VALUE",
              help="Muscle-tendon length: a value in m, or a table with a column per muscle (MuscleAnalysis Length).")
@click.option("--method", type=click.Choice(["exact", "opensim"]), default="exact", show_default=True,
              help="exact: the fiber length at which the fiber is isometric (either formulation). opensim (opensim4 "
                   "muscles only): OpenSim 4.6's computeInitialFiberEquilibrium, which shares --mtu-speed between "
                   "fiber and tendon by their stiffness.")
@click.option("--mtu-speed", "mtu_speed", metavar="FILE.sto|VALUE",
              help="With --method opensim: the muscle-tendon lengthening speed, m/s: a value, or a table with a column "
                   "per muscle (MuscleAnalysis LengtheningSpeed) with the rows of the --mtu-length table. Default 0.")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate; default all).")
@_formulation_option
@click.option("-o", "--output", "output", metavar="OUT.sto", help="With a table: also write the fiber lengths as a .sto table.")
def equilibrium(model: str, activation: float, mtu_length: str, method: str, mtu_speed: str | None, muscles: Sequence[str],
                formulation: str | None, output: str | None) -> None:
    """Print the fiber length at which each muscle is in equilibrium.

    With --mtu-length VALUE, one fiber length per muscle (m). With a table
    (a column per muscle, e.g. OpenSim MuscleAnalysis's *_Length.sto), a
    table with one column per muscle at each of the table's times. Each
    muscle uses its formulation (the last column says which; --formulation
    reads all as one). --method exact (the default) is the isometric fiber
    length; --method opensim reproduces OpenSim 4.6's initialisation of an
    opensim4 muscle (Newton's method with velocity sharing from --mtu-speed;
    where OpenSim ends at the minimum fiber length with a warning, a note
    says so; where OpenSim throws, this is an error).

    \b
    Examples:
      thelen equilibrium arm26.osim --activation 0.5 --mtu-length 0.3 --muscle TRIlong
      thelen equilibrium leg.osim --activation 0.02 --mtu-length lengths.sto -o fiber_lengths.sto
      thelen equilibrium leg.osim --activation 0.1 --mtu-length lengths.sto --method opensim \\
          --mtu-speed speeds.sto -o fiber_lengths.sto
    """
    from .io.equilibrium import equilibrium_table

    _refuse({"-o": output}, {"MODEL": model, "--mtu-length": mtu_length, "--mtu-speed": mtu_speed})
    out = check_output(output, (".sto", ".mot"), "output table")
    if _as_number(mtu_length) is not None and out is not None:
        raise _fail("-o needs a --mtu-length table (with a value the result is one number per muscle)")
    r = equilibrium_table(_read_model(model, formulation), activation, _value_or_path(mtu_length), method=method,
                          mtu_speed=_value_or_path(mtu_speed), muscles=_names(muscles) or None,
                          argument_names=EQUILIBRIUM_ARGS)
    for note in r.notes:
        click.echo(f"thelen: note: {note}", err=True)
    click.echo(r.table())
    if out is not None:
        r.write(out)
        click.echo(f"wrote {out}")


#: The arguments of equilibrium_table, as ``thelen equilibrium``'s messages name them.
EQUILIBRIUM_ARGS = {**CLI_ARGS, "activation": "--activation", "method": "--method", "formulation": "--formulation"}


def _refuse(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    refuse_overwriting_inputs(outputs, {k: _value_or_path(v) for k, v in inputs.items()})


# -- simulate ---------------------------------------------------------------------------------------------
SIMULATE_HELP = """\
Simulate the muscles of MODEL.osim and write their trajectories to OUT.sto
(or OUT.csv, OUT.parquet). The same as, in Python,
thelen.io.load_trial(MODEL, excitation=..., mtu_length=..., ...).simulate().

\b
Inputs, per muscle, matched to the muscles by name (any of OpenSim's labels;
all muscles run as one parallel batch):
  --excitation   a controls file: OpenSim ControlSet .xml (CMC's *_controls.xml;
                 use_steps=true is a step function, node i+1's value on
                 (t_i, t_i+1]; otherwise linear) or a .sto table with a column
                 per muscle ('NAME' or 'NAME.excitation'), interpolated linearly;
                 or one VALUE in [0, 1] for all muscles.
  --mtu-length   a .sto table with a column per muscle (as OpenSim's MuscleAnalysis
                 writes *_Length.sto), interpolated by a natural cubic spline
                 (its derivative is the lengthening speed); or one VALUE in m.
  --mtu-speed    optional, with a --mtu-length table: the lengthening speeds
                 (MuscleAnalysis *_LengtheningSpeed.sto) at the same rows; the
                 length is then the piecewise cubic Hermite interpolation of the
                 lengths and speeds (each row's value and slope) instead of the
                 spline, which rings where the length jumps or kinks between two
                 rows (a wrapping surface engaging).
  --initial-state  a states .sto ('NAME.activation' and 'NAME.fiber_length', or
                 4.x '/forceset/NAME/activation', '/forceset/NAME/fiber_length'):
                 the row at t0, or, when t0 falls between two rows, their linear
                 interpolation (a note says so).

\b
The state at t0 (--start; docs/trials.md):
  opensim      OpenSim's own initialisation at t0, the default without
               --initial-state: activation = the excitation at t0 (opensim3
               and opensim3.0: clamped to [minimum_activation, 1], as OpenSim
               3.x writes it back), fiber length = OpenSim's
               computeInitialFiberEquilibrium of the muscle's formulation at
               the muscle-tendon length and speed at t0 (opensim2: the
               isometric fiber length, as OpenSim 2.x's computeIsometricForce).
  equilibrium  activation = the excitation at t0, fiber length = thelen's
               exact isometric equilibrium (the fiber velocity zero).
  states       the --initial-state file, the default with one (and needs one).
--initial-state with --start opensim or equilibrium is refused (one start).

\b
Formulation: each muscle's, from the model file (opensim2 for 2.x files and
Thelen2003Muscle_Deprecated; a Thelen2003Muscle: opensim3 in a 3.x file,
Version 20303-30512, opensim4 from 30513 on), or --formulation for all; the
summary and the output's metadata say which and why. A note on stderr (and
in the summary) says when the controls or states file was written by
another OpenSim than the formulation's, naming the --formulation that would
follow it. Muscles of several formulations run as one batch each, each with
its own quantities in the output.

\b
Times: t0 and t1 default to the span that all the input files cover (with
only VALUEs: 0 and 1 s); the files must cover [t0, t1]. Output times: those
of the --mtu-length table inside [t0, t1], plus t0 and t1 (with a VALUE: every
1 ms); --dt gives a uniform grid t0, t0+dt, ... instead (t1 is always
included). Times that differ by less than 1e-8 s count as the same time.

\b
Output, by the suffix of -o: a Storage .sto (with the inputs, the formulation
and rtol in its header), a .csv (a header line, then rows) or a .parquet
(needs pyarrow: pip install 'thelen[pandas]'), with, per muscle, by default
'/forceset/NAME/activation', '/forceset/NAME/fiber_length',
'/forceset/NAME/tendon_force', '/forceset/NAME/fiber_velocity',
'/forceset/NAME/pennation_angle' and the inputs '/forceset/NAME/excitation',
'/forceset/NAME/mtu_length', '/forceset/NAME/mtu_speed' (SI units; 8 of the
model's 22 quantities, 44 for opensim4); --outputs all writes every quantity
(norm_fiber_length, tendon_strain, fiber_force, powers, ...), --outputs a,b,c
only those (the header's 'outputs' line says which). The size is estimated and
printed before writing (a warning above 100 MB). Written only after a
successful run (atomically); --plot draws excitation, activation, fiber
length and tendon force (one panel per quantity up to 6 muscles, else a grid
of small panels, one cell per muscle), with --reference's traces overlaid.
On a terminal a progress bar shows the muscles
simulated (in batches, when there are many) and the rows written, with the
time left; -q silences it and the summary.

\b
Examples:
  thelen simulate leg.osim --excitation leg_controls.xml \\
      --mtu-length leg_MuscleAnalysis_Length.sto --initial-state leg_states.sto \\
      -o out.sto --plot out.png
  thelen simulate arm26.osim --muscle TRIlong --excitation 0.5 --mtu-length 0.3 \\
      --t1 0.5 --dt 0.001 -o triceps.sto
  thelen simulate gait.osim --excitation gait_controls.xml --mtu-length gait_Length.sto \\
      --mtu-speed gait_LengtheningSpeed.sto --initial-state gait_states.sto \\
      --formulation opensim4 -o out.sto
  thelen simulate gait.osim --excitation gait_controls.xml --mtu-length gait_Length.sto \\
      --outputs activation,fiber_length,tendon_force -o out.csv
  thelen simulate gait.osim --excitation gait_controls.xml --mtu-length gait_Length.sto \\
      --outputs all -o everything.parquet
"""



@main.command(help=SIMULATE_HELP, short_help="Simulate a model's muscles from excitations and muscle-tendon lengths.")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate; default: all Thelen muscles).")
@click.option("--excitation", required=True, metavar="FILE.xml|FILE.sto|VALUE", help="Excitations (see above).")
@click.option("--mtu-length", "mtu_length", required=True, metavar="FILE.sto|VALUE", help="Muscle-tendon lengths, m (see above).")
@click.option("--mtu-speed", "mtu_speed", metavar="FILE.sto", help="Muscle-tendon lengthening speeds, m/s, at the rows of the --mtu-length table (see above).")
@click.option("--initial-state", "initial_state", metavar="STATES.sto", help="Initial activation and fiber length at t0 (see above).")
@click.option("--start", "start", type=click.Choice(["opensim", "equilibrium", "states"]), default=None,
              metavar="opensim|equilibrium|states",
              help="The state at t0 (see above). Default: states with --initial-state, else opensim.")
@click.option("--t0", type=FINITE, help="Start time, s.")
@click.option("--t1", type=FINITE, help="End time, s.")
@click.option("--dt", type=FINITE, help="Uniform output interval, s (default: the --mtu-length table's times).")
@click.option("--rtol", type=FINITE, default=1e-8, show_default=True, help="Relative tolerance of the integrator.")
@click.option("--threads", type=Threads(), help="Worker threads (default: all cores).")
@click.option("--outputs", "outputs", metavar="Q1,Q2,...|all",
              help="The quantities written per muscle (e.g. activation,fiber_length,tendon_force), or 'all' (every "
                   "quantity of the model; default: activation, fiber_length, tendon_force, fiber_velocity, "
                   "pennation_angle, excitation, mtu_length, mtu_speed).")
@click.option("-o", "--output", "output", required=True, metavar="OUT.sto", help="The trajectories (.sto, .csv or .parquet).")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw a figure (.png, .pdf or .svg).")
@click.option("--reference", "references", multiple=True, metavar="FILE.sto",
              help="With --plot: overlay these traces (e.g. OpenSim's *_states.sto, CMC's *_Actuation_force.sto; repeat); "
                   "'thelen compare' gives the differences.")
@click.option("-q", "--quiet", is_flag=True, help="No summary and no progress bar.")
@_formulation_option
def simulate(model, muscles, excitation, mtu_length, mtu_speed, initial_state, start, t0, t1, dt, rtol, threads, outputs,
             output, plot_path, references, quiet, formulation):
    from .io.results import FORMATS, estimate_size, require_format, result_columns, write_result
    from .io.sto import header_text
    from .io.trial import load_trial

    out = check_output(output, tuple(FORMATS), "output table")
    png = check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse({"-o": output, "--plot": plot_path}, {"MODEL": model, "--excitation": excitation, "--mtu-length": mtu_length,
                                                  "--mtu-speed": mtu_speed, "--initial-state": initial_state,
                                                  **{f"--reference {r}": r for r in references}})
    if references and png is None:
        raise _fail("--reference overlays traces on the figure: give --plot OUT.png too (or use 'thelen compare')")
    if png is not None:
        _plot_module()
    require_format(out)
    m = _read_model(model, formulation)
    refs = _reference_traces(references, _names(muscles) or m.names) if references else None
    chosen = (list(DEFAULT_OUTPUTS) if outputs is None else None if outputs.strip().lower() == "all"
              else [q.strip() for q in outputs.split(",") if q.strip()])
    wanted = None if chosen is None else list(dict.fromkeys(chosen + (["excitation", "tendon_force"] if png else [])))
    trial = load_trial(m, _value_or_path(excitation), _value_or_path(mtu_length), initial_state, start=start,
                       mtu_speed=_value_or_path(mtu_speed), muscles=_names(muscles) or None, t0=t0, t1=t1, dt=dt,
                       outputs=wanted, argument_names=CLI_ARGS)
    names, n, t = trial.names, len(trial.names), trial.t
    for note in trial.notes:  # the files' versions against the formulation, OpenSim's warnings at t0: even with -q
        click.echo(f"thelen: note: {note}", err=True)
    if "interpolated" in trial.initial_state and not quiet:
        click.echo(f"thelen: note: t0 = {trial.t0:g} s is not a row of {initial_state}; initial state "
                   f"{trial.initial_state.split(', ', 1)[1]}", err=True)
    for note in (a for a in trial.assumed if a.startswith("note: ") and not quiet):  # what deserves a look (a jump)
        click.echo(f"thelen: {note}", err=True)

    # on a terminal, many muscles run in up to 8 equal batches of whole lanes so that the bar moves (each muscle's
    # numbers do not depend on its batch; the batches cost up to ~20% of the wall time, so only when the bar is shown)
    lanes = 8 * (threads or os.cpu_count() or 1)
    label = f"simulating {n} muscle{'s' if n != 1 else ''} over [{trial.t0:g}, {trial.t1:g}] s"
    with Progress(label, 1.0, enabled=not quiet) as bar:
        batches = max(1, min(8, n // lanes)) if bar.enabled else 1
        result = trial.simulate(rtol=rtol, threads=threads, progress=bar.update,
                                batch_size=-(-n // batches) if batches > 1 else None)
    wall = bar.elapsed
    cols = result_columns(result, names, chosen)
    size = estimate_size(cols, t, FORMATS[out.suffix.lower()])
    if not quiet:
        click.echo(f"writing {out}: {t.size} rows x {len(cols) + 1} columns, about {_mb(size)}")
    if size > LARGE_OUTPUT:
        click.echo(f"thelen: warning: {out} will take about {_mb(size)}; --outputs (e.g. activation,fiber_length,"
                   "tendon_force), a larger --dt or fewer --muscle make it smaller", err=True)

    with PendingFiles() as files:
        if png is not None:
            plot = _plot_module()
            files.figure(lambda p, fmt: plot.plot_simulation(result, names, p, format=fmt, reference=refs,
                                                             title=f"{m.path.name}: {n} muscle{'s' if n != 1 else ''}"), png)
        sources = {"excitation": excitation, "mtu_length": mtu_length, "mtu_speed": mtu_speed}
        meta = {"thelen": __version__, "model": str(m.path),
                **{k: (v if _as_number(v) is not None else str(Path(v))) for k, v in sources.items() if v is not None},
                "initial_state": trial.initial_state, "formulation": trial.formulation_text(), "rtol": f"{rtol:g}",
                **({"outputs": ",".join(chosen)} if chosen else {})}
        meta = {k: header_text(v) for k, v in meta.items()}
        with Progress(f"writing {out.name}", t.size, enabled=not quiet) as wbar:
            write_result(out, result, names, description=header_text(f"thelen {__version__} simulate {m.path.name}").replace("=", "-"),
                         metadata=meta, columns=cols, progress=wbar.update)
        files.publish()

    if not quiet:
        click.echo("\n".join(text.simulation_summary(trial, result, wall)))
        click.echo(f"wrote {out}" + (f" and {png}" if png is not None else ""))


# -- compare ------------------------------------------------------------------------------------------
COMPARE_HELP = """\
Compare RESULT.sto with REFERENCE.sto: per muscle and quantity, the largest
and the RMS difference.

\b
Typical use: thelen simulate's output against OpenSim's *_states.sto of the
same trial (activation, fiber_length), or against CMC's *_Actuation_force.sto
(tendon_force). Columns are paired by muscle name and quantity whatever
OpenSim label style each file uses: '/forceset/NAME/QUANTITY' (4.x states,
thelen), 'NAME.QUANTITY' (2.x/3.x states), 'NAME|QUANTITY'. A bare 'NAME'
column takes its quantity from the file name (..._Actuation_force:
tendon_force, ..._Length: mtu_length, ..._FiberLength: fiber_length, ...) or
from --bare-quantity. Other columns (coordinates, /jointset/...) are ignored.

\b
Times: the differences are taken at the reference's times inside the span
both files cover (--at result: the result's). Where the other file has no
row at such a time (within 1e-8 s) it is interpolated linearly between its
neighbouring rows; the first line of the output says how many times that was.
NaN values (a simulation that failed part-way) are left out and counted.
--t0/--t1: only the times in that window (e.g. past a start-up transient).

\b
Output: a table (muscle, quantity, max |diff| and when, RMS diff, the
reference's max |value| for scale, SI unit); --plot draws both traces,
one small cell per muscle.

\b
Examples:
  thelen compare out.sto leg6dof9musc_CMC_states.sto
  thelen compare out.sto leg6dof9musc_CMC_states.sto --muscle soleus_r,tib_ant_r --plot cmp.png
  thelen compare out.sto leg6dof9musc_CMC_Actuation_force.sto --quantity tendon_force
  thelen compare out.sto leg6dof9musc_CMC_states.sto --t0 0.9
"""


@main.command("compare", help=COMPARE_HELP,
              short_help="Compare a result with a reference (OpenSim's states...): max and RMS difference per muscle.")
@click.argument("result", metavar="RESULT.sto")
@click.argument("reference", metavar="REFERENCE.sto")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate; default: all in both files).")
@click.option("--quantity", "quantities", multiple=True, metavar="NAME",
              help="Only these quantities (activation, fiber_length, tendon_force...; repeat or comma-separate; default: all in both files).")
@click.option("--at", "at", type=click.Choice(["reference", "result"]), default="reference", show_default=True,
              help="Whose times the differences are taken at.")
@click.option("--bare-quantity", "bare_quantity", metavar="NAME",
              help="The quantity of bare muscle columns ('NAME'), instead of the one the file name implies.")
@click.option("--t0", "t0", type=FINITE, default=None, metavar="SECONDS", help="Compare from this time on (default: the start of the common span).")
@click.option("--t1", "t1", type=FINITE, default=None, metavar="SECONDS", help="Compare up to this time (default: the end of the common span).")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw both traces per muscle (.png, .pdf or .svg).")
def compare_command(result: str, reference: str, muscles: Sequence[str], quantities: Sequence[str], at: str,
                    bare_quantity: str | None, t0: float | None, t1: float | None, plot_path: str | None) -> None:
    from .compare import compare

    res = check_input(result, "the result")
    ref = check_input(reference, "the reference")
    png = check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse({"--plot": plot_path}, {"RESULT": result, "REFERENCE": reference})
    plot = _plot_module() if png is not None else None
    c = compare(res, ref, muscles=list(muscles) or None, quantities=list(quantities) or None, at=at,
                bare_quantity=bare_quantity, t0=t0, t1=t1)
    with PendingFiles() as files:
        if plot is not None and png is not None:
            files.figure(lambda p, fmt: plot.plot_comparison(c, p, format=fmt, title=f"{res.name} vs {ref.name}"), png)
        files.publish()
    click.echo(f"{res} vs the reference {ref}: {c.note}")
    click.echo(c.table())
    for side, who in ((c.only_in_result, "only in the result"), (c.only_in_reference, "only in the reference")):
        if side and not muscles:
            click.echo(f"not compared, {who}: {', '.join(side[:12])}" + (f", ... ({len(side)} in all)" if len(side) > 12 else ""))
    if any(r.n_missing for r in c.rows):
        click.echo("note: NaN values (a failed simulation?) were left out; see the last column", err=True)
    if png is not None:
        click.echo(f"wrote {png}")


def _reference_traces(paths: Sequence[str], names: Sequence[str]) -> list:
    """simulate --reference: the reference files read and checked before any work."""
    from .compare import traces
    from .plot import _SIM_PANELS, _check_reference_muscles

    refs = [traces(check_input(p, "the reference"), "reference") for p in paths]
    _check_reference_muscles(refs, names, [q for q, _, _ in _SIM_PANELS])
    return refs


# -- sweep, fit and mtu-lengths: their commands in thelen.sweep_cli, thelen.fit_cli and thelen.mtu_cli ----------------
from .fit_cli import fit_command  # noqa: E402
from .mtu_cli import mtu_lengths_command  # noqa: E402
from .sweep_cli import sweep_command  # noqa: E402

main.add_command(mtu_lengths_command, "mtu-lengths")
main.add_command(sweep_command, "sweep")
main.add_command(fit_command, "fit")
