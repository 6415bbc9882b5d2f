# thelen: two commands for a newcomer.
#   make demo   sets up what the demo needs (a virtual environment in .venv with
#               maturin, numpy and click; the Rust core built in release mode)
#               and simulates the bundled default muscle
#   make test   sets everything up (also the `dev` extra of pyproject.toml and,
#               where it installs, opensim 4.6) and runs every test: cargo test,
#               then plain pytest (the tests, the examples of the README and of
#               docs/*.md, the doctests: pyproject.toml [tool.pytest.ini_options]),
#               then `make lint`
#   make fuzz   the long fuzz run (tests/fuzz/run.py, docs/reliability.md):
#               FUZZ_SECONDS (default 600; 3600 for an hour) of random inputs to
#               every public function and the CLI, FUZZ_WORKERS processes, a
#               watchdog for hangs; prints the counts and any finding
#   make lint   ruff and mypy (pinned in the `dev` extra; configured in
#               pyproject.toml [tool.ruff], [tool.mypy])
#   make wheel  a binary wheel and the sdist in dist/ (docs/development.md)
#   make wheel-check  the wheel installed in a fresh virtual environment with
#               no cargo and no C compiler on its PATH: the demo, the
#               quickstart and a bundled trial run from it (.ci/wheel-check)
#   make docs   the documentation site in site/ (mkdocs.yml; its figures made
#               by docs/make_figures.py), warnings as errors
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
SOURCES := $(shell find crates python -name '*.rs' -o -name '*.py' -o -name '*.pyi' -o -name Cargo.toml) pyproject.toml Cargo.toml
# the packages of an extra of pyproject.toml, one a line (the one list of them)
EXTRA = $(PY) -c 'import sys, tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"][sys.argv[1]]))'

.PHONY: setup demo test test-rust test-python lint fuzz bench clean wheel wheel-check docs

setup: $(VENV)/.built $(VENV)/.deps-test

# the demo's needs only: the build tool and the package's own dependencies
$(VENV)/.deps-demo:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.7,<2" numpy click
	touch $@

# the tests' needs: the `dev` extra (all at once; if that fails, each alone,
# so that only what cannot be installed here is missing and its tests skip),
# then opensim 4.6, best effort (a 70 MB wheel that may not install)
$(VENV)/.deps-test: $(VENV)/.deps-demo pyproject.toml
	$(EXTRA) dev > $(VENV)/dev-requirements.txt
	$(PY) -m pip install -q -r $(VENV)/dev-requirements.txt || \
	  while read -r req; do \
	    $(PY) -m pip install -q "$$req" || echo "note: $$req is not installable here; the tests that need it will skip"; \
	  done < $(VENV)/dev-requirements.txt
	@$(PY) -m pip install -q "opensim==4.6" || echo "note: opensim 4.6 is not installable here; the OpenSim comparison tests will skip"
	touch $@

$(VENV)/.built: $(VENV)/.deps-demo $(SOURCES)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH maturin develop --release -q
	touch $@

demo: $(VENV)/.built
	$(VENV)/bin/thelen demo

test: test-rust test-python lint

test-rust:
	cargo test --release --workspace --exclude thelen-py

test-python: setup
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH pytest -q

FUZZ_SECONDS ?= 600
FUZZ_WORKERS ?= 1
fuzz: setup
	$(PY) tests/fuzz/run.py --seconds $(FUZZ_SECONDS) --workers $(FUZZ_WORKERS)

# both linters run (so that one run shows every finding), then it fails if
# either did; examples/ is checked once it exists
LINT_PATHS := python tests benchmarks docs/make_figures.py docs/make_parameters.py docs/griffe_docstrings.py docs/hooks.py $(wildcard examples)
lint: $(VENV)/.deps-test
	@rc=0; \
	echo "ruff check $(LINT_PATHS)"; $(VENV)/bin/ruff check $(LINT_PATHS) || rc=1; \
	echo "mypy (pyproject.toml [tool.mypy] files)"; $(VENV)/bin/mypy || rc=1; \
	exit $$rc

bench: setup
	$(PY) benchmarks/bench_evaluate.py --rust
	$(PY) benchmarks/bench_simulate.py
	$(PY) benchmarks/bench_opensim4.py
	$(PY) benchmarks/bench_calls.py
	$(PY) benchmarks/bench_trial.py
	$(PY) benchmarks/bench_user.py
	$(PY) benchmarks/bench_jax.py
	$(PY) benchmarks/bench_fit.py --repeat 2
	$(PY) benchmarks/bench_sweep.py

# release profile, abi3 (CPython >= 3.11: one wheel serves every version); on
# Linux linked by zig (the `ziglang` package of the `dev` extra) against glibc
# 2.17, so that the tag is manylinux2014 whatever this machine's glibc is
# (linked natively the wheel needs the build machine's glibc: here 2.34). The
# sdist is built first and the wheel from it, so a wheel proves the sdist whole.
ifeq ($(shell uname -s),Linux)
WHEEL_FLAGS := --zig --compatibility manylinux2014
endif
wheel: $(VENV)/.deps-test
	rm -rf dist
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH maturin build --release --sdist $(WHEEL_FLAGS) -o dist

wheel-check: wheel
	PYTHON=$(PYTHON) bash .ci/wheel-check dist

# the figures first (docs/make_figures.py writes docs/img/*.png, not committed),
# then the site; --strict: any warning (a broken link, a missing page or
# figure, a docstring mkdocstrings cannot read) fails the build
docs: $(VENV)/.built $(VENV)/.deps-test
	$(PY) docs/make_figures.py docs/img
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict -q

clean:
	rm -rf $(VENV) target dist site docs/img
