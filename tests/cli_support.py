"""What the command-line tests share: running ``thelen`` in-process, the
one-line error every bad input must give, and a disk that is full."""

from __future__ import annotations

import errno
import os

from click.testing import CliRunner

from thelen.cli import main
from thelen.io import sto as sto_module


def run(*args, ok=False):
    """``thelen ARGS...`` in-process (paths may be Path objects): click's result; ``ok``: it must
    have succeeded (exit status 0; else the assertion shows its output)."""
    res = CliRunner().invoke(main, [str(a) for a in args])
    if ok:
        assert res.exit_code == 0, f"exit {res.exit_code}: {res.output}"
    return res


def run_ok(*args, ok=True):
    """``run`` that must succeed unless ``ok=False`` is given."""
    return run(*args, ok=ok)


def one_line_error(res, *needles, code=1):
    """The run ended with exit status ``code`` and one line ``thelen: error: ...`` on
    stderr holding every needle: no traceback, no warning. Returns the line."""
    assert res.exit_code == code, f"exit {res.exit_code}: {res.output}"
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {res.stderr!r}"
    assert lines[0].startswith("thelen: error: "), lines[0]
    assert "Warning" not in res.stderr and "Traceback" not in res.output
    for n in needles:
        assert str(n) in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def full_disk(monkeypatch) -> None:
    """Every file thelen.io.sto opens for writing fails its writes with ENOSPC."""
    real_fdopen = os.fdopen

    class Full:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.f, name)

    monkeypatch.setattr(sto_module.os, "fdopen", lambda *a, **k: Full(real_fdopen(*a, **k)))
