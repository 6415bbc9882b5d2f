"""``thelen sweep``: its options and what it does (``thelen.cli`` registers it).

``thelen sweep MODEL --muscle NAME --vary FIELD=SPREAD ... --samples N
--excitation ... --mtu-length ... -o sweep.zarr`` samples N parameter sets
of one muscle of MODEL around its own values (``thelen.sampling``; Latin
hypercube by default), simulates each through the excitation and
muscle-tendon length given (``thelen.sweep``, in-process or on the Dask
scheduler of ``--scheduler``) and writes the per-set summaries to a Zarr
store, resumably: run the same command again after an interruption and it
goes on where it stopped.

``thelen sweep --summary sweep.zarr [--plot summary.png]`` prints each
summary's statistics and its first-order sensitivity index to each varied
parameter (``thelen.sensitivity``), and draws each summary against each
parameter.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from typing import TYPE_CHECKING

import click

from ._click import FORMULATION_CHOICES, FORMULATION_METAVAR, Finite

if TYPE_CHECKING:  # numpy, the samplers and the signals load when a sweep runs, not with the command line
    import numpy as np

    from .signal import Signal

__all__ = ["run_command", "parse_vary", "SAMPLER_NAMES"]

#: ``--sampler`` names (``lhs`` is ``latin_hypercube``).
SAMPLER_NAMES = {"lhs": "latin_hypercube", "latin_hypercube": "latin_hypercube", "uniform": "uniform", "normal": "normal"}


def _fail(message: str):
    from ._click import CliError

    return CliError(message)


def parse_vary(items: Sequence[str]) -> dict[str, str]:
    """``--vary FIELD=SPREAD`` options as {field: spread text}; a malformed one is an error naming it."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or not name or not spec.strip():
            raise _fail(f"--vary {item!r}: expected FIELD=SPREAD, e.g. optimal_fiber_length=±10% or "
                        "tendon_slack_length=0.24:0.26")
        if name in out:
            raise _fail(f"--vary {name} is given twice")
        from .sampling import parse_spread

        try:
            parse_spread(name, spec)
        except ValueError as exc:
            raise _fail(f"--vary {item!r}: {exc}") from None
        out[name] = spec
    return out


def _number(text: str) -> float | None:
    from .io._numbers import decimal

    return decimal(text)


def _excitation(spec: str, muscle: str) -> Signal:
    import numpy as np
    from .signal import Signal

    value = _number(spec)
    if value is not None:
        if not np.isfinite(value):
            raise _fail(f"--excitation must be finite, got {spec}")
        return Signal.constant(value)
    from .io import read_controls, read_sto
    from .io.controls import controls_for

    p = Path(spec)
    if p.suffix.lower() == ".xml":
        return controls_for(read_controls(p), muscle)
    table = read_sto(p)
    return Signal.linear(table.time, table.muscle_column(muscle, "excitation"))


def _mtu_length(spec: str, muscle: str) -> Signal:
    import numpy as np
    from .signal import Signal

    value = _number(spec)
    if value is not None:
        if not (np.isfinite(value) and value > 0):
            raise _fail(f"--mtu-length must be a finite number > 0 m, got {spec}")
        return Signal.constant(value)
    from .io import read_sto

    table = read_sto(Path(spec))
    try:
        return Signal.cubic(table.time, table.muscle_column(muscle))
    except ValueError as exc:
        raise _fail(f"{spec}: the muscle-tendon lengths of {muscle}: {exc}") from None


def _times(t0: float | None, t1: float | None, dt: float | None, signals: Sequence[Signal]) -> np.ndarray:
    import numpy as np

    lo = max([s.span[0] for s in signals] + [-np.inf])
    hi = min([s.span[1] for s in signals] + [np.inf])
    t0 = (lo if np.isfinite(lo) else 0.0) if t0 is None else t0
    if t1 is None:
        if not np.isfinite(hi):
            raise _fail("--t1 is needed: the excitation and the muscle-tendon length are constants")
        t1 = hi
    if not t1 > t0:
        raise _fail(f"--t1 ({t1:g}) must be after --t0 ({t0:g})")
    dt = 0.001 if dt is None else dt
    if not dt > 0:
        raise _fail(f"--dt must be > 0 s, got {dt:g}")
    k = int(np.floor((t1 - t0) / dt + 1e-9))
    if k > 10_000_000:
        raise _fail(f"--dt {dt:g} gives {k} output times over [{t0:g}, {t1:g}] s; ask for fewer")
    t = t0 + dt * np.arange(k + 1)
    if t[-1] < t1 - 1e-9 * dt:
        t = np.append(t, t1)
    return t


def _summary(path: str, plot: str | None, quiet: bool) -> None:
    import numpy as np

    import click

    from ._text import table as _table  # the table format of the other commands
    from .sensitivity import plot_summary, summarize
    from .sweep import open_store

    try:
        ds = open_store(path)
    except ImportError as exc:
        raise _fail(str(exc)) from None
    target = None
    if plot is not None:
        target = Path(plot)
        if target.suffix.lower() not in (".png", ".pdf", ".svg"):
            raise _fail(f"--plot {plot}: expected a .png, .pdf or .svg file")
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise _fail("--plot needs matplotlib: pip install 'thelen[plot]'") from None
    sh, srows, ih, irows = summarize(ds)
    n = ds.sizes["sample"]
    ok = int(np.asarray(ds["success"].values).sum())
    click.echo(f"{path}: {n} parameter sets ({ds.attrs.get('formulation')}), {ok} succeeded; varied: "
               f"{', '.join(ds.attrs.get('varied', [])) or 'none'}")
    click.echo(f"scenario: {ds.attrs.get('scenario', '?')}")
    click.echo(_table(sh, srows, "llrrrrr"))
    click.echo("")
    click.echo("first-order sensitivity indices S_i = Var(E[summary | parameter]) / Var(summary) (binned given-data "
               "estimator, see thelen.sensitivity):")
    click.echo(_table(ih, irows, "l" + "r" * (len(ih) - 1)))
    failed = [(i, s) for i, s in enumerate(np.asarray(ds["status"].values)) if s != "success"]
    for i, s in failed[:5]:
        click.echo(f"failed: set {i}: {s}")
    if len(failed) > 5:
        click.echo(f"failed: ... and {len(failed) - 5} more sets")
    if target is not None:
        import secrets  # (hmac and hashlib: not loaded by thelen --help)

        tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        try:
            plot_summary(ds, tmp, format=target.suffix.lstrip(".").lower())
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        click.echo(f"wrote {target}")


def run_command(model: str | None, muscle: str | None, vary: Sequence[str], samples: int | None, sampler: str,
                rng: int, excitation: str | None, mtu_length: str | None, t0: float | None, t1: float | None,
                dt: float | None, rtol: float, chunk: int, scheduler: str | None, output: str | None,
                summary: str | None, plot: str | None, quiet: bool, formulation: str | None) -> None:
    """The ``thelen sweep`` command (see the module docstring)."""
    import numpy as np
    from .sampling import SAMPLERS

    import click

    if summary is not None:
        given = [o for o, v in (("MODEL", model), ("--muscle", muscle), ("--vary", vary), ("--samples", samples),
                                ("--excitation", excitation), ("--mtu-length", mtu_length), ("-o", output),
                                ("--scheduler", scheduler)) if v]
        if given:
            raise _fail(f"--summary reads a finished sweep: {', '.join(given)} are for running one")
        return _summary(summary, plot, quiet)
    if plot is not None:
        raise _fail("--plot goes with --summary")
    missing = [o for o, v in (("MODEL", model), ("--muscle", muscle), ("--vary", vary), ("--samples", samples),
                              ("--excitation", excitation), ("--mtu-length", mtu_length), ("-o", output)) if not v]
    if missing:
        raise _fail(f"sweep needs {', '.join(missing)} (or --summary SWEEP.zarr)")
    assert model is not None and muscle is not None and samples is not None and excitation is not None
    assert mtu_length is not None and output is not None
    if samples < 1:
        raise _fail(f"--samples must be >= 1, got {samples}")
    if chunk < 1:
        raise _fail(f"--chunk must be >= 1, got {chunk}")
    if rng < 0:
        raise _fail(f"--rng must be >= 0, got {rng}")
    spreads = parse_vary(vary)
    out = Path(output)
    for label, path in (("MODEL", model), ("--excitation", excitation), ("--mtu-length", mtu_length)):
        if path is not None and _number(path) is None and Path(path).exists() and out.exists() and out.resolve() == Path(path).resolve():
            raise _fail(f"-o {output} is the same file as {label}")
    for mod in ("xarray", "zarr", "dask") + (("distributed",) if scheduler else ()):
        try:
            __import__(mod)
        except ImportError:
            raise _fail(f"thelen sweep needs {mod}: pip install 'thelen[sweep]'") from None

    from . import sweep as run_sweep
    from .io import read_osim
    from .sweep import Scenario

    m = read_osim(model, formulation)
    base = m[muscle]
    try:
        sets = SAMPLERS[SAMPLER_NAMES[sampler]](base, spreads, samples, rng=rng)
    except ValueError as exc:
        raise _fail(f"--vary: {exc}") from None
    exc_sig = _excitation(excitation, muscle)
    mtu_sig = _mtu_length(mtu_length, muscle)
    t = _times(t0, t1, dt, [exc_sig, mtu_sig])
    scenario = Scenario(t, exc_sig, mtu_sig, rtol=rtol)
    ds = run_sweep(sets, scenario, chunk=chunk, store=out, scheduler=scheduler, progress=not quiet)
    if not quiet:
        ok = int(np.asarray(ds["success"].values).sum())
        click.echo(f"swept {samples} parameter sets of {muscle} ({base.formulation}) of {Path(model).name} over "
                   f"[{t[0]:g}, {t[-1]:g}] s: {ok} succeeded, {samples - ok} failed (recorded); wrote {out}")
        click.echo(f"summarize: thelen sweep --summary {out} --plot summary.png")


SWEEP_HELP = """Sample a muscle's parameters, simulate every set, and write per-set summaries (or summarize a sweep).

\b
  thelen sweep MODEL.osim --muscle NAME --vary FIELD=SPREAD [--vary ...] --samples N
      --excitation FILE.xml|FILE.sto|VALUE --mtu-length FILE.sto|VALUE -o SWEEP.zarr
  thelen sweep --summary SWEEP.zarr [--plot SUMMARY.png]

\b
--vary FIELD=SPREAD: a parameter of the muscle (snake_case, as 'thelen info'
  lists them) and how far it varies around the model's value: '±10%' (or
  '+-10%', '10%'), relative; 'LOW:HIGH', absolute bounds. For --sampler normal
  a relative spread is the standard deviation, 'MEAN:SD' absolute. Sets the
  model forbids (a negative length...) are refused before any work.
--sampler: lhs (Latin hypercube, the default), uniform or normal; --rng: the
  integer that makes the draws reproducible.
Inputs as for 'thelen simulate' (the muscle's column); times: --t0, --t1 (the
  span of the input files by default), --dt (default 1 ms).
Summaries per set: peak tendon force and its time, tendon force impulse, mean
  fiber length, success and status (a failing set is recorded, never dropped),
  solver statistics. Written chunk by chunk to the Zarr store (SWEEP.zarr.partial
  while it runs); run the same command again after an interruption and it resumes.
--scheduler tcp://HOST:PORT runs the chunks on that Dask cluster.
--summary: each summary's statistics, its first-order sensitivity index to each
  varied parameter (thelen.sensitivity documents the estimator), and with --plot
  each summary against each parameter. Needs: pip install 'thelen[sweep]'.

\b
Example:
  thelen sweep gait2392.osim --muscle soleus_r --vary optimal_fiber_length=±10% \\
      --vary tendon_slack_length=±5% --samples 10000 --excitation controls.xml \\
      --mtu-length Length.sto -o sweep.zarr
  thelen sweep --summary sweep.zarr --plot summary.png
"""


@click.command("sweep", help=SWEEP_HELP, short_help="Parameter sweep of one muscle (Monte Carlo, sensitivity), or its summary.")
@click.argument("model", metavar="[MODEL.osim]", required=False)
@click.option("--muscle", metavar="NAME", help="The muscle whose parameters vary.")
@click.option("--vary", "vary", multiple=True, metavar="FIELD=SPREAD", help="A parameter and its spread (repeat).")
@click.option("--samples", type=click.INT, metavar="N", help="Number of parameter sets.")
@click.option("--sampler", type=click.Choice(["lhs", "uniform", "normal"]), default="lhs", show_default=True)
@click.option("--rng", type=click.INT, default=0, show_default=True, help="Integer making the draws reproducible.")
@click.option("--excitation", metavar="FILE.xml|FILE.sto|VALUE", help="Excitation (as for simulate).")
@click.option("--mtu-length", "mtu_length", metavar="FILE.sto|VALUE", help="Muscle-tendon length, m (as for simulate).")
@click.option("--t0", type=Finite(), help="Start time, s.")
@click.option("--t1", type=Finite(), help="End time, s.")
@click.option("--dt", type=Finite(), help="Output interval, s (default 0.001).")
@click.option("--rtol", type=Finite(), default=1e-8, show_default=True, help="Relative tolerance of the integrator.")
@click.option("--chunk", type=click.INT, default=1000, show_default=True, help="Parameter sets per chunk.")
@click.option("--scheduler", metavar="tcp://HOST:PORT", help="Run on this Dask scheduler.")
@click.option("-o", "--output", "output", metavar="SWEEP.zarr", help="The Zarr store to write.")
@click.option("--summary", metavar="SWEEP.zarr", help="Summarize this finished sweep instead.")
@click.option("--plot", "plot_path", metavar="OUT.png", help="With --summary: draw each summary against each parameter.")
@click.option("-q", "--quiet", is_flag=True, help="No progress and no summary line.")
@click.option("--formulation", type=click.Choice(FORMULATION_CHOICES), default=None, metavar=FORMULATION_METAVAR,
              help="Read the muscle as this formulation (default: by element and file version, as thelen simulate).")
def sweep_command(model, muscle, vary, samples, sampler, rng, excitation, mtu_length, t0, t1, dt, rtol, chunk, scheduler, output,
          summary, plot_path, quiet, formulation):
    run_command(model, muscle, vary, samples, sampler, rng, excitation, mtu_length, t0, t1, dt, rtol, chunk, scheduler,
                output, summary, plot_path, quiet, formulation)
