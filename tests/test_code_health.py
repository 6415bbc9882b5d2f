"""Things written once: the parameter table (the Rust core's, which Python
takes), the version (Cargo.toml's), the stub of ``thelen._core`` (every
export), the extras that ``make test`` installs (the ``dev`` extra)."""

from __future__ import annotations

import ast
import importlib.metadata
import inspect
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import thelen
import thelen.reference_opensim4
from thelen import _core
from thelen.params import FIELD_INFO, FIELD_INFO_OPENSIM4

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "python" / "thelen"


# --- the parameter table -------------------------------------------------------
@pytest.mark.parametrize(
    "cls,info,core_fields",
    [(thelen.MuscleParams, FIELD_INFO, _core.FIELDS), (thelen.MuscleParams4, FIELD_INFO_OPENSIM4, _core.FIELDS_OPENSIM4)],
)
def test_python_takes_the_parameter_table_from_the_core(cls, info, core_fields):
    assert cls.FIELDS == tuple(core_fields) == tuple(info)
    # the constructor's keywords and defaults are the table's, in its order
    sig = inspect.signature(cls.__init__)
    names = [p for p in sig.parameters if p != "self"]
    assert names == list(cls.FIELDS)
    for name in names:
        assert sig.parameters[name].default == info[name].default == cls.DEFAULTS[name]
        assert getattr(cls(), name) == info[name].default
        assert info[name].expected and isinstance(info[name].symbol, str) and info[name].description
    # every field's rule is the table's range: the ends are in or out as it says
    for name, f in info.items():
        ok, what = cls._RULES[name]
        assert what == f.expected
        for end, is_open in ((f.lo, f.lo_open), (f.hi, f.hi_open)):
            if math.isfinite(end):
                assert bool(ok(np.float64(end))) is (not is_open), (name, end)
        # a value past either end is refused, with the table's words
        for bad in (f.lo - 1.0 if math.isfinite(f.lo) else None, f.hi + 1.0 if math.isfinite(f.hi) else None):
            if bad is None or name == "fv_linear_extrap_threshold":
                continue
            with pytest.raises(thelen.errors.ParameterError, match=re.escape(f"{cls.__name__}.{name} must be {f.expected}")):
                cls(**{name: bad})


def test_the_core_constants():
    assert thelen.DEFAULTS["pennation_angle_at_optimal"] == 0.0
    assert thelen.DEFAULTS_OPENSIM4["maximum_pennation_angle"] == math.acos(0.1)
    assert FIELD_INFO["kshape_passive"].hi == math.log(np.finfo(np.float64).max)
    assert thelen.params.SIGNIFICANT_REAL == thelen.reference_opensim4.SIGNIFICANT_REAL == 2.0097183471152322e-14
    assert FIELD_INFO["pennation_angle_at_optimal"].hi == math.pi / 2 and FIELD_INFO["pennation_angle_at_optimal"].unit == "rad"


# --- the version ---------------------------------------------------------------
def test_the_version_is_written_once():
    cargo = tomllib.loads((ROOT / "Cargo.toml").read_text())["workspace"]["package"]["version"]
    py = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in py and "version" in py["dynamic"]
    assert thelen.__version__ == _core.__version__ == cargo == importlib.metadata.version("thelen")
    from thelen.cli import main

    assert CliRunner().invoke(main, ["--version"]).output.strip() == f"thelen {cargo}"
    assert '__version__ = "' not in (PKG / "__init__.py").read_text()


# --- the stub of thelen._core --------------------------------------------------
def test_the_stub_covers_every_export_of_the_core():
    stub = ast.parse((PKG / "_core.pyi").read_text())
    declared = {n.name for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    declared |= {n.target.id for n in stub.body if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}
    exported = {k for k in dir(_core) if not k.startswith("_") or k == "__version__"}
    assert exported - declared == set(), "exports of thelen._core missing from _core.pyi"
    assert {k for k in declared if not k.startswith("_") or k == "__version__"} - exported == set(), "stub names not in _core"
    # each function's parameters are the core's (as PyO3 reports them)
    for node in stub.body:
        if isinstance(node, ast.FunctionDef):
            fn = getattr(_core, node.name)
            params = [a.arg for a in node.args.args]
            assert params == list(inspect.signature(fn).parameters), node.name
            assert ast.get_docstring(node), node.name
    assert (PKG / "py.typed").exists()


# --- the extras ----------------------------------------------------------------
def test_the_dev_extra_holds_every_extra():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    dev = set(extras["dev"])
    for name, reqs in extras.items():
        if name == "opensim":  # installed apart by the Makefile, best effort (it may not install)
            continue
        assert set(reqs) <= dev, f"the dev extra lacks the {name!r} extra's {sorted(set(reqs) - dev)}"
    for tool in ("maturin", "pytest", "hypothesis", "ruff", "mypy"):
        assert any(re.split(r"[<>=!~\[; ]", r)[0] == tool for r in dev), tool
    for tool in ("ruff", "mypy"):  # pinned exactly: `make lint` gives the same verdict everywhere
        assert any(re.fullmatch(rf"{tool}==[0-9.]+", r) for r in dev), f"{tool} is not pinned with == in the dev extra"
    make = (ROOT / "Makefile").read_text()
    assert "pip install -q -r $(VENV)/dev-requirements.txt" in make
    assert not re.search(r"pip install[^\n]*\b(scipy|hypothesis|matplotlib|pytest)\b", make), "the Makefile re-lists packages"
    demo = make.split("$(VENV)/.deps-demo:")[1].split("\n\n")[0]
    assert "opensim" not in demo and "pytest" not in demo


def test_plain_pytest_runs_what_make_test_runs():
    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert ini["testpaths"] == ["tests", "README.md", "docs", "python/thelen"]
    assert "--doctest-modules" in ini["addopts"] and "--doctest-glob=*.md" in ini["addopts"]
    make = (ROOT / "Makefile").read_text()
    recipe = make.split("test-python: setup\n")[1].split("\n\n")[0]
    assert recipe.strip().endswith("pytest -q")


def test_the_cli_shows_the_tables_symbols_and_units():
    from thelen._text import SHORT as _SHORT  # the tables of thelen info

    for info in (FIELD_INFO, FIELD_INFO_OPENSIM4):
        for name, f in info.items():
            assert _SHORT[name] == (f.symbol, "deg" if f.unit == "rad" else f.unit)


def test_doctests_leave_out_a_module_whose_extra_is_missing(monkeypatch):
    import importlib.util
    import runpy

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name, *a))
    ignored = runpy.run_path(str(ROOT / "conftest.py"))["collect_ignore"]
    assert ignored == [str(Path("python", "thelen", "plot.py"))]  # the plot extra's module, and nothing else
