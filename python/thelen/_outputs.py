"""Output files of a command: checked before any work, published together at the end.

* :func:`check_output`: the folder exists, the suffix is one of the known ones.
* :func:`refuse_overwriting_inputs`: an output that is an input (or another
  output), compared after resolving symbolic links and ``..``, and by device
  and inode for hard links, is refused: no input file is ever overwritten.
* :class:`PendingFiles`: figures drawn into temporary files next to their
  targets, renamed onto them only when the whole run succeeded (complete or
  absent).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Mapping

__all__ = ["check_input", "check_output", "same_file", "refuse_overwriting_inputs", "PendingFiles"]


def check_input(path: str | os.PathLike, what: str) -> Path:
    """An input path that exists and is a file, else FileFormatError naming it and what it is for."""
    from .errors import FileFormatError

    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such file ({what})")
    if p.is_dir():
        raise FileFormatError(f"{p}: is a directory, expected a file ({what})")
    return p


def check_output(path: str | None, suffixes: tuple[str, ...], what: str) -> Path | None:
    """Check an output path before any work: its folder exists, its suffix is known."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ValueError(f"{p}: the {what} must end in {' or '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{p}: cannot write the {what}: folder {parent} does not exist")
    if p.is_dir():
        raise ValueError(f"{p}: is a directory")
    return p


def same_file(a: Path, b: Path) -> str | None:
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


def refuse_overwriting_inputs(outputs: Mapping[str, Any], inputs: Mapping[str, Any]) -> None:
    """Before any work: an output path that is an input (or another output) is a ValueError.
    ``inputs`` holds paths (anything else, a number or None, is skipped)."""
    outs = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    ins = [(k, Path(v)) for k, v in inputs.items() if isinstance(v, (str, os.PathLike))]
    for i, (ko, po) in enumerate(outs):
        for ki, pi in ins + outs[i + 1 :]:
            how = same_file(po, pi)
            if how is not None:
                kind = "input" if (ki, pi) in ins else "output"
                raise ValueError(f"{ko} {po} is {how} as the {kind} {ki} {pi}: refusing to overwrite it; choose another output file")


def _naming(exc: OSError, target: Path) -> OSError:
    return OSError(exc.errno, exc.strerror or str(exc), str(target)) if exc.errno else OSError(f"{target}: {exc}")


class PendingFiles:
    """Files to publish together at the end of a successful run (drawn to temporary files first)."""

    def __init__(self) -> None:
        self.pending: list[tuple[Path, Path]] = []

    def figure(self, draw: Callable[[Path, str], Any], target: Path) -> None:
        """draw(temporary path, format) now; the file appears at target on :meth:`publish`."""
        import secrets  # (hmac and hashlib: not loaded by thelen --help)

        tmp = target.parent / f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        try:
            draw(tmp, target.suffix.lstrip(".").lower())
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError):  # a full disk: name the figure, not the temporary file
                raise _naming(exc, target) from exc
            raise
        self.pending.append((tmp, target))

    def discard(self) -> None:
        for tmp, _ in self.pending:
            tmp.unlink(missing_ok=True)
        self.pending.clear()

    def publish(self) -> None:
        for tmp, target in self.pending:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise _naming(exc, target) from exc
        self.pending.clear()

    def __enter__(self) -> "PendingFiles":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.discard()
