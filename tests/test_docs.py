"""The documentation: the README's size and links, the site's pages and
navigation (mkdocs.yml), the API reference's coverage of the public names,
the figures, and the docstring extension of the API reference.

The pages' examples themselves are doctests (pyproject.toml: every Markdown
file of docs/ and the README); ``make docs`` builds the site with
``--strict``; this file checks what a build would not.
"""

from __future__ import annotations

import importlib
import re
import runpy
import sys
from pathlib import Path

import pytest

import thelen

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

yaml = pytest.importorskip("yaml")  # comes with mkdocs (the dev extra)


def _mkdocs() -> dict:
    # mkdocs.yml has no custom tags; the safe loader reads it
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())


def _nav_pages(nav) -> list[str]:
    out: list[str] = []
    for item in nav:
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, dict):
            for v in item.values():
                out += _nav_pages(v) if isinstance(v, list) else [v]
    return out


def test_the_readme_is_short_and_its_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README links to {target}, which does not exist"
    assert "```python\n>>> " in text, "the README's example is a doctest"
    for cmd in ("make demo", "make test", "pip install"):
        assert cmd in text


def test_every_page_is_in_the_navigation_and_every_entry_exists():
    config = _mkdocs()
    assert config["docs_dir"] == "docs"
    nav = _nav_pages(config["nav"])
    for page in nav:
        assert (DOCS / page).is_file(), f"mkdocs.yml's nav lists {page}, which is not in docs/"
    pages = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    missing = [p for p in pages if p not in nav]
    assert not missing, f"pages of docs/ missing from mkdocs.yml's nav: {missing}"
    assert len(nav) == len(set(nav))


def test_the_pages_the_issue_asks_for_are_there():
    nav = _nav_pages(_mkdocs()["nav"])
    for page in ("installation.md", "quickstart.md", "workflow.md", "formulations.md", "model.md", "opensim4.md", "cosimulation.md",
                 "sweeps.md", "gradients.md", "domain.md", "benchmarks.md", "api/index.md", "development.md"):
        assert page in nav, page
    for page in ("quickstart.md", "workflow.md", "sweeps.md", "cosimulation.md", "gradients.md", "domain.md"):
        assert "```python\n>>> " in (DOCS / page).read_text(), f"docs/{page} has no tested example"


def _directives() -> set[str]:
    out: set[str] = set()
    for page in (DOCS / "api").glob("*.md"):
        out |= set(re.findall(r"^::: ([\w.]+)", page.read_text(), flags=re.M))
    return out


# documented with their module (a module directive lists its __all__)
MODULES = ["thelen.io", "thelen.io.results", "thelen.io.frames", "thelen.sampling", "thelen.sweep", "thelen.sensitivity", "thelen.jax",
           "thelen.fit", "thelen.plot", "thelen.curves", "thelen.errors", "thelen.reference", "thelen.reference_opensim4"]


def test_the_api_reference_documents_every_public_name():
    directives = _directives()
    for module in MODULES:
        assert module in directives, f"docs/api/ has no '::: {module}'"
    importlib.import_module("thelen.sweep")
    for name in thelen.__all__:
        obj = getattr(thelen, name)
        if isinstance(obj, type(thelen)):  # a module: documented as one
            assert obj.__name__ in directives, f"docs/api/ has no '::: {obj.__name__}'"
            continue
        module = getattr(obj, "__module__", None) if callable(obj) else None
        # by its name in thelen, by its full path, or with its module (whose directive lists it)
        listed = f"thelen.{name}" in directives or f"{module}.{name}" in directives or module in MODULES
        listed = listed or any(name in getattr(sys.modules.get(m), "__all__", ()) for m in MODULES)  # e.g. thelen.sweep's Scenario
        assert listed, f"thelen.{name} is not in docs/api/"
    assert "thelen.compare.compare" in directives  # the function, not its module of the same name


def test_every_figure_is_made_and_used():
    figures = runpy.run_path(str(DOCS / "make_figures.py"))["FIGURES"]
    used = set()
    for page in DOCS.rglob("*.md"):
        used |= set(re.findall(r"\]\(img/([\w.-]+\.png)\)", page.read_text()))
    assert used == set(figures), f"figures used by the pages {sorted(used)}, made by docs/make_figures.py {sorted(figures)}"
    assert "/docs/img/" in (ROOT / ".gitignore").read_text().split()  # made at build time, never committed


# --- the docstrings' extension ---------------------------------------------
@pytest.fixture(scope="module")
def rewrite():
    pytest.importorskip("griffe")
    sys.path.insert(0, str(DOCS))
    try:
        return importlib.import_module("griffe_docstrings").rewrite
    finally:
        sys.path.remove(str(DOCS))


def test_an_example_after_the_parameters_gets_its_own_section(rewrite):
    text = "Summary.\n\nParameters\n----------\nx : float\n    The x.\n\n>>> f(1)\n2\n"
    out = rewrite(text)
    assert "x : float\n    The x.\n\nExamples\n--------\n>>> f(1)\n2\n" in out


def test_an_example_in_prose_is_fenced_and_roles_become_code(rewrite):
    out = rewrite("See :func:`~thelen.io.read_osim` and :class:`thelen.Signal`.\n\n>>> [1, 2]\n[1, 2]\n\nMore.")
    assert out == "See `read_osim` and `thelen.Signal`.\n\n```pycon\n>>> [1, 2]\n[1, 2]\n```\n\nMore."
    indented = rewrite("Parameters\n----------\nx : int\n    The x:\n\n    >>> x\n    1\n")
    assert "    ```pycon\n    >>> x\n    1\n    ```" in indented


def test_a_paragraph_after_returns_is_a_note(rewrite):
    out = rewrite("Returns\n-------\nSimulationResult\n\nWith a trial, the same.\n")
    assert out == "Returns\n-------\nSimulationResult\n\nNotes\n-----\nWith a trial, the same.\n"


def test_the_parameter_page_is_the_cores_table():
    make = runpy.run_path(str(DOCS / "make_parameters.py"))
    assert (DOCS / "api" / "parameters.md").read_text() == make["page"](), "run python docs/make_parameters.py"


def test_a_list_right_after_a_paragraph_gets_its_blank_line():
    hooks = runpy.run_path(str(DOCS / "hooks.py"))
    md = "Notation:\n- a\n- b\n\n```\nx:\n- not a list\n```\n| t |\n- after a table\n  - nested\ntext\n1. one\n"
    assert hooks["blank_before_lists"](md) == ("Notation:\n\n- a\n- b\n\n```\nx:\n- not a list\n```\n| t |\n- after a table\n  - nested\ntext\n\n1. one\n")
