"""docs/api/parameters.md, the parameter tables of both formulations, written
from the core's table (``thelen.params.FIELD_INFO`` and
``FIELD_INFO_OPENSIM4``, which ``MuscleParams`` and ``MuscleParams4`` take).

``python docs/make_parameters.py`` rewrites the page; tests/test_docs.py
checks that the committed page is what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parent / "api" / "parameters.md"


def _table(info) -> list[str]:
    rows = ["| field | symbol | default | valid | meaning |", "|---|---|---|---|---|"]
    for name, f in info.items():
        unit = f" {f.unit}" if f.unit else ""
        rows.append(f"| `{name}` | {f.symbol} | {f.default:.10g}{unit} | {f.expected} | {f.description} |")
    return rows


def page() -> str:
    from thelen.params import FIELD_INFO, FIELD_INFO_OPENSIM4

    lines = [
        "# Muscle parameters",
        "",
        "Every field of `thelen.MuscleParams` (opensim2) and `thelen.MuscleParams4`",
        "(opensim4): the keyword of the constructor, its symbol in the formulation's",
        "document, its default with its unit, the values it accepts (anything else is a",
        "`ParameterError` naming the field) and what it is. Written from the core's",
        "own table by `docs/make_parameters.py`; the equations are in",
        "[docs/model.md](../model.md) §1 and [docs/opensim4.md](../opensim4.md) §1.",
        "",
        "## MuscleParams (opensim2)",
        "",
        *_table(FIELD_INFO),
        "",
        "## MuscleParams4 (opensim4)",
        "",
        *_table(FIELD_INFO_OPENSIM4),
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    PAGE.write_text(page())
    print(f"wrote {PAGE}", file=sys.stderr)
