"""pytest configuration of the repository root (plain ``pytest`` collects
``tests``, ``README.md``, the pages of ``docs/`` and, for their doctests,
the modules of ``python/thelen``: pyproject.toml [tool.pytest.ini_options]).

A module of the package that needs an optional extra is not imported for
its doctests where that extra is missing, so that plain ``pytest`` works
with or without the extras: the rule is by name, a module or subpackage of
``python/thelen`` named after its extra (``jax/`` or ``jax.py`` for the
``jax`` extra, ``sweep.py`` for ``sweep``, ...) is skipped unless every
top-level package of that extra in pyproject.toml imports. ``make test``
installs every extra (the ``dev`` extra), so there nothing is skipped.
"""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent

def _extras() -> dict[str, list[str]]:
    """Each optional extra of pyproject.toml and the modules it provides."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        extras = tomllib.load(f)["project"].get("optional-dependencies", {})
    out = {}
    for name, reqs in extras.items():
        mods = []
        for req in reqs:
            dist = re.split(r"[\[<>=!~; ]", req, maxsplit=1)[0].strip()
            mods.append(dist.replace("-", "_"))  # each extra's distributions import under their own names
        out[name] = mods
    return out


def _missing(extra_modules: list[str]) -> bool:
    return any(importlib.util.find_spec(m) is None for m in extra_modules)


def _ignored() -> list[str]:
    pkg = ROOT / "python" / "thelen"
    out = []
    for extra, modules in _extras().items():
        if extra in ("test", "dev") or not _missing(modules):
            continue
        for candidate in (pkg / extra, pkg / f"{extra}.py"):
            if candidate.exists():
                out.append(str(candidate.relative_to(ROOT)))
    return out


collect_ignore = _ignored()

# the documentation's scripts (docs/make_figures.py, docs/griffe_docstrings.py)
# are tools of `make docs`, not modules with doctests (tests/test_docs.py tests them)
collect_ignore_glob = ["docs/*.py"]
