"""The command line's plumbing (click): one-line errors and exit statuses, number and thread options.

Every failure of a command is one line ``thelen: error: ...`` on stderr
and exit status 1 (2 for a misused option: click's usage errors), including
unforeseen ones (``internal error: ...``); ``THELEN_TRACEBACK=1`` re-raises
instead, to show the traceback.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any, Callable, Sequence

import click

from .errors import ThelenError

__all__ = ["CliError", "Group", "Finite", "Threads", "fail", "one_line", "as_number", "FORMULATION_CHOICES",
           "FORMULATION_METAVAR", "FORMULATION_HELP", "formulation_option"]

#: The values of every command's ``--formulation`` (docs/trials.md says which file gets which by default).
FORMULATION_CHOICES = ("opensim2", "opensim3", "opensim3.0", "opensim4")
FORMULATION_METAVAR = "|".join(FORMULATION_CHOICES)

FORMULATION_HELP = (
    "Read every muscle of MODEL as this formulation: opensim2 (OpenSim 2.x Thelen2003Muscle, "
    "4.x Thelen2003Muscle_Deprecated), opensim3 (OpenSim 3.1-3.3 Thelen2003Muscle), opensim3.0 (OpenSim 3.0's) "
    "or opensim4 (OpenSim 4.x Thelen2003Muscle). Default: by element and file version (2.x files, Version <= "
    "20302, and _Deprecated elements: opensim2; a Thelen2003Muscle in a 3.x file, Version 20303-30512: opensim3, "
    "since 30000 cannot tell 3.0 from 3.1-3.3; from 30513 on: opensim4)."
)


def formulation_option(fn: Callable) -> Callable:
    """The ``--formulation`` option of the commands that read a model file."""
    return click.option("--formulation", type=click.Choice(FORMULATION_CHOICES), default=None,
                        metavar=FORMULATION_METAVAR, help=FORMULATION_HELP)(fn)


# -- errors: one line -------------------------------------------------------------------------
class CliError(click.ClickException):
    """A problem with the input: shown as one line, exit status 1."""

    def show(self, file: Any = None) -> None:
        click.echo(f"thelen: error: {one_line(self.message)}", err=True)


def one_line(msg: str) -> str:
    return " ".join(str(msg).split())


def fail(message: str) -> CliError:
    return CliError(message)


def describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc) or type(exc).__name__


class Group(click.Group):
    """A click group whose errors are single lines (no usage dump, no traceback); commands in a newcomer's order."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.commands)

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        """Run the command line; always exits (standalone_mode is ignored: errors are this group's single lines)."""
        try:
            rv = super().main(args=args, prog_name="thelen", complete_var=complete_var, standalone_mode=False, **extra)
        except click.exceptions.Abort:
            click.echo("thelen: aborted", err=True)
            sys.exit(1)
        except click.exceptions.UsageError as exc:
            cmd = exc.ctx.command_path if exc.ctx is not None else "thelen"
            click.echo(f"thelen: error: {one_line(exc.format_message())} (see '{cmd} --help')", err=True)
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except (ThelenError, ValueError, OSError, MemoryError, ImportError) as exc:
            if os.environ.get("THELEN_TRACEBACK"):
                raise
            click.echo(f"thelen: error: {one_line(describe(exc))}", err=True)
            sys.exit(1)
        except Exception as exc:  # a bug, or a case not foreseen: still one line, exit 1
            if os.environ.get("THELEN_TRACEBACK"):
                raise
            click.echo(f"thelen: error: internal error: {type(exc).__name__}: {one_line(describe(exc))[:300]} "
                       "(THELEN_TRACEBACK=1 shows the traceback)", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


# -- options -----------------------------------------------------------------------------------
def as_number(value: str) -> float | None:
    """The value of a VALUE argument (ASCII decimal, as in files), else None (then it is a file name)."""
    from .io._numbers import decimal

    return decimal(value)


def opt(param: click.Parameter | None) -> str:
    return param.opts[0] if param is not None and param.opts else "the option"


class Finite(click.ParamType):
    """A float option: ASCII decimal (else a usage error, as click's float), finite (else exit 1)."""

    name = "float"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        number = value if isinstance(value, float) else as_number(str(value))
        if number is None:
            self.fail(f"{str(value)!r} is not a number", param, ctx)
        if not math.isfinite(number):
            raise fail(f"{opt(param)} must be a finite number, got {value}")
        return float(number)


class Threads(click.ParamType):
    """--threads: a positive integer (else exit 1)."""

    name = "integer"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        t = str(value).strip()
        digits = t[1:] if t[:1] in "+-" else t
        if not (digits.isascii() and digits.isdigit()):
            self.fail(f"{t!r} is not an integer", param, ctx)
        if len(digits) > 18 or not 1 <= int(t) < 2**63:
            raise fail(f"{opt(param)} must be a positive integer (a number of threads), got {t}")
        return int(t)
