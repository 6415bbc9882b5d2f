"""A griffe extension (mkdocs.yml: mkdocstrings' python handler) that reads the
package's docstrings as the API reference shows them.

The docstrings are written for ``help()`` and for doctest: NumPy-style
sections, ``>>>`` examples anywhere, and Sphinx roles (:func:`x`). Markdown
would render a bare ``>>>`` line as a block quote and ``[0.1, 0.5]`` in its
output as a link, and the NumPy parser reads an example that follows a
Parameters section as more parameters. So, before griffe parses a docstring:

* a run of ``>>>`` lines that follows a section other than Examples/Notes at
  the top level gets an ``Examples`` heading of its own (griffe then renders
  it as code, as it does every Examples section);
* any other run of ``>>>`` lines (with its output, up to a blank line) is
  fenced as a ``pycon`` block, at its own indentation;
* a plain paragraph after a Returns (Yields, Raises, ...) section is put
  under a Notes heading, instead of being read as more returned types;
* ``:func:`~thelen.x.y``` and the other roles become inline code (``y``
  with a tilde, the full name without).

The docstrings themselves are unchanged (the doctests still run them).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const|term|ref):`(~?)([^`]+)`")
_FREE = {"examples", "notes", "references", "see also", "warnings"}
# sections of "type" lines with indented descriptions: a paragraph after one is not another entry
_TYPED = {"returns", "yields", "raises", "warns", "receives"}


def _role(m: re.Match) -> str:
    name = m.group(2)
    return f"`{name.rsplit('.', 1)[-1] if m.group(1) else name}`"


def rewrite(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    section: str | None = None
    i = 0
    while i < len(lines):
        line = lines[i]
        if i + 1 < len(lines) and line.strip() and re.fullmatch(r"\s*-{3,}\s*", lines[i + 1]) and not line.lstrip().startswith(">>>"):
            section = line.strip().lower()
        stripped = line.lstrip()
        if (section in _TYPED and i > 0 and not lines[i - 1].strip() and line[:1].strip() and " " in line.strip()
                and not re.match(r"\w+\s*:\s", line) and not (i + 1 < len(lines) and re.fullmatch(r"\s*-{3,}\s*", lines[i + 1]))):
            out += ["Notes", "-----"]
            section = "notes"
        in_fence = sum(1 for x in out if x.lstrip().startswith("```")) % 2 == 1
        if stripped.startswith(">>>") and not in_fence:
            indent = line[: len(line) - len(stripped)]
            j = i
            while j < len(lines) and lines[j].strip():
                j += 1
            block = lines[i:j]
            if not indent and section is not None and section not in _FREE:
                if out and out[-1].strip():
                    out.append("")
                out += ["Examples", "--------"] + block
                section = "examples"
            elif not indent and section == "examples":
                out += block
            else:
                out += [f"{indent}```pycon"] + block + [f"{indent}```"]
            i = j
            continue
        out.append(_ROLE.sub(_role, line))
        i += 1
    return "\n".join(out)


class ThelenDocstrings(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj.docstring.value)
