"""``thelen mtu-lengths``: its options and what it does (``thelen.cli`` registers it).

``thelen mtu-lengths MODEL MOTION -o LENGTHS.sto [--speed-output SPEEDS.sto]``
is :func:`thelen.io.mtu_lengths` then :meth:`MtuLengths.write`: OpenSim
4.6's own muscle-tendon lengths and lengthening speeds along a motion, with
``--speeds`` (the coordinates' speeds from a file, as CMC's
``*_Kinematics_u.sto``) and ``--in-degrees yes|no`` (overriding the files'
``inDegrees`` header, which CMC's ``*_Kinematics_q.sto`` of some OpenSim
versions get wrong).
"""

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
Units: a header saying inDegrees=no (or none) is read as radians, unless a
rotational coordinate holds a value that cannot be radians (beyond 2 pi,
or more than 1 rad outside its range in MODEL): then an error naming the
column (CMC's *_Kinematics_q.sto of some OpenSim versions say inDegrees=no
and hold degrees). --in-degrees yes|no overrides the headers of MOTION and
of --speeds, unchecked.

\b
Speeds: --speeds FILE.sto takes the coordinates' speeds from FILE at
MOTION's rows (CMC's *_Kinematics_u.sto: a column per coordinate; or a
states file), as CMC computed them. Else --speed-method: 'motion' from
MOTION's speed columns ('.../speed', 'COORD_u'); 'spline' the derivative of
a natural cubic spline through each coordinate; 'central' second-order
finite differences. 'auto' (default): 'motion' when MOTION has every
speed, else 'spline'. No smoothing: filter noisy kinematics first.

\b
Output: OUT.sto with a column per muscle (m), as MuscleAnalysis's
*_Length.sto; --speed-output SPEEDS.sto the lengthening speeds (m/s). Both
go straight into 'thelen simulate --mtu-length OUT.sto --mtu-speed SPEEDS.sto'.

\b
Examples:
  thelen mtu-lengths leg.osim leg_ik.mot -o lengths.sto --speed-output speeds.sto
  thelen mtu-lengths leg.osim leg_CMC_states.sto --muscle soleus_r,tib_ant_r -o lengths.sto
  thelen mtu-lengths leg.osim leg_CMC_Kinematics_q.sto --speeds leg_CMC_Kinematics_u.sto -o lengths.sto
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
@click.option("--speeds", "speeds", metavar="KINEMATICS_U.sto",
              help="The coordinates' speeds at MOTION's rows (CMC's *_Kinematics_u.sto, or a states file), instead of --speed-method.")
@click.option("--in-degrees", "in_degrees", type=click.Choice(["yes", "no"]), default=None,
              help="Rotational values of MOTION (and --speeds) in degrees (yes) or radians (no), whatever their headers say.")
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
def mtu_lengths_command(model: str, motion: str, muscles: Sequence[str], output: str, speed_output: str | None,
                        speed_method: str, speeds: str | None, in_degrees: str | None, quiet: bool) -> None:
    import numpy as np  # here, not at the top: ``thelen --help`` loads no numpy (docs/speed.md)

    from . import _text as text
    from ._click import fail as _fail
    from .cli import _names, _refuse
    from .io.mtu import mtu_lengths

    mpath = check_input(model, "the model")
    mot = check_input(motion, "the motion")
    spath = check_input(speeds, "the speeds") if speeds is not None else None
    out = check_output(output, (".sto", ".mot"), "lengths table")
    assert out is not None  # -o is required
    spd = check_output(speed_output, (".sto", ".mot"), "speeds table")
    _refuse({"-o": output, "--speed-output": speed_output}, {"MODEL": model, "MOTION": motion, "--speeds": speeds})
    if spath is not None and speed_method != "auto":
        raise _fail(f"--speeds gives the coordinates' speeds: leave out --speed-method {speed_method}")
    names = _names(muscles)
    dup = next((x for x in names if names.count(x) > 1), None)
    if dup is not None:
        raise _fail(f"--muscle {dup!r} is given twice")
    try:
        r = mtu_lengths(mpath, mot, names or None, speed_method=speed_method,
                        in_degrees=None if in_degrees is None else in_degrees == "yes", speeds=spath)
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
