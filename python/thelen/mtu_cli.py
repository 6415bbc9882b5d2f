"""``thelen mtu-lengths``: muscle-tendon lengths and speeds from joint kinematics, by OpenSim 4.6's path
geometry (registered on the ``thelen`` group by :mod:`thelen.cli`)."""

from __future__ import annotations

from typing import Sequence

import click

from ._outputs import check_input, check_output

__all__ = ["mtu_lengths_command", "MTU_LENGTHS_HELP"]


MTU_LENGTHS_HELP = """\
Muscle-tendon lengths (and lengthening speeds) of MODEL's muscles along
MOTION's joint kinematics, computed by OpenSim 4.6 itself.

\b
MOTION: an inverse-kinematics .mot (a column per coordinate, by name) or a
states .sto ('/jointset/JOINT/COORD/value', 2.x 'COORD'). inDegrees=yes in
its header: rotational coordinates in degrees (converted, as OpenSim does).
Every coordinate of the model must be in it (a locked one may be left out).
At each row OpenSim sets the coordinates and speeds, and reports each
muscle's path length and lengthening speed: via points, moving points and
wrapping surfaces as OpenSim computes them (the same numbers as OpenSim's
MuscleAnalysis). Needs the opensim package: pip install 'thelen[opensim]'.

\b
Speeds (--speed-method): 'motion' from the file's speed columns
('.../speed', 'COORD_u'); 'spline' the derivative of a natural cubic spline
through each coordinate; 'central' second-order finite differences.
'auto' (default): 'motion' when the file has every speed, else 'spline'.
No smoothing: filter noisy kinematics first.

\b
Output: OUT.sto with a column per muscle (m), as MuscleAnalysis's
*_Length.sto; --speed-output SPEEDS.sto the lengthening speeds (m/s). Both
go straight into 'thelen simulate --mtu-length OUT.sto --mtu-speed SPEEDS.sto'.

\b
Examples:
  thelen mtu-lengths leg.osim leg_ik.mot -o lengths.sto --speed-output speeds.sto
  thelen mtu-lengths leg.osim leg_CMC_states.sto --muscle soleus_r,tib_ant_r -o lengths.sto
"""


@click.command("mtu-lengths", help=MTU_LENGTHS_HELP,
              short_help="Muscle-tendon lengths and speeds from joint kinematics (.mot), by OpenSim's path geometry.")
@click.argument("model", metavar="MODEL.osim")
@click.argument("motion", metavar="MOTION.mot")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate; default: all muscles of MODEL).")
@click.option("-o", "--output", "output", required=True, metavar="OUT.sto", help="The muscle-tendon lengths (m).")
@click.option("--speed-output", "speed_output", metavar="SPEEDS.sto", help="Also write the lengthening speeds (m/s).")
@click.option("--speed-method", "speed_method", type=click.Choice(["auto", "motion", "spline", "central"]), default="auto",
              show_default=True, help="How the coordinates' speeds are obtained (see above).")
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
def mtu_lengths_command(model: str, motion: str, muscles: Sequence[str], output: str, speed_output: str | None,
                        speed_method: str, quiet: bool) -> None:
    import numpy as np

    from . import _text as text
    from ._click import fail as _fail
    from .cli import _names, _refuse
    from .io.mtu import mtu_lengths

    mpath = check_input(model, "the model")
    mot = check_input(motion, "the motion")
    out = check_output(output, (".sto", ".mot"), "lengths table")
    assert out is not None  # -o is required
    spd = check_output(speed_output, (".sto", ".mot"), "speeds table")
    _refuse({"-o": output, "--speed-output": speed_output}, {"MODEL": model, "MOTION": motion})
    names = _names(muscles)
    dup = next((x for x in names if names.count(x) > 1), None)
    if dup is not None:
        raise _fail(f"--muscle {dup!r} is given twice")
    try:
        r = mtu_lengths(mpath, mot, names or None, speed_method=speed_method)
    except ImportError as exc:
        raise _fail(str(exc)) from None
    written = r.write(out, spd)
    if quiet:
        return
    click.echo(f"{len(r.names)} muscle(s) of {mpath.name} along {mot.name}: {r.t.size} rows, t = [{r.t[0]:g}, {r.t[-1]:g}] s "
               f"(OpenSim {r.opensim_version})")
    click.echo(f"speeds: {r.speed_source}")
    for note in r.notes:
        click.echo(f"note: {note}")
    rows = [[n, f"{r.mtu_length[i].min():.6f} .. {r.mtu_length[i].max():.6f}", f"{np.abs(r.mtu_speed[i]).max():.4g}"]
            for i, n in enumerate(r.names)]
    click.echo(text.table(["muscle", "mtu_length (m)", "max |mtu_speed| (m/s)"], rows, "lrr"))
    click.echo("wrote " + " and ".join(str(p) for p in written))
