"""The ``thelen`` command line (also ``python -m thelen``).

Commands: ``demo``, ``info``, ``curves``, ``equilibrium``, ``simulate``;
``thelen COMMAND --help`` explains each. Every problem with the input (a
missing or malformed file, an unknown muscle, a table without the needed
columns, times that do not cover the requested span...) ends the run with
one line ``thelen: error: ...`` on stderr and exit status 1 (2 for a misused
option), and nothing is written: output files are written only once
everything has been computed, each atomically. Set ``THELEN_TRACEBACK=1``
to see the Python traceback instead. Anything unforeseen is reported the
same way, as ``thelen: error: internal error: ...``.

Before any work: an output path that is the same file as an input (compared
after resolving symbolic links, and by device and inode for hard links) is
refused, non-finite times and tolerances are refused, and the memory of the
result (output times x muscles x quantities) is estimated and refused beyond
the limit of ``thelen._broadcast.MAX_RESULT_BYTES``.
"""

from __future__ import annotations

import os
import secrets
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import click
import numpy as np

from . import __version__
from .errors import FileFormatError, ThelenError, UnknownMuscleError
from .params import MuscleParams
from .signal import Signal

__all__ = ["main", "DEMO_PARAMS", "demo_inputs"]

# -- the bundled demo ------------------------------------------------------------------
#: The demo muscle: gait2392's soleus_r (opensim2 constants otherwise).
DEMO_NAME = "soleus_r"
DEMO_PARAMS: dict[str, float] = {
    "max_isometric_force": 3549.0,
    "optimal_fiber_length": 0.05,
    "tendon_slack_length": 0.25,
    "pennation_angle_at_optimal": 0.43633231,
}
#: Demo excitation, OpenSim ControlLinear nodes with use_steps=true (node i+1
#: holds on (t_i, t_i+1]): 0.05 baseline, full on (0.1, 0.3] s, half on (0.5, 0.7] s.
DEMO_EXCITATION_NODES = ((0.0, 0.1, 0.3, 0.5, 0.7, 1.0), (0.05, 0.05, 1.0, 0.05, 0.5, 0.05))
#: Demo muscle-tendon length: 0.30 m - 10 mm cos(2 pi 2 t) (at rest at t = 0, so that the isometric
#: start is steady), sampled every 10 ms, natural cubic spline.
DEMO_MTU = {"mean": 0.30, "amplitude": 0.010, "frequency": 2.0, "samples": 101}


def demo_inputs() -> tuple[MuscleParams, np.ndarray, Signal, Signal]:
    """(params, output times, excitation, muscle-tendon length) of ``thelen demo``: 1 s, 1 ms output."""
    params = MuscleParams(**DEMO_PARAMS)
    excitation = Signal.steps(*DEMO_EXCITATION_NODES)
    tk = np.linspace(0.0, 1.0, DEMO_MTU["samples"])
    mtu = Signal.cubic(tk, DEMO_MTU["mean"] - DEMO_MTU["amplitude"] * np.cos(2 * np.pi * DEMO_MTU["frequency"] * tk))
    return params, np.linspace(0.0, 1.0, 1001), excitation, mtu


# -- errors ----------------------------------------------------------------------------------
class CliError(click.ClickException):
    """A problem with the input: shown as one line, exit status 1."""

    def show(self, file: Any = None) -> None:
        click.echo(f"thelen: error: {_one_line(self.message)}", err=True)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _fail(message: str) -> CliError:
    return CliError(message)


class _Group(click.Group):
    """A click group whose errors are single lines (no usage dump, no traceback); commands in a newcomer's order."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.commands)

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, **extra: Any) -> Any:
        extra.pop("standalone_mode", None)
        try:
            rv = super().main(args=args, prog_name="thelen", standalone_mode=False, **extra)
        except click.exceptions.Abort:
            click.echo("thelen: aborted", err=True)
            sys.exit(1)
        except click.exceptions.UsageError as exc:
            cmd = exc.ctx.command_path if exc.ctx is not None else "thelen"
            click.echo(f"thelen: error: {_one_line(exc.format_message())} (see '{cmd} --help')", err=True)
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except (ThelenError, ValueError, OSError, MemoryError) as exc:
            if os.environ.get("THELEN_TRACEBACK"):
                raise
            click.echo(f"thelen: error: {_one_line(_describe(exc))}", err=True)
            sys.exit(1)
        except Exception as exc:  # a bug, or a case not foreseen: still one line, exit 1
            if os.environ.get("THELEN_TRACEBACK"):
                raise
            click.echo(f"thelen: error: internal error: {type(exc).__name__}: {_one_line(_describe(exc))[:300]} "
                       "(THELEN_TRACEBACK=1 shows the traceback)", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc) or type(exc).__name__


# -- helpers --------------------------------------------------------------------------------------
def _as_number(text: str) -> float | None:
    """The value of a VALUE argument (ASCII decimal, as in files), else None (then it is a file name)."""
    from .io._numbers import decimal

    return decimal(text)


class _Finite(click.ParamType):
    """A float option: ASCII decimal (else a usage error, as click's float), finite (else exit 1)."""

    name = "float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        if isinstance(value, float):
            number = value
        else:
            number = _as_number(str(value))
            if number is None:
                self.fail(f"{str(value)!r} is not a number", param, ctx)
        if not np.isfinite(number):
            raise _fail(f"{_opt(param)} must be a finite number, got {value}")
        return float(number)


class _Threads(click.ParamType):
    """--threads: a positive integer (else exit 1)."""

    name = "integer"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        text = str(value).strip()
        digits = text[1:] if text[:1] in "+-" else text
        if not (digits.isascii() and digits.isdigit()):
            self.fail(f"{text!r} is not an integer", param, ctx)
        if len(digits) > 18 or not 1 <= int(text) < 2**63:
            raise _fail(f"{_opt(param)} must be a positive integer (a number of threads), got {text}")
        return int(text)


def _opt(param: click.Parameter | None) -> str:
    return param.opts[0] if param is not None and param.opts else "the option"


FINITE = _Finite()


def _check_input(path: str, what: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise _fail(f"{p}: no such file ({what})")
    if p.is_dir():
        raise _fail(f"{p}: is a directory, expected a file ({what})")
    return p


def _check_output(path: str | None, suffixes: tuple[str, ...], what: str) -> Path | None:
    """Check an output path before any work: its folder exists, its suffix is known."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise _fail(f"{p}: the {what} must end in {' or '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise _fail(f"{p}: cannot write the {what}: folder {parent} does not exist")
    if p.is_dir():
        raise _fail(f"{p}: is a directory")
    return p


def _same_file(a: Path, b: Path) -> str | None:
    """How a and b are the same file ('the same file', through a link or '..', a hard link), else None."""
    try:
        if a.resolve() == b.resolve():
            return "the same file" if a.absolute() == b.absolute() else "the same file (through a symbolic link or '..')"
    except (OSError, RuntimeError):
        pass
    try:
        if a.exists() and b.exists() and os.path.samefile(a, b):
            return "the same file (a hard link)"
    except OSError:
        pass
    return None


def _refuse_overwriting_inputs(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """Before any work: an output path that is an input (or another output) ends the run."""
    outs = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    ins = [(k, Path(v)) for k, v in inputs.items() if v is not None and _as_number(v) is None]
    for i, (ko, po) in enumerate(outs):
        for ki, pi in ins + outs[i + 1 :]:
            how = _same_file(po, pi)
            if how is not None:
                kind = "input" if (ki, pi) in ins else "output"
                raise _fail(f"{ko} {po} is {how} as the {kind} {ki} {pi}: refusing to overwrite it; choose another output file")


def _read_model(path: str, formulation: str | None = None):
    from .io import read_osim

    model = read_osim(_check_input(path, "the model"), formulation=formulation)
    if not model.muscles:
        others = ", ".join(f"{n} ({t})" for n, t in model.skipped[:8]) or "no forces"
        raise _fail(f"{model.path}: the model has no Thelen2003Muscle (it has {others})")
    return model


FORMULATION_HELP = (
    "Read every muscle of MODEL as this formulation: opensim2 (OpenSim 2.x Thelen2003Muscle, "
    "4.x Thelen2003Muscle_Deprecated) or opensim4 (OpenSim 3.x/4.x Thelen2003Muscle). Default: by element "
    "and file version (2.x files and _Deprecated elements: opensim2; 3.x/4.x Thelen2003Muscle: opensim4)."
)


def _formulation_option(fn: Callable) -> Callable:
    return click.option("--formulation", type=click.Choice(["opensim2", "opensim4"]), default=None,
                        metavar="opensim2|opensim4", help=FORMULATION_HELP)(fn)


def _formulation_lines(model, names: Sequence[str]) -> str:
    """'  opensim4: why  (all 9 muscles)' lines: the formulation of each muscle and why."""
    return _grouped({n: {model.formulation[n][0]: model.formulation[n][1]} for n in names}, lambda k, v: f"{k}: {v}")


def _groups_by_formulation(model, names: Sequence[str]) -> list[tuple[str, np.ndarray]]:
    """[(formulation, indices into names)], in order of first appearance."""
    order: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        order.setdefault(model[n].formulation, []).append(i)
    return [(f, np.array(idx)) for f, idx in order.items()]


def _select(model, muscles: Sequence[str]) -> list[str]:
    names: list[str] = []
    for item in muscles:
        names += [m.strip() for m in item.split(",") if m.strip()]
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


def _save_figure(draw: Callable[[Path, str], Any], target: Path) -> Path:
    """Draw into a temporary file next to target (the caller moves it): nothing partial is ever visible."""
    tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        draw(tmp, target.suffix.lstrip(".").lower())
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):  # a full disk: name the figure, not the temporary file
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) if exc.errno else OSError(f"{target}: {exc}") from exc
        raise
    return tmp


class _Outputs:
    """Files to publish together at the end of a successful run (figures drawn to temporary files first)."""

    def __init__(self) -> None:
        self.pending: list[tuple[Path, Path]] = []

    def figure(self, draw: Callable[[Path, str], Any], target: Path) -> None:
        self.pending.append((_save_figure(draw, target), target))

    def discard(self) -> None:
        for tmp, _ in self.pending:
            tmp.unlink(missing_ok=True)
        self.pending.clear()

    def publish(self) -> None:
        for tmp, target in self.pending:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror or str(exc), str(target)) if exc.errno else OSError(f"{target}: {exc}") from exc
        self.pending.clear()


def _run_with_progress(work: Callable[[], Any], label: str, quiet: bool) -> tuple[Any, float]:
    """Run work() in a thread; after a moment, show a progress line on stderr until it ends."""
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = work()
        except BaseException as exc:  # re-raised in the calling thread
            box["error"] = exc

    start = time.perf_counter()
    th = threading.Thread(target=target, name="thelen-simulate", daemon=True)
    th.start()
    th.join(1.0)
    shown = False
    tty = sys.stderr.isatty()
    while th.is_alive():
        if not quiet:
            elapsed = time.perf_counter() - start
            if tty:
                click.echo(f"\r{label}... {elapsed:.0f} s", err=True, nl=False)
            elif not shown:
                click.echo(f"{label}...", err=True)
            shown = True
        th.join(0.5)
    wall = time.perf_counter() - start
    if shown and tty:
        click.echo(f"\r{label}... done in {wall:.1f} s", err=True)
    if "error" in box:
        raise box["error"]
    return box["value"], wall


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None) -> str:
    """A plain-text table; align is one of 'l'/'r' per column (default: first left, others right)."""
    align = align or "l" + "r" * (len(headers) - 1)
    widths = [max(len(str(h)), *(len(str(r[j])) for r in rows)) if rows else len(str(h)) for j, h in enumerate(headers)]

    def fmt(cells):
        return "  ".join(str(c).ljust(w) if a == "l" else str(c).rjust(w) for c, w, a in zip(cells, widths, align)).rstrip()

    return "\n".join([fmt(headers), fmt(["-" * w for w in widths]), *(fmt(r) for r in rows)])


# -- output .sto ------------------------------------------------------------------------------
#: The quantities written per muscle, in this order first; then the rest of SIM_OUTPUTS.
_FIRST = ("activation", "fiber_length", "tendon_force", "fiber_velocity", "pennation_angle")


def result_columns(result, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The columns of ``thelen simulate``'s output: ``/forceset/NAME/QUANTITY`` per muscle and quantity."""
    keys = list(result.keys())
    order = [k for k in _FIRST if k in keys] + [k for k in keys if k not in _FIRST]
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(names):
        for k in order:
            v = np.asarray(result[k])
            cols[f"/forceset/{name}/{k}"] = v if v.ndim == 1 else v[i]
    return cols


def _write_result(path: Path, result, names: Sequence[str], description: str, metadata: dict[str, str],
                  parts: Sequence[tuple[np.ndarray, Any]] | None = None) -> None:
    """Write a result; with ``parts`` ([(indices into names, result)]), each muscle's columns from its own part."""
    from .io import StoTable, write_sto

    if parts is None or len(parts) == 1:
        cols = result_columns(result, names)
    else:
        own: dict[str, dict[str, np.ndarray]] = {}
        for idx, r in parts:
            sub = [names[i] for i in idx]
            c = result_columns(r, sub)
            for nm in sub:
                own[nm] = {k: v for k, v in c.items() if k.startswith(f"/forceset/{nm}/")}
        cols = {k: v for nm in names for k, v in own[nm].items()}
    table = StoTable.from_columns(result.t, cols, name=_header_safe(path.stem).replace("=", "-") or "table")
    write_sto(path, table, metadata=metadata, description=description)


def _header_safe(text: str) -> str:
    """Text for a .sto header line (see thelen.io.sto.header_text)."""
    from .io.sto import header_text

    return header_text(text)


# -- the group -------------------------------------------------------------------------------------
MAIN_HELP = """\
thelen: the Thelen 2003 muscle model as OpenSim computes it, exact and fast.

Two formulations: opensim2 (OpenSim 2.x Thelen2003Muscle, 4.x
Thelen2003Muscle_Deprecated) and opensim4 (OpenSim 3.x/4.x Thelen2003Muscle).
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

Run 'thelen COMMAND --help' for the details and more examples of a command.
Units are SI throughout: s, m, N, rad.
"""


@click.group(cls=_Group, help=MAIN_HELP, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="thelen", message="%(prog)s %(version)s")
def main() -> None:
    pass


# -- demo ----------------------------------------------------------------------------------------
@main.command(short_help="Simulate the bundled soleus for 1 s and print a summary.")
@click.option("-o", "--output", "output", metavar="OUT.sto", help="Also write the trajectories to this .sto file.")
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
    from .simulation import simulate

    out = _check_output(output, (".sto", ".mot"), "output table")
    png = _check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse_overwriting_inputs({"-o": output, "--plot": plot_path}, {})
    params, t, excitation, mtu = demo_inputs()
    result, wall = _run_with_progress(
        lambda: simulate(params, t, excitation, mtu, rtol=rtol, names=[DEMO_NAME]), "simulating", quiet=False
    )
    tf, lm, act = result.tendon_force, result.fiber_length, result.activation
    k = int(np.argmax(tf))
    click.echo(f"thelen demo: {DEMO_NAME} (gait2392), 1 s, rtol {rtol:g}")
    click.echo(f"  peak tendon force   {tf[k]:8.1f} N at t = {t[k]:.3f} s  (max isometric force {params.max_isometric_force:g} N)")
    click.echo(f"  fiber length        {lm.min() * 1e3:8.2f} .. {lm.max() * 1e3:.2f} mm  (optimal {params.optimal_fiber_length * 1e3:g} mm)")
    click.echo(f"  activation          {act.min():8.3f} .. {act.max():.3f}")
    st = result.stats
    click.echo(f"  steps               {int(st['n_accepted'])} accepted, {int(st['n_rejected'])} rejected, "
               f"{int(st['n_fev'])} evaluations, {int(st['n_events'])} events")
    click.echo(f"  wall time           {wall * 1e3:.1f} ms")
    outputs = _Outputs()
    try:
        if png is not None:
            plot = _plot_module()
            outputs.figure(lambda p, fmt: plot.plot_simulation(result, [DEMO_NAME], p, format=fmt,
                                                               title="thelen demo: soleus_r, 1 s"), png)
        if out is not None:
            _write_result(out, result, [DEMO_NAME], "thelen demo: the bundled soleus_r", {"thelen": __version__})
        outputs.publish()
    finally:
        outputs.discard()
    for p in (out, png):
        if p is not None:
            click.echo(f"  wrote {p}")


# -- info ------------------------------------------------------------------------------------------
_SHORT = {
    "max_isometric_force": ("F0", "N"),
    "optimal_fiber_length": ("l0", "m"),
    "tendon_slack_length": ("lTs", "m"),
    "pennation_angle_at_optimal": ("alpha0", "deg"),
    "activation_time_constant": ("tau_act", "s"),
    "deactivation_time_constant": ("tau_deact", "s"),
    "vmax": ("Vmax", "l0/s"),
    "vmax0": ("Vmax0", "l0/s"),
    "fmax_tendon_strain": ("eps0T", ""),
    "fmax_muscle_strain": ("eps0M", ""),
    "kshape_active": ("gamma", ""),
    "kshape_passive": ("kPE", ""),
    "damping": ("damping", ""),
    "af": ("Af", ""),
    "flen": ("Flen", ""),
    "max_contraction_velocity": ("vmax", "l0/s"),
    "minimum_activation": ("a_min", ""),
    "fv_linear_extrap_threshold": ("fv_thresh", ""),
    "maximum_pennation_angle": ("phi_max", "deg"),
}


def _fmt(field: str, v: float) -> str:
    if field in ("pennation_angle_at_optimal", "maximum_pennation_angle"):
        return f"{np.degrees(v):.2f}"
    return f"{v:.6g}"


@main.command(short_help="List a model's Thelen muscles, their formulation and parameters.")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate).")
@_formulation_option
def info(model: str, muscles: Sequence[str], formulation: str | None) -> None:
    """Show the Thelen 2003 muscles of MODEL.osim, their formulation and parameters.

    \b
    Prints the OpenSim version that wrote the file; which formulation each
    muscle is read as and why (opensim2: OpenSim 2.x Thelen2003Muscle =
    4.x Thelen2003Muscle_Deprecated; opensim4: OpenSim 3.x/4.x
    Thelen2003Muscle; --formulation overrides); a table of the muscles (F0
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
    names = _select(m, muscles)
    params = {n: m[n] for n in names}
    click.echo(f"{m.path}: model {m.name!r}, OpenSim document Version {m.version} ({m.opensim_version})")
    click.echo(f"{len(m.muscles)} Thelen 2003 muscle(s)" + (f", {len(names)} shown" if len(names) != len(m.muscles) else ""))
    click.echo("Formulation (why):")
    click.echo(_formulation_lines(m, names))
    groups = [(f, [names[i] for i in idx]) for f, idx in _groups_by_formulation(m, names)]
    varying: list[str] = []
    shared: list[tuple[str, list[str], list[str]]] = []
    for form, members in groups:
        fields = params[members[0]].FIELDS
        vary = [f for f in fields[4:] if len({float(getattr(params[n], f)) for n in members}) > 1]
        varying += [f for f in vary if f not in varying]
        shared.append((form, members, [f for f in fields[4:] if f not in vary]))
    shown = list(params[names[0]].FIELDS[:4]) + varying
    headers = ["muscle", "type", "formulation"] + [f"{_SHORT[f][0]} ({_SHORT[f][1]})" if _SHORT[f][1] else _SHORT[f][0] for f in shown]

    def cell(n: str, f: str) -> str:
        return _fmt(f, float(getattr(params[n], f))) if f in params[n].FIELDS else "-"

    rows = [[n, m.muscle_types.get(n, ""), m.formulation[n][0]] + [cell(n, f) for f in shown] for n in names]
    click.echo()
    click.echo(_table(headers, rows, "lll" + "r" * len(shown)))
    for form, members, same in shared:
        if not same:
            continue
        click.echo()
        who = "the muscle" if len(members) == 1 else f"all {len(members)} muscles" if len(groups) == 1 else f"the {len(members)} {form} muscles"
        if len(groups) > 1 and len(members) == 1:
            who = f"the {form} muscle"
        click.echo(f"Shared by {who}:")
        p0 = params[members[0]]
        for f in same:
            unit = f" {_SHORT[f][1]}" if _SHORT[f][1] else ""
            click.echo(f"  {f:28s} {_fmt(f, float(getattr(p0, f)))}{unit}  ({_SHORT[f][0]})")
    click.echo()
    if m.skipped:
        click.echo(f"Skipped (not Thelen 2003 muscles, {len(m.skipped)}): " + ", ".join(f"{n} ({t})" for n, t in m.skipped))
    else:
        click.echo("Skipped: none (every force of the ForceSet is a Thelen 2003 muscle)")
    click.echo("Unused properties (in the file, not parameters of the muscle's formulation):")
    click.echo(_grouped({n: m.unused.get(n, {}) for n in names}, lambda k, v: f"{k}={v}"))
    click.echo("Assumed values (not in the file; where each comes from):")
    click.echo(_grouped({n: {(k, m.assumed_reason.get(n, {}).get(k, "")): v for k, v in m.assumed.get(n, {}).items()}
                         for n in names}, lambda k, v: f"{k[0]}={v:g}" + (f" [{k[1]}]" if k[1] else "")))
    inherited = {n: m.inherited.get(n, {}) for n in names}
    if any(inherited.values()):
        click.echo("Inherited from the model's <defaults> block:")
        click.echo(_grouped(inherited, lambda k, v: f"{k}={v:g}"))


def _grouped(per_muscle: dict[str, dict[str, Any]], show: Callable[[str, Any], str]) -> str:
    """'  key=value (all 9 muscles)' lines, grouping the muscles that share an entry."""
    groups: dict[str, list[str]] = {}
    for name, entries in per_muscle.items():
        for k, v in entries.items():
            groups.setdefault(show(k, v), []).append(name)
    if not groups:
        return "  none"
    n = len(per_muscle)
    lines = []
    for entry, who in groups.items():
        if len(who) == n:
            where = f"all {n} muscles" if n > 1 else "the muscle"
        else:
            where = ", ".join(who) if len(who) <= 4 else f"{len(who)} muscles: {', '.join(who[:4])}, ..."
        lines.append(f"  {entry}  ({where})")
    return "\n".join(lines)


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
    from .params import params_class

    png = _check_output(output, (".png", ".pdf", ".svg"), "figure")
    _refuse_overwriting_inputs({"-o": output}, {"MODEL": model})
    plot = _plot_module()
    if compare and formulation is not None:
        raise _fail("--compare draws both formulations; leave out --formulation")
    forms = ["opensim2", "opensim4"] if compare else [formulation]
    title = None
    if model is None:
        if muscle is not None:
            raise _fail("--muscle needs a MODEL.osim")
        sets = [params_class(f or "opensim2")() for f in forms]
    else:
        sets = []
        for f in forms:
            m = _read_model(model, f)
            if muscle is not None:
                sets.append(m[muscle])
                title = f"Normalized curves of {muscle} ({m.path.name})"
                continue
            kinds = {p.formulation for p in m.muscles.values()}
            consts = {tuple(float(getattr(p, k)) for k in plot.curve_fields(p)) for p in m.muscles.values()}
            if len(kinds) > 1 or len(consts) > 1:
                why = "formulations" if len(kinds) > 1 else "curve constants"
                raise _fail(f"{m.path}: the muscles have different {why}; choose one with --muscle "
                            f"(have: {', '.join(m.names)})")
            sets.append(next(iter(m.muscles.values())))
            title = f"Normalized curves of {m.path.name} (shared by all {len(m.muscles)} muscles)"
        if compare:
            title = title + ": opensim2 (solid) vs opensim4 (dashed)"
        else:
            title = title + f", {sets[0].formulation}"
    acts = tuple(activations) or (1.0, 0.5, 0.25)
    bad = [a for a in acts if not 0 < a <= 1]
    if bad:
        raise _fail(f"--activation must be in (0, 1], got {bad[0]:g}")
    outputs = _Outputs()
    try:
        outputs.figure(lambda p, fmt: plot.plot_curves(sets if compare else sets[0], p, activations=acts, title=title,
                                                       format=fmt), png)
        outputs.publish()
    finally:
        outputs.discard()
    click.echo(f"wrote {png} ({' and '.join(p.formulation for p in sets)})")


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
    _refuse_overwriting_inputs({"-o": output}, {"MODEL": model, "--mtu-length": mtu_length, "--mtu-speed": mtu_speed})
    m = _read_model(model, formulation)
    names = _select(m, muscles)
    if not 0 <= activation <= 1:
        raise _fail(f"--activation must be in [0, 1], got {activation:g}")
    out = _check_output(output, (".sto", ".mot"), "output table")
    groups = _groups_by_formulation(m, names)
    if method == "opensim":
        two = [names[i] for f, idx in groups if f != "opensim4" for i in idx]
        if two:
            raise _fail(f"--method opensim reproduces OpenSim 4.6's Thelen2003Muscle initialisation and needs opensim4 "
                        f"muscles; these are opensim2: {', '.join(two)} (read them as opensim4 with --formulation "
                        "opensim4, or leave them out with --muscle)")
    elif mtu_speed is not None:
        raise _fail("--mtu-speed is used by --method opensim only (the exact isometric fiber length does not depend on it)")
    how = ("OpenSim 4.6's initial fiber equilibrium" if method == "opensim" else "isometric fiber length")
    value = _as_number(mtu_length)
    if value is not None:
        if out is not None:
            raise _fail("-o needs a --mtu-length table (with a value the result is one number per muscle)")
        if not (value > 0 and np.isfinite(value)):
            raise _fail(f"--mtu-length must be a finite number > 0 m, got {value:g}")
        speed = _speed(mtu_speed, names, None)
        lm = np.empty(len(names))
        for f, idx in groups:
            params = m.params([names[i] for i in idx])
            sp = speed if np.ndim(speed) == 0 else speed[idx]
            lm[idx] = np.atleast_1d(_equilibrium(params, activation, value, sp, method, [names[i] for i in idx], None))
        l0 = {n: float(m[n].optimal_fiber_length) for n in names}
        rows = [[n, f"{value:.6g}", f"{lm[i]:.9f}", f"{lm[i] / l0[n]:.6f}", m.formulation[n][0]] for i, n in enumerate(names)]
        speed_text = "" if method != "opensim" else f", muscle-tendon speed {speed:g} m/s" if np.ndim(speed) == 0 else ""
        click.echo(f"{how} at activation {activation:g}, muscle-tendon length {value:g} m{speed_text}:")
        click.echo(_table(["muscle", "mtu_length (m)", "fiber_length (m)", "fiber_length / l0", "formulation"], rows,
                          "lrrrl"))
        return
    from .io import write_sto

    table, cols = _mtu_table(mtu_length, names)
    speed = _speed(mtu_speed, names, table)
    lm = np.empty_like(cols)
    for f, idx in groups:
        params = _column_params(m.params([names[i] for i in idx]))
        sp = speed if np.ndim(speed) == 0 else speed[idx]
        lm[idx] = _equilibrium(params, activation, cols[idx], sp, method, [names[i] for i in idx], table)
    click.echo(f"{how} (m) at activation {activation:g}, muscle-tendon lengths from {table.path}:")
    click.echo(_formulation_lines(m, names))
    headers = ["time (s)"] + names
    rows = [[f"{t:.6f}"] + [f"{lm[i, j]:.9f}" for i in range(len(names))] for j, t in enumerate(table.time)]
    click.echo(_table(headers, rows, "r" * len(headers)))
    if out is not None:
        meta = {"thelen": __version__, "activation": f"{activation:.17g}", "method": method,
                "formulation": "; ".join(f"{n}: {m.formulation[n][0]}" for n in names)}
        write_sto(out, (table.time, {f"/forceset/{n}/fiber_length": lm[i] for i, n in enumerate(names)}), metadata=meta)
        click.echo(f"wrote {out}")


def _column_params(params):
    """(N,) params as (N, 1), to broadcast against (N, T) lengths."""
    return type(params)(**{k: np.asarray(v)[:, None] for k, v in params.arrays().items()})


def _speed(spec: str | None, names: Sequence[str], table) -> Any:
    """--mtu-speed: 0.0, a value, or an (N, T) array with the rows of the --mtu-length table."""
    if spec is None:
        return 0.0
    value = _as_number(spec)
    if value is not None:
        if not np.isfinite(value):
            raise _fail(f"--mtu-speed must be finite, got {value!r}")
        return value
    if table is None:
        raise _fail("--mtu-speed FILE.sto needs a --mtu-length table (with its rows)")
    from .io import read_sto

    st = read_sto(_check_input(spec, "the muscle-tendon speeds"))
    if st.time.size != table.time.size or np.abs(st.time - table.time).max() > TIME_TOL:
        raise _fail(f"{st.path}: its times are not those of {table.path} (--mtu-speed needs the rows of --mtu-length)")
    cols = []
    for n in names:
        try:
            label = st.muscle_label(n)
        except FileFormatError as first:
            try:
                label = st.muscle_label(n, "speed")
            except FileFormatError:
                raise first from None
        cols.append(st.data[:, st.labels.index(label)])
    arr = np.array(cols)
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise _fail(f"{st.path}: muscle-tendon speed of {names[i]!r} at t = {st.time[j]:g} s is {float(arr[i, j])!r} (must be finite)")
    return arr


def _equilibrium(params, activation, mtu, speed, method, names, table):
    import warnings

    from .errors import EquilibriumError
    from .simulation import equilibrium_fiber_length

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            out = equilibrium_fiber_length(params, activation, mtu, speed, method=method)
    except EquilibriumError as exc:
        where = f"{table.path}: " if table is not None else ""
        raise _fail(f"{where}{_name_index(str(exc), names)}") from None
    for w in caught:
        click.echo(f"thelen: note: {', '.join(names)}: {_one_line(str(w.message))}", err=True)
    return out


def _name_index(message: str, names: Sequence[str]) -> str:
    """Replace a leading 'at index (i, ...)' muscle index in a core message by the muscle's name, where it is clear."""
    import re

    mt = re.search(r"at index \((\d+)", message) or re.search(r"at index (\d+)", message)
    if mt and int(mt.group(1)) < len(names):
        return f"muscle {names[int(mt.group(1))]!r}: {message}"
    return message


def _mtu_table(path: str, names: Sequence[str]):
    """(table, (N, T) lengths) from a muscle-tendon length table with a column per muscle."""
    from .io import read_sto

    table = read_sto(_check_input(path, "the muscle-tendon lengths"))
    cols = []
    for n in names:
        try:
            label = table.muscle_label(n)
        except FileFormatError as first:
            try:
                label = table.muscle_label(n, "length")
            except FileFormatError:
                raise first from None
        cols.append(table.data[:, table.labels.index(label)])
    arr = np.array(cols)
    if table.time.size < 2:
        raise _fail(f"{table.path}: needs at least 2 rows, has {table.time.size}")
    bad = ~np.isfinite(arr) | (arr <= 0)
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        raise _fail(f"{table.path}: muscle-tendon length of {names[i]!r} at t = {table.time[j]:g} s is {float(arr[i, j])!r} (must be > 0 m)")
    if table.in_degrees:
        pass  # lengths are not angles; inDegrees only concerns rotational coordinates
    return table, arr


# -- simulate ---------------------------------------------------------------------------------------------
def _merge(parts, t: np.ndarray, names: Sequence[str]):
    """One SimulationResult from the results of groups of muscles (in the muscles' order)."""
    from .simulation import SimulationResult

    if len(parts) == 1:
        return parts[0][1]
    n = len(names)
    first = parts[0][1]
    # the quantities every part has (parts of two formulations share the states, inputs and the
    # main outputs); the output table takes each muscle's own quantities from its part
    keys = [k for k in first.keys() if all(k in r.keys() for _, r in parts)]
    data = {k: np.empty((n, t.size)) for k in keys}
    stats = {k: np.zeros(n, dtype=np.int64) for k in first.stats}
    status = [""] * n
    for idx, r in parts:
        for k in data:
            data[k][idx] = r[k]
        for k in stats:
            stats[k][idx] = r.stats[k]
        for j, i in enumerate(idx):
            status[i] = r.status[j]
    return SimulationResult(t, data, stats, status, False, list(names))


Groups = list  # [(muscle indices, excitation Signal of those muscles)]


def _excitation(spec: str, names: Sequence[str], unit: bool = True) -> tuple[Groups, Path | None, np.ndarray | None]:
    """(groups of muscles with their excitation Signal, the file, its times (a .sto table's)).

    ``unit``: the excitations must be in [0, 1] (opensim2); else any finite
    value (opensim4: OpenSim 4.6 uses the excitation as given).

    One group (all muscles, one Signal with an (N, K) muscle axis or a
    constant) unless a ControlSet mixes step and linear controls: then one
    group per kind, each simulated as its own batch.
    """
    every = np.arange(len(names))
    value = _as_number(spec)
    if value is not None:
        if not (0 <= value <= 1 if unit else np.isfinite(value)):
            raise _fail(f"--excitation must be {'in [0, 1]' if unit else 'finite'}, got {value:g}")
        return [(every, Signal.constant(value))], None, None
    p = _check_input(spec, "the excitations")
    if p.suffix.lower() == ".xml":
        from .io import controls_for, read_controls

        controls = read_controls(p)
        sigs = []
        for n in names:
            try:
                sigs.append(controls_for(controls, n))
            except UnknownMuscleError as exc:
                raise _fail(f"{p}: {exc}") from None
        kinds = {sg.kind for sg in sigs if sg.kind != "constant"}
        if len(kinds) <= 1:
            return [(every, _stack_controls(p, sigs, names, unit))], p, None
        groups = []
        for kind in sorted(kinds):  # constants join the first group
            idx = np.array([i for i, sg in enumerate(sigs) if sg.kind == kind or (sg.kind == "constant" and not groups)])
            groups.append((idx, _stack_controls(p, [sigs[i] for i in idx], [names[i] for i in idx], unit)))
        return groups, p, None
    from .io import read_sto

    table = read_sto(p)
    cols = np.array([table.muscle_column(n, "excitation") for n in names])
    if table.time.size < 2:
        raise _fail(f"{p}: needs at least 2 rows, has {table.time.size}")
    _check_unit_range(p, cols, names, table.time, unit)
    try:
        return [(every, Signal.linear(table.time, cols))], p, table.time
    except ValueError as exc:
        raise _fail(f"{p}: the excitations: {exc}") from None


def _check_unit_range(p: Path, values: np.ndarray, names: Sequence[str], times: np.ndarray | None, unit: bool = True) -> None:
    bad = ~np.isfinite(values) | ((values < 0) | (values > 1) if unit else False)
    if bad.any():
        idx = np.argwhere(bad)[0]
        i = int(idx[0])
        at = f" at t = {times[int(idx[1])]:g} s" if times is not None and values.ndim == 2 else ""
        must = "in [0, 1]" if unit else "finite"
        raise _fail(f"{p}: excitation of {names[i]!r}{at} is {float(values[tuple(idx)])!r}, must be {must}")


def _stack_controls(p: Path, sigs: list[Signal], names: Sequence[str], unit: bool = True) -> Signal:
    """One Signal with a muscle axis from per-muscle ControlLinear signals."""
    kinds = {s.kind for s in sigs if s.kind != "constant"}
    if not kinds:
        vals = np.array([float(s.values) for s in sigs])
        _check_unit_range(p, vals, names, None, unit)
        return Signal.constant(vals)
    kind = kinds.pop()  # one kind: _excitation splits mixed ControlSets
    ref = next(s for s in sigs if s.kind != "constant")
    if all(s.kind == "constant" or (s.times.size == ref.times.size and np.array_equal(s.times, ref.times)) for s in sigs):
        times = ref.times
    else:
        # different nodes: re-express every control on the union of the nodes, inside the common span
        lo = max(s.span[0] for s in sigs if s.kind != "constant")
        hi = min(s.span[1] for s in sigs if s.kind != "constant")
        if not hi > lo:
            raise _fail(f"{p}: the controls of the muscles have no common time span")
        times = np.unique(np.concatenate([s.times for s in sigs if s.kind != "constant"]))
        times = times[(times >= lo) & (times <= hi)]
    rows = []
    for s in sigs:
        if s.kind == "constant":
            rows.append(np.full(times.size, float(s.values)))
        else:
            rows.append(np.asarray(s(times)))  # exact for linear; for steps, node j's value on (t_j-1, t_j]
    vals = np.array(rows)
    _check_unit_range(p, vals, names, times, unit)
    try:
        return (Signal.steps if kind == "steps" else Signal.linear)(times, vals)
    except ValueError as exc:
        raise _fail(f"{p}: the controls on their common nodes: {exc}") from None


def _initial_state(path: str, names: Sequence[str], t0: float, unit: Sequence[bool] | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Activation and fiber length per muscle at t0 from a states table (exact row, else linear interpolation).

    ``unit[i]``: muscle i's activation must be in [0, 1] (opensim2); else any
    finite value (opensim4, whose state may leave [a_min, 1] as in OpenSim).
    """
    from .io import read_sto

    table = read_sto(_check_input(path, "the initial states"))
    a = np.array([table.muscle_column(n, "activation") for n in names])
    lm = np.array([table.muscle_column(n, "fiber_length") for n in names])
    t = table.time
    tol = TIME_TOL
    if not (t[0] - tol <= t0 <= t[-1] + tol):
        raise _fail(f"{table.path}: its times [{t[0]:g}, {t[-1]:g}] s do not include the start time t0 = {t0:g} s")
    k = int(np.argmin(np.abs(t - t0)))
    if abs(t[k] - t0) <= tol:
        a0, l0 = a[:, k], lm[:, k]
        how = f"row t = {t[k]:.9g} s of {table.path}"
    else:
        j = int(np.searchsorted(t, t0)) - 1
        w = (t0 - t[j]) / (t[j + 1] - t[j])
        a0 = (1 - w) * a[:, j] + w * a[:, j + 1]
        l0 = (1 - w) * lm[:, j] + w * lm[:, j + 1]
        how = f"{table.path}, interpolated linearly between rows t = {t[j]:.9g} and {t[j + 1]:.9g} s"
    for i, n in enumerate(names):
        in_unit = unit is None or unit[i]
        if not (np.isfinite(a0[i]) and (0 <= a0[i] <= 1 or not in_unit)):
            must = "in [0, 1]" if in_unit else "finite"
            raise _fail(f"{table.path}: activation of {n!r} at t0 = {t0:g} s is {float(a0[i])!r}, must be {must}")
        if not (np.isfinite(l0[i]) and l0[i] > 0):
            raise _fail(f"{table.path}: fiber length of {n!r} at t0 = {t0:g} s is {float(l0[i])!r}, must be > 0 m")
    return a0, l0, how


#: Times closer than this (s) are the same time: OpenSim writes 8 decimals by default, and the same
#: instant appears as 0.83 in one file and 0.83000000000000007 in another.
TIME_TOL = 1e-8


def _snap(t: float, natural: np.ndarray | None) -> float:
    """t, or the time of ``natural`` within TIME_TOL of it."""
    if natural is not None and natural.size:
        with np.errstate(over="ignore"):  # +-1e308 times: never within TIME_TOL
            k = int(np.argmin(np.abs(natural - t)))
        if abs(natural[k] - t) <= TIME_TOL:
            return float(natural[k])
    return t


def _span(t0: float | None, t1: float | None, inputs: list[tuple[Path, Signal]], natural: np.ndarray | None) -> tuple[float, float]:
    """The simulated span: [t0, t1] as given, else the span all the input files cover; checked against each file."""
    lo = max((sig.span[0] for _, sig in inputs), default=0.0)
    hi = min((sig.span[1] for _, sig in inputs), default=None)
    t0 = _snap(lo if t0 is None else t0, natural)
    if hi is None:
        hi = 1.0 if t0 == 0.0 else t0 + 1.0
    t1 = _snap(hi if t1 is None else t1, natural)
    if not t1 > t0:
        raise _fail(f"the end time t1 = {t1:g} s must be after the start time t0 = {t0:g} s")
    for p, sig in inputs:
        a, b = sig.span
        if t0 < a - TIME_TOL or t1 > b + TIME_TOL:
            raise _fail(f"{p}: its times [{a:.10g}, {b:.10g}] s do not cover the requested span [{t0:.10g}, {t1:.10g}] s")
    return t0, t1


def _cover(sig: Signal, t0: float, t1: float, rebuild: Callable[[np.ndarray], Signal] | None = None) -> Signal:
    """The signal, its first/last knot moved onto t0/t1 when it misses them by at most TIME_TOL
    (``rebuild(times)`` makes it on the moved knots; default: its kind's constructor with its values)."""
    if sig.times is None or (sig.times[0] <= t0 and sig.times[-1] >= t1):
        return sig
    times = sig.times.copy()
    times[0] = min(times[0], t0)
    times[-1] = max(times[-1], t1)
    if rebuild is not None:
        return rebuild(times)
    return getattr(Signal, sig.kind)(times, sig.values)


def _hermite(times: np.ndarray, values: np.ndarray, slopes: np.ndarray) -> Signal:
    """The piecewise cubic Hermite interpolation of (N, K) values with (N, K) slopes: on each
    interval the cubic with the two samples' values and slopes (C1; no ringing across a jump
    or kink of the samples, unlike a spline). A piecewise cubic for the core (kind "cubic")."""
    t = np.asarray(times, float)
    y = np.atleast_2d(np.asarray(values, float))
    d = np.atleast_2d(np.asarray(slopes, float))
    coef = np.empty((y.shape[0], t.size - 1, 4))
    with np.errstate(all="ignore"):  # huge values: refused below, without NumPy warnings
        h = np.diff(t)
        dy = np.diff(y, axis=1) / h
        coef[:, :, 0] = y[:, :-1]
        coef[:, :, 1] = d[:, :-1]
        coef[:, :, 2] = (3.0 * dy - 2.0 * d[:, :-1] - d[:, 1:]) / h
        coef[:, :, 3] = (d[:, :-1] + d[:, 1:] - 2.0 * dy) / h**2
    if not np.isfinite(coef).all():
        i = int(np.argwhere(~np.isfinite(coef).all(axis=2))[0][1])
        raise _fail(f"--mtu-length with --mtu-speed: the cubic on [{float(t[i])!r}, {float(t[i + 1])!r}] s overflows "
                    "(lengths or speeds too large for the spacing of the rows)")
    return Signal("cubic", t, np.asarray(values, float), coef)


#: The default output interval (s) when no --mtu-length table gives the times.
DEFAULT_DT = 1e-3


def _check_result_memory(t0: float, t1: float, dt: float | None, natural: np.ndarray | None, n_muscles: int,
                         n_outputs: int) -> None:
    """Before any work: refuse output times whose result would not fit (the estimate in the message)."""
    from ._broadcast import MAX_RESULT_BYTES

    if dt is not None and not dt > 0:
        raise _fail(f"--dt must be > 0, got {dt:g}")
    with np.errstate(over="ignore"):
        span = t1 - t0
    if not np.isfinite(span):
        raise _fail(f"the span [{t0:g}, {t1:g}] s is too long: t1 - t0 overflows")
    if dt is None and natural is not None:
        return  # the table's own times: already in memory
    step = DEFAULT_DT if dt is None else dt
    count = span / step + 2  # float: no overflow, no allocation
    need = 8.0 * count * (n_muscles * n_outputs + 1)
    if not need <= MAX_RESULT_BYTES:
        how = f"--dt {step:g} s" if dt is not None else f"the default output interval of {step:g} s (no --mtu-length table)"
        raise _fail(
            f"{how} over [{t0:g}, {t1:g}] s gives {count:.3g} output times: the result for {n_muscles} muscle"
            f"{'s' if n_muscles != 1 else ''} ({n_outputs} quantities each) would take {need / 2**30:.3g} GiB, more than "
            f"the limit of {MAX_RESULT_BYTES / 2**30:.3g} GiB; use a larger --dt or a shorter span"
        )


def _output_times(t0: float, t1: float, dt: float | None, natural: np.ndarray | None) -> np.ndarray:
    if dt is not None:
        if not dt > 0:
            raise _fail(f"--dt must be > 0, got {dt:g}")
        n = int(np.floor((t1 - t0) / dt * (1 + 1e-12) + 1e-9))
        t = t0 + dt * np.arange(n + 1)
        if t1 - t[-1] > 1e-9 * max(dt, 1e-300):
            t = np.append(t, t1)
        else:
            t[-1] = t1
        return t
    if natural is None:
        natural = np.linspace(t0, t1, int(round((t1 - t0) / DEFAULT_DT)) + 1)  # 1 ms
    inside = natural[(natural > t0 + TIME_TOL) & (natural < t1 - TIME_TOL)]
    return np.concatenate([[t0], inside, [t1]])


SIMULATE_HELP = """\
Simulate the muscles of MODEL.osim and write their trajectories to OUT.sto.

\b
Inputs, per muscle (all muscles run as one parallel batch):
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
                 interpolation (a note says so). Without it: activation = the
                 excitation at t0, fiber length = the isometric equilibrium.

\b
Formulation: each muscle's, from the model file (opensim2 for 2.x files and
Thelen2003Muscle_Deprecated, opensim4 for a 3.x/4.x Thelen2003Muscle), or
--formulation for all; the summary and the output's metadata say which and
why. Muscles of both formulations run as two batches, each with its own
quantities in the output.

\b
Times: t0 and t1 default to the span that all the input files cover (with
only VALUEs: 0 and 1 s); the files must cover [t0, t1]. Output times: those
of the --mtu-length table inside [t0, t1], plus t0 and t1 (with a VALUE: every
1 ms); --dt gives a uniform grid t0, t0+dt, ... instead (t1 is always
included). Times that differ by less than 1e-8 s count as the same time.

\b
Output: a Storage .sto with, per muscle, '/forceset/NAME/activation',
'/forceset/NAME/fiber_length', '/forceset/NAME/tendon_force',
'/forceset/NAME/fiber_velocity', '/forceset/NAME/pennation_angle' and the
other quantities of the model (excitation, mtu_length, mtu_speed,
norm_fiber_length, tendon_strain, ..., SI units). Written only after a
successful run (atomically); --plot draws excitation, activation, fiber
length and tendon force.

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
"""


@main.command(help=SIMULATE_HELP, short_help="Simulate a model's muscles from excitations and muscle-tendon lengths.")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", "muscles", multiple=True, metavar="NAME", help="Only these muscles (repeat, or comma-separate; default: all Thelen muscles).")
@click.option("--excitation", required=True, metavar="FILE.xml|FILE.sto|VALUE", help="Excitations (see above).")
@click.option("--mtu-length", "mtu_length", required=True, metavar="FILE.sto|VALUE", help="Muscle-tendon lengths, m (see above).")
@click.option("--mtu-speed", "mtu_speed", metavar="FILE.sto", help="Muscle-tendon lengthening speeds, m/s, at the rows of the --mtu-length table (see above).")
@click.option("--initial-state", "initial_state", metavar="STATES.sto", help="Initial activation and fiber length at t0 (see above).")
@click.option("--t0", type=FINITE, help="Start time, s.")
@click.option("--t1", type=FINITE, help="End time, s.")
@click.option("--dt", type=FINITE, help="Uniform output interval, s (default: the --mtu-length table's times).")
@click.option("--rtol", type=FINITE, default=1e-8, show_default=True, help="Relative tolerance of the integrator.")
@click.option("--threads", type=_Threads(), help="Worker threads (default: all cores).")
@click.option("-o", "--output", "output", required=True, metavar="OUT.sto", help="The trajectories (Storage .sto).")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw a figure (.png, .pdf or .svg).")
@click.option("-q", "--quiet", is_flag=True, help="No summary and no progress line.")
@_formulation_option
def simulate(model, muscles, excitation, mtu_length, mtu_speed, initial_state, t0, t1, dt, rtol, threads, output, plot_path,
             quiet, formulation):
    from .simulation import SIM_OUTPUTS_OF
    from .simulation import simulate as run_simulation

    out = _check_output(output, (".sto", ".mot"), "output table")
    png = _check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse_overwriting_inputs({"-o": output, "--plot": plot_path},
                               {"MODEL": model, "--excitation": excitation, "--mtu-length": mtu_length,
                                "--mtu-speed": mtu_speed, "--initial-state": initial_state})
    if png is not None:
        _plot_module()
    m = _read_model(model, formulation)
    names = _select(m, muscles)
    n = len(names)

    # one batch per formulation (and, within it, per kind of control): [(indices into names, params, excitation)]
    groups = []
    for form, fidx in _groups_by_formulation(m, names):
        sub, exc_path, exc_times = _excitation(excitation, [names[i] for i in fidx], unit=form == "opensim2")
        for idx, sig in sub:
            gi = fidx[idx]
            groups.append((gi, m.params([names[i] for i in gi]), sig))
    value = _as_number(mtu_length)
    if value is not None:
        if not (value > 0 and np.isfinite(value)):
            raise _fail(f"--mtu-length must be a finite number > 0 m, got {value:g}")
        mtu_path, mtu_times = None, None
        mtu_of = lambda idx, times=None: Signal.constant(value)  # noqa: E731
    else:
        table, cols = _mtu_table(mtu_length, names)
        mtu_path, mtu_times = table.path, table.time
        if mtu_speed is None:
            def mtu_of(idx, times=table.time):
                try:
                    return Signal.cubic(times, cols[idx])
                except ValueError as exc:
                    raise _fail(f"{table.path}: the muscle-tendon lengths: {exc}") from None
        else:
            speeds = _speed(mtu_speed, names, table)
            if np.ndim(speeds) == 0:
                raise _fail("--mtu-speed must be a table (the speeds at the rows of --mtu-length), not a value")
            mtu_of = lambda idx, times=table.time: _hermite(times, cols[idx], speeds[idx])  # noqa: E731
    if value is not None and mtu_speed is not None:
        raise _fail("--mtu-speed needs a --mtu-length table (a constant length has speed 0)")
    mtu_all = mtu_of(np.arange(n))

    natural = mtu_times  # the default output times (else a 1 ms grid)
    inputs = [(exc_path, sig) for _, _, sig in groups if sig.times is not None]
    if mtu_all.times is not None:
        inputs.append((mtu_path, mtu_all))
    t0, t1 = _span(t0, t1, inputs, natural)
    _check_result_memory(t0, t1, dt, natural, n, max(len(SIM_OUTPUTS_OF[pg.formulation]) for _, pg, _ in groups))
    groups = [(idx, pg, _cover(sig, t0, t1), _cover(mtu_of(idx), t0, t1, lambda times, idx=idx: mtu_of(idx, times)))
              for idx, pg, sig in groups]
    t = _output_times(t0, t1, dt, natural)

    how = "activation = excitation at t0, fiber length = isometric equilibrium"
    if initial_state is not None:
        a0, l0, how = _initial_state(initial_state, names, t0, [m[n].formulation == "opensim2" for n in names])
        if "interpolated" in how and not quiet:
            click.echo(f"thelen: note: t0 = {t0:g} s is not a row of {initial_state}; initial state {how.split(', ', 1)[1]}", err=True)
    else:
        from .errors import EquilibriumError
        from .simulation import equilibrium_fiber_length

        a0 = np.empty(n)
        l0 = np.empty(n)
        for idx, pg, sig, mt in groups:
            a0[idx] = np.broadcast_to(np.asarray(sig(t0), dtype=float), (idx.size,))
            lmt0 = np.broadcast_to(np.asarray(mt(t0), dtype=float), (idx.size,))
            try:
                l0[idx] = np.asarray(equilibrium_fiber_length(pg, a0[idx], lmt0), dtype=float)
            except EquilibriumError as exc_:
                raise _fail(f"initial fiber length at t0 = {t0:g} s: {_name_index(str(exc_), [names[i] for i in idx])}") from None

    parts: list = []

    def work():
        parts[:] = [(idx, run_simulation(pg, t, sig, mt, a0[idx], l0[idx], rtol=rtol, threads=threads,
                                         names=[names[i] for i in idx])) for idx, pg, sig, mt in groups]
        return _merge(parts, t, names)

    label = f"simulating {n} muscle{'s' if n != 1 else ''} over [{t0:g}, {t1:g}] s"
    result, wall = _run_with_progress(work, label, quiet)
    forms = {nm: m.formulation[nm] for nm in names}
    if len({f for f in forms.values()}) == 1:
        form_meta = "{} ({})".format(*next(iter(forms.values())))
    else:
        form_meta = "; ".join(f"{nm}: {f} ({why})" for nm, (f, why) in forms.items())

    outputs = _Outputs()
    try:
        if png is not None:
            plot = _plot_module()
            outputs.figure(lambda p, fmt: plot.plot_simulation(result, names, p, format=fmt,
                                                               title=f"{m.path.name}: {n} muscle{'s' if n != 1 else ''}"), png)
        desc = [f"thelen {__version__} simulate {m.path.name}"]
        meta = {
            "thelen": __version__,
            "model": str(m.path),
            "excitation": str(exc_path) if exc_path is not None else excitation,
            "mtu_length": str(mtu_path) if mtu_path is not None else mtu_length,
            **({"mtu_speed": str(mtu_speed)} if mtu_speed is not None else {}),
            "initial_state": how,
            "formulation": form_meta,
            "rtol": f"{rtol:g}",
        }
        meta = {k: _header_safe(v) for k, v in meta.items()}
        _write_result(out, result, names, _header_safe(desc[0]).replace("=", "-"), meta, parts)
        outputs.publish()
    finally:
        outputs.discard()

    if not quiet:
        st = result.stats
        click.echo(f"simulated {n} muscle(s) of {m.path.name} over [{t0:g}, {t1:g}] s, {t.size} output times, "
                   f"{int(np.sum(st['n_accepted']))} steps, {wall:.3f} s wall")
        tf = np.atleast_2d(result.tendon_force)
        lm = np.atleast_2d(result.fiber_length)
        act = np.atleast_2d(result.activation)
        click.echo("formulation (why):")
        click.echo(_formulation_lines(m, names))
        rows = [[nm, f"{tf[i].max():.1f}", f"{lm[i].min() * 1e3:.2f} .. {lm[i].max() * 1e3:.2f}",
                 f"{act[i].min():.3f} .. {act[i].max():.3f}", forms[nm][0]] for i, nm in enumerate(names)]
        click.echo(_table(["muscle", "peak tendon force (N)", "fiber length (mm)", "activation", "formulation"], rows,
                          "lrrrl"))
        click.echo(f"wrote {out}" + (f" and {png}" if png is not None else ""))


# -- fit (the jax extra; the logic is thelen.fit's, python/thelen/fit.py) ---------------------------------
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


@main.command("fit", help=FIT_HELP, short_help="Fit a muscle's parameters to measured traces (the jax extra).")
@click.argument("model", metavar="MODEL.osim")
@click.option("--muscle", required=True, metavar="NAME", help="The muscle to fit.")
@click.option("--excitation", required=True, metavar="FILE.xml|FILE.sto|VALUE", help="Its excitation.")
@click.option("--mtu-length", "mtu_length", required=True, metavar="FILE.sto|VALUE", help="Its muscle-tendon length, m.")
@click.option("--measured", required=True, metavar="FILE.sto", help="The measured quantities of the muscle.")
@click.option("--free", required=True, metavar="NAMES", help="Comma-separated fields to fit.")
@click.option("--rtol", type=FINITE, default=1e-8, show_default=True, help="Relative tolerance of the simulations.")
@click.option("-o", "--output", "output", required=True, metavar="FITTED.osim", help="The model with the fitted values.")
@click.option("--plot", "plot_path", metavar="OUT.png", help="Also draw measured against fitted (.png, .pdf or .svg).")
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
@_formulation_option
def fit_command(model, muscle, excitation, mtu_length, measured, free, rtol, output, plot_path, quiet, formulation):
    from .fit import fit as run_fit, plot_fit, write_fitted_osim
    from .io import read_sto
    from .simulation import SIM_OUTPUTS_OF

    out = _check_output(output, (".osim",), "fitted model")
    png = _check_output(plot_path, (".png", ".pdf", ".svg"), "plot")
    _refuse_overwriting_inputs({"-o": output, "--plot": plot_path},
                               {"MODEL": model, "--excitation": excitation, "--mtu-length": mtu_length, "--measured": measured})
    if png is not None:
        _plot_module()
    m = _read_model(model, formulation)
    names = _select(m, [muscle])
    if len(names) != 1:
        raise _fail(f"--muscle: name one muscle, got {', '.join(names)}")
    name = names[0]
    params = m[name]
    table = read_sto(_check_input(measured, "the measured traces"))
    t = np.asarray(table.time, dtype=float)
    traces = {}
    for q in SIM_OUTPUTS_OF[params.formulation]:
        if q in ("excitation", "mtu_length", "mtu_speed"):  # inputs, not measurements
            continue
        try:
            traces[q] = np.asarray(table.muscle_column(name, q), dtype=float)
        except (FileFormatError, ValueError, KeyError):
            continue
    if not traces:
        raise _fail(f"{table.path}: no column of muscle {name!r} is a quantity of the model (e.g. /forceset/{name}/tendon_force)")
    exc_groups, _, _ = _excitation(excitation, [name], unit=params.formulation == "opensim2")
    exc_sig = exc_groups[0][1]
    value = _as_number(mtu_length)
    if value is not None:
        if not (value > 0 and np.isfinite(value)):
            raise _fail(f"--mtu-length must be a finite number > 0 m, got {value:g}")
        mtu_sig = Signal.constant(value)
    else:
        mt, cols = _mtu_table(mtu_length, [name])
        mtu_sig = Signal.cubic(mt.time, cols[0])
    exc_sig = exc_sig.row(0) if exc_sig.n_muscles else exc_sig
    free_names = [f.strip() for f in free.split(",") if f.strip()]
    try:
        result = run_fit(params, t, exc_sig, mtu_sig, measured=traces, free=free_names, rtol=rtol)
    except ImportError as exc:
        raise _fail(str(exc)) from None
    except ValueError as exc:
        raise _fail(str(exc)) from None
    if not result.success:
        raise _fail(f"fit of {name!r}: {result.status}: {result.message}")
    outputs = _Outputs()
    try:
        if png is not None:
            outputs.figure(lambda p, fmt: plot_fit(t, traces, result, p, format=fmt, title=f"{m.path.name}: {name}"), png)
        fields = {k: v for k, v in result.values.items() if k in params.FIELDS}
        write_fitted_osim(m, name, fields, out)
        outputs.publish()
    finally:
        outputs.discard()
    if not quiet:
        rows = [[k, f"{getattr(params, k):.6g}", f"{v:.6g}", f"{result.standard_errors[k]:.3g}"] for k, v in result.values.items()]
        click.echo(f"fitted {name} of {m.path.name} to {', '.join(traces)} ({t.size} rows): {result.status}, "
                   f"{result.n_simulations} simulations")
        click.echo(_table(["parameter", "start", "fitted", "standard error"], rows, "lrrr"))
        click.echo(f"wrote {out}" + (f" and {png}" if png is not None else ""))
