"""The OpenSim versions of a trial's files against the formulations of its muscles, for
:func:`thelen.io.load_trial`: a note where a file says that another OpenSim wrote it than the one
whose model a muscle is read as (docs/trials.md).

A result set is made by one OpenSim; the model file's Version chose each muscle's formulation
(:func:`thelen.io.osim.native_formulation`), but a model file may have been re-saved by a later
OpenSim since (the gait2354 CMC results of OpenSim 3.x are published beside a model file in 4.0's
format). The evidence read, positive only:

* a controls ``.xml``: its ``<OpenSimDocument Version=N>``, read through the one map of versions,
  :data:`thelen.io.osim.VERSIONS`;
* an excitation or states table: an ``OpenSimVersion=`` header line, which OpenSim 4.x's file
  adapters write (since 2018-11; e.g. ``OpenSimVersion=4.6-2026-06-22-85aaf64``), read by its major
  version (2, 3 or 4).

Not evidence: a table without ``OpenSimVersion=`` (OpenSim 3.x's Storage wrote none, but 4.x's
Storage, which CMC, Forward and Analyze still use, writes none either: 4.x CMC states have
``version=1`` and no OpenSim version), the column labels (any program may write ``NAME.activation``),
the muscle-tendon length tables (path geometry, computed alike by every version, often by another
OpenSim than the one that made the results) and the model file (its Version chose the formulation).
Only ``Thelen2003Muscle`` muscles are compared: a ``Thelen2003Muscle_Deprecated`` is OpenSim 2.x's
model in every file. The note names the ``formulation`` (``--formulation``) that would follow the
file; it is never an error.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .align import _listing, _setting
from .osim import version_row

if TYPE_CHECKING:
    from .trial import _Context

__all__ = ["document_version", "table_opensim_version", "version_notes"]

# the root element's Version, after an XML declaration and comments (the file was already read and checked)
_ROOT = re.compile(r"\s*(?:<\?[^>]*\?>\s*)?(?:<!--.*?-->\s*)*<OpenSimDocument\b[^>]*?\bVersion\s*=\s*[\"']\s*([0-9]{1,9})\s*[\"']",
                   re.S)
_HEAD = 1 << 16  # bytes: the root element is at the top
_MAJOR_VERSION = {2: 20302, 3: 30000, 4: 40000}  # an OpenSimVersion's major version as a document Version of its era


def document_version(path: str | Path) -> int | None:
    """The ``<OpenSimDocument Version=N>`` of a file, or None where the file does not start with one."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_HEAD)
    except OSError:
        return None
    m = _ROOT.match(head.decode("utf-8", errors="replace").lstrip("\ufeff"))
    return int(m.group(1)) if m else None


def table_opensim_version(table: Any) -> tuple[str, int] | None:
    """(the ``OpenSimVersion=`` text, its major version) of a table's header, or None (no such line,
    or no major version 2, 3 or 4 in it)."""
    meta = getattr(table, "metadata", None) or {}
    text = str(meta.get("OpenSimVersion", "")).strip()
    m = re.search(r"(?<![0-9.])([0-9])\.[0-9]+", text)
    if not m or int(m.group(1)) not in _MAJOR_VERSION:
        return None
    return text, int(m.group(1))


def _evidence(c: _Context) -> list[tuple[str, int, str]]:
    """[(the file, the document Version of its era, what says so)] of the trial's controls and tables."""
    out: list[tuple[str, int, str]] = []
    if c.exc_file is not None:
        v = document_version(c.exc_file)
        if v is not None:
            out.append((Path(c.exc_file).name, v, f"Version {v}"))
    for table, what in ((c.exc_table, "excitation"), (c.state_table, "states")):
        found = table_opensim_version(table) if table is not None else None
        if found is not None:
            name = Path(table.path).name if getattr(table, "path", None) is not None else f"the {what} table"
            out.append((name, _MAJOR_VERSION[found[1]], f"its header says OpenSimVersion={found[0]}"))
    return out


def version_notes(c: _Context) -> None:
    """A note (``c.note``) per file whose OpenSim runs another model than the formulation of a
    ``Thelen2003Muscle`` of the trial."""
    types = getattr(c.m, "muscle_types", {}) or {}
    thelen = [nm for nm in c.names if types.get(nm) == "Thelen2003Muscle"]
    if not thelen:
        return
    for name, version, source in _evidence(c):
        _, _, _, forms, by = version_row(version)
        off = [nm for nm in thelen if c.forms[nm][0] not in forms]
        if not off:
            continue
        chosen = {c.forms[nm] for nm in off}
        read = "; ".join(f"{f} ({reason})" for f, reason in sorted(chosen))
        who = f"all {len(off)} muscles are" if len(off) == len(c.names) else f"{len(off)} muscles ({_listing(off, 4)}) are"
        if len(off) == 1:
            who = f"muscle {off[0]} is" if len(c.names) > 1 else "the muscle is"
        flag = _setting(c.arg, "formulation", forms[0])
        alt = ""
        if len(forms) > 1:
            alt = (f" ({_setting(c.arg, 'formulation', forms[1])} for OpenSim 3.0, which writes the same Version as "
                   "3.1-3.3)")
        c.note(f"{name}: {source} ({by}), an OpenSim whose Thelen2003Muscle is {forms[0]}, but {who} read as {read}. "
               f"If that OpenSim made these results, {flag} follows them{alt}.")
