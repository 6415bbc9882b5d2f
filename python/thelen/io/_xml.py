"""Shared helpers for the OpenSim XML readers: parsing, text values, errors.

Files are read as XML 1.0 without namespace processing, as OpenSim reads
them (its parser, TinyXML, knows no namespaces): an element name is any
name XML 1.0 allows, colons included, so OpenSim's
``<HuntCrossleyForce::ContactParametersSet>`` and
``<ElasticFoundationForce::ContactParametersSet>`` (the parameters of its
contact forces) are plain names, not malformed prefixed names.

Parsing is linear in the file's size: the whole file (at most
:data:`MAX_XML_BYTES`) is handed to expat in one call (ElementTree's C
parser), so that a huge single token (a comment, a text, an attribute) is
scanned once; fed in small chunks, as ``ElementTree.parse`` does, expat
older than 2.6 rescans such a token from its start at every chunk
(quadratic time). That parser processes namespaces, so a file whose names
it refuses or renames is parsed a second time without (pyexpat, which
feeds expat 1 MiB at a time): comments are removed before that parse, so
only a start tag or processing instruction of many megabytes in such a
file is slow (see ``_parse_bytes``). OpenSim files
have neither a document type declaration nor XInclude, so both are refused:
a ``<!DOCTYPE ...>`` (with it go entity declarations, the "billion laughs"
expansion and external entities) and any element of the XInclude namespace
(an element whose prefix, or the default namespace for an unprefixed name,
is bound to ``http://www.w3.org/2001/XInclude`` by an ``xmlns`` attribute in
scope: the namespace declarations are followed by hand for this one check).

Roots (:func:`parse_document`): OpenSim (``XMLDocument.cpp``,
``updateDocumentVersion``) reads a document whose root is
``<OpenSimDocument Version="N">`` as version N, and a document with any
other root as version 10500 ("old version pre 1.6"), the root itself being
the object. :data:`UNWRAPPED_VERSION` is that 10500. A reader names the bare
roots it accepts (``<ControlSet>``: OpenSim 4.6 reads such controls files,
and opensim-core's own ForwardTool test resources are such files); a bare
``<Model>`` is refused, with the reason, since OpenSim 4.6 refuses every
model file below version 10901 ("Please open model and save it in OpenSim
version 3.3 to upgrade", ``Model.cpp``).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from pathlib import Path

from ..errors import FileFormatError
from ._numbers import cut, decimal, shown, why_not

__all__ = ["parse_document", "leaf_text", "value_text", "parse_float", "parse_bool", "MAX_XML_BYTES", "UNWRAPPED_VERSION"]

#: The largest XML file read (bytes): 1 GiB. OpenSim models are a few MB.
MAX_XML_BYTES = 1 << 30

XINCLUDE_NS = "http://www.w3.org/2001/XInclude"

#: The version OpenSim gives a document whose root is not ``<OpenSimDocument>``.
UNWRAPPED_VERSION = 10500


class _Refused(Exception):
    """Raised from inside the parser by what an OpenSim file never holds."""


class _Builder:
    """An ElementTree built from expat's events, refusing what OpenSim files never hold.

    Namespace declarations (``xmlns``, ``xmlns:p`` attributes) are kept in
    scope only to recognise an XInclude element; they stay ordinary
    attributes of the tree, as in OpenSim.
    """

    def __init__(self) -> None:
        self.tree = ET.TreeBuilder()
        self.bound: dict[str, str] = {}  # prefix ('' the default namespace) -> URI, in scope
        self.undo: list[list[tuple[str, str | None]] | None] = []  # per open element: the bindings it replaced

    def start(self, tag: str, attrs: dict[str, str]) -> None:
        replaced = None
        for key, value in attrs.items():
            if key == "xmlns" or key.startswith("xmlns:"):
                prefix = key[6:]
                if replaced is None:
                    replaced = []
                replaced.append((prefix, self.bound.get(prefix)))
                self.bound[prefix] = value
        self.undo.append(replaced)
        if self.bound and self.bound.get(tag.split(":", 1)[0] if ":" in tag else "") == XINCLUDE_NS:
            raise _Refused(f"holds an XInclude element <{cut(tag)}>, which is not followed (refused)")
        self.tree.start(tag, attrs)

    def end(self, tag: str) -> None:
        self.tree.end(tag)
        replaced = self.undo.pop()
        if replaced is not None:
            for prefix, before in reversed(replaced):
                if before is None:
                    del self.bound[prefix]
                else:
                    self.bound[prefix] = before

    @staticmethod
    def doctype(name: str, system: str | None, public: str | None, internal: int) -> None:
        raise _Refused(
            f"has a document type declaration <!DOCTYPE {name} ...>, which OpenSim files never have "
            "(refused: entity declarations and external entities are not read)"
        )


class _NsBuilder(ET.TreeBuilder):
    """The standard tree builder (namespace processing on), refusing a document type declaration."""

    def doctype(self, name: str, pubid: str | None, system: str | None) -> None:
        _Builder.doctype(name, system, pubid, 0)


#: expat's error codes of names that namespace processing refuses: "invalid token" (``a::b``), "unbound prefix".
_NS_ERRORS = (4, 27)


def _namespaced(root: ET.Element) -> bool:
    """True if namespace processing renamed an element or an attribute (``{uri}name``)."""
    return any(el.tag.startswith("{") or any(k.startswith("{") for k in el.attrib) for el in root.iter())


def _without_comments(data: bytes) -> bytes:
    """``data`` with its comments removed (their newlines kept, for the line numbers of later errors).

    Only for the second parse below: CPython's pyexpat hands expat at most 1 MiB per call, and expat
    older than 2.6 rescans a token cut by a call from its start (quadratic in a huge comment). A file
    with a CDATA section (where ``<!--`` is text) is left as it is; an unclosed comment is malformed.
    """
    if b"<![CDATA[" in data or b"<!--" not in data:
        return data
    parts: list[bytes] = []
    pos = 0
    while (i := data.find(b"<!--", pos)) >= 0:
        j = data.find(b"-->", i + 4)
        if j < 0:
            line = data.count(b"\n", 0, i) + 1
            raise _Refused(f"malformed XML (a comment opened at line {line} is not closed)")
        parts += [data[pos:i], b"\n" * data.count(b"\n", i, j)]
        pos = j + 3
    parts.append(data[pos:])
    return b"".join(parts)


def _parse_plain(data: bytes) -> ET.Element:
    """The root element of a document, without namespace processing (pyexpat, one call)."""
    builder = _Builder()
    parser = expat.ParserCreate()  # no namespace_separator: no namespace processing
    parser.buffer_text = True
    parser.buffer_size = 1 << 20
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.tree.data
    parser.StartDoctypeDeclHandler = builder.doctype
    parser.Parse(_without_comments(data), True)
    return builder.tree.close()


def _parse_bytes(data: bytes) -> ET.Element:
    """The root element of a document, its names as written (no namespace processing).

    First parsed by ElementTree's C parser, which hands expat the whole file in one call (linear
    time, whatever the tokens' sizes); it processes namespaces, so a file whose names it refuses
    (``a::b``, an undeclared prefix) or renames (an ``xmlns`` in use) is parsed again without
    namespace processing, comments removed first. Only that second parse can be slow: a start tag or
    processing instruction of many megabytes costs quadratic time with expat older than 2.6.
    """
    try:
        parser = ET.XMLParser(target=_NsBuilder())
        parser.feed(data)
        root = parser.close()
    except ET.ParseError as exc:
        if exc.code not in _NS_ERRORS:
            raise expat.ExpatError(str(exc)) from None
        return _parse_plain(data)
    return _parse_plain(data) if _namespaced(root) else root


def _read_bytes(p: Path) -> bytes:
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_XML_BYTES + 1)
    except FileNotFoundError as exc:
        raise FileFormatError(f"{p}: no such file") from exc
    except IsADirectoryError as exc:
        raise FileFormatError(f"{p}: is a directory, not an OpenSim XML file") from exc
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read the file ({exc.strerror or exc})") from exc
    if len(data) > MAX_XML_BYTES:
        raise FileFormatError(
            f"{p}: the file is larger than {MAX_XML_BYTES / 2**30:g} GiB, the most read_osim/read_controls read "
            "(OpenSim models and controls are a few MB)"
        )
    return data


def parse_xml(p: Path) -> ET.Element:
    """The root element of an XML file, parsed in linear time; FileFormatError naming the file."""
    data = _read_bytes(p)
    try:
        return _parse_bytes(data)
    except _Refused as exc:
        raise FileFormatError(f"{p}: {exc}") from None
    except expat.ExpatError as exc:
        raise FileFormatError(f"{p}: malformed XML ({exc})") from None
    except LookupError as exc:  # encoding="bogus"
        raise FileFormatError(f"{p}: cannot decode the file: {exc} (OpenSim files are UTF-8)") from None
    except ValueError as exc:  # e.g. multi-byte encodings that expat does not support
        raise FileFormatError(f"{p}: cannot decode the file: {exc} (OpenSim files are UTF-8)") from None


def parse_document(path: str | os.PathLike, expect: str, bare: bool = False) -> tuple[Path, int, ET.Element]:
    """Parse an ``<OpenSimDocument Version="N">`` file and return its ``expect`` child.

    Returns ``(path, version, element)``. With ``bare=True`` a document whose
    root is ``expect`` itself is read too, as OpenSim reads it: version
    :data:`UNWRAPPED_VERSION` (10500), the root being the element. Raises
    FileFormatError naming the file for a missing, unreadable or too large
    file, malformed XML, a refused construct (see the module docstring), a
    root that is neither ``OpenSimDocument`` nor (with ``bare``) ``expect``,
    a bare ``expect`` root without ``bare`` (OpenSim 4.6 refuses such a model
    file; the message says how to upgrade it), a missing or non-integer
    ``Version`` attribute, and a document without an ``expect`` element
    directly under the root.
    """
    p = Path(path)
    root = parse_xml(p)
    if root.tag == expect and bare:
        return p, UNWRAPPED_VERSION, root
    if root.tag == expect:
        raise FileFormatError(
            f"{p}: the root element is <{expect}> with no <OpenSimDocument Version=...> around it, OpenSim's format "
            f"before 1.6 (version {UNWRAPPED_VERSION}), which OpenSim 4.6 refuses too: open and save the file in "
            f"OpenSim 3.3 to upgrade it, or put it inside <OpenSimDocument Version=\"N\">...</OpenSimDocument> with "
            "the version of the OpenSim that wrote it (e.g. 30000 for 3.x)"
        )
    if root.tag != "OpenSimDocument":
        also = f" or <{expect}>" if bare else ""
        raise FileFormatError(
            f"{p}: the root element is <{cut(root.tag)}>, expected <OpenSimDocument>{also} (not an OpenSim file)"
        )
    raw = root.get("Version")
    if raw is None:
        raise FileFormatError(f"{p}: <OpenSimDocument> has no Version attribute")
    text = raw.strip()
    if not (text.isascii() and text.isdigit() and len(text) <= 9):
        raise FileFormatError(f"{p}: <OpenSimDocument Version={shown(raw)}> is not an integer (ASCII digits, e.g. 40000)")
    version = int(text)
    element = root.find(expect)
    if element is None:
        tags = [c.tag for c in root]
        found = ", ".join(f"<{cut(t)}>" for t in tags[:8]) + (", ..." if len(tags) > 8 else "") or "nothing"
        raise FileFormatError(f"{p}: no <{expect}> element under <OpenSimDocument> (found {found})")
    return p, version, element


def leaf_text(element: ET.Element) -> str:
    """The element's text with surrounding whitespace stripped ('' if empty)."""
    return (element.text or "").strip()


def value_text(element: ET.Element, where: str) -> str:
    """The stripped text of an element that must hold a value: FileFormatError if it holds elements."""
    if len(element):
        raise FileFormatError(
            f"{where}: holds a child element <{cut(element[0].tag)}> instead of a value (expected text, e.g. "
            f"<{element.tag}>1.5</{element.tag}>)"
        )
    return leaf_text(element)


def parse_float(text: str, where: str) -> float:
    """A float from element text (ASCII decimal only); ``where`` describes the element for the error."""
    value = decimal(text)
    if value is None:
        what = shown(text) if text else "empty"
        raise FileFormatError(f"{where}: value {what} is not a number{why_not(text)}")
    return value


def parse_bool(text: str, where: str) -> bool:
    """An OpenSim boolean ('true'/'false', any case, surrounding whitespace allowed)."""
    low = text.lower()
    if low == "true":
        return True
    if low == "false":
        return False
    raise FileFormatError(f"{where}: value {shown(text)} is not 'true' or 'false'")
