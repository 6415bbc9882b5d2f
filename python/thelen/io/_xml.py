"""Shared helpers for the OpenSim XML readers: parsing, text values, errors."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import FileFormatError

__all__ = ["parse_document", "leaf_text", "parse_float", "parse_bool"]


def parse_document(path: str | os.PathLike, expect: str) -> tuple[Path, int, ET.Element]:
    """Parse an ``<OpenSimDocument Version="N">`` file and return its ``expect`` child.

    Returns ``(path, version, element)``. Raises FileFormatError naming the
    file for a missing or unreadable file, malformed XML, a root that is not
    ``OpenSimDocument``, a missing or non-integer ``Version`` attribute, and a
    document without an ``expect`` element directly under the root.
    """
    p = Path(path)
    try:
        tree = ET.parse(p)
    except FileNotFoundError as exc:
        raise FileFormatError(f"{p}: no such file") from exc
    except IsADirectoryError as exc:
        raise FileFormatError(f"{p}: is a directory, not an OpenSim XML file") from exc
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read the file ({exc.strerror or exc})") from exc
    except ET.ParseError as exc:
        raise FileFormatError(f"{p}: malformed XML ({exc})") from exc
    root = tree.getroot()
    if root.tag != "OpenSimDocument":
        raise FileFormatError(f"{p}: the root element is <{root.tag}>, expected <OpenSimDocument> (not an OpenSim file)")
    raw = root.get("Version")
    if raw is None:
        raise FileFormatError(f"{p}: <OpenSimDocument> has no Version attribute")
    try:
        version = int(raw.strip())
    except ValueError as exc:
        raise FileFormatError(f"{p}: <OpenSimDocument Version={raw!r}> is not an integer") from exc
    element = root.find(expect)
    if element is None:
        found = ", ".join(f"<{c.tag}>" for c in root) or "nothing"
        raise FileFormatError(f"{p}: no <{expect}> element under <OpenSimDocument> (found {found})")
    return p, version, element


def leaf_text(element: ET.Element) -> str:
    """The element's text with surrounding whitespace stripped ('' if empty)."""
    return (element.text or "").strip()


def parse_float(text: str, where: str) -> float:
    """A float from element text; ``where`` describes the element for the error."""
    try:
        return float(text)
    except ValueError:
        shown = repr(text) if text else "empty"
        raise FileFormatError(f"{where}: value {shown} is not a number") from None


def parse_bool(text: str, where: str) -> bool:
    """An OpenSim boolean ('true'/'false', any case, surrounding whitespace allowed)."""
    low = text.lower()
    if low == "true":
        return True
    if low == "false":
        return False
    raise FileFormatError(f"{where}: value {text!r} is not 'true' or 'false'")
