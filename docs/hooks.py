"""mkdocs hooks (mkdocs.yml ``hooks:``): the pages as a repository browser shows them.

The pages are written for GitHub's Markdown, where a list may follow a
paragraph line directly; Python-Markdown (mkdocs) needs a blank line there
and would run the items into the paragraph. ``on_page_markdown`` inserts
that blank line (outside code fences) before the build; the files are not
changed.
"""

from __future__ import annotations

import re

_ITEM = re.compile(r"([-*+]|\d+\.) \S")


def blank_before_lists(markdown: str) -> str:
    out: list[str] = []
    fence = False
    for line in markdown.split("\n"):
        if line.lstrip().startswith("```"):
            fence = not fence
        elif not fence and _ITEM.match(line) and out and out[-1].strip() and not out[-1][:1].isspace() \
                and not _ITEM.match(out[-1]) and not out[-1].startswith("|"):
            out.append("")
        out.append(line)
    return "\n".join(out)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return blank_before_lists(markdown)
