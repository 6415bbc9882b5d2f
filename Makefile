# thelen: two commands for a newcomer.
#   make demo   sets everything up (a virtual environment in .venv, the Rust
#               core built in release mode) and simulates the bundled default muscle
#   make test   sets everything up and runs every test: cargo test, pytest, doctests
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
SOURCES := $(shell find crates python -name '*.rs' -o -name '*.py' -o -name Cargo.toml) pyproject.toml Cargo.toml

.PHONY: setup demo test test-rust test-python bench clean

setup: $(VENV)/.built

$(VENV)/.deps:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.7,<2" numpy click matplotlib pytest scipy hypothesis jax diffrax
	@$(PY) -m pip install -q "opensim==4.6" || echo "note: opensim 4.6 is not installable here; the OpenSim comparison tests will skip"
	touch $@

$(VENV)/.built: $(VENV)/.deps $(SOURCES)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH maturin develop --release -q
	touch $@

demo: setup
	$(VENV)/bin/thelen demo

test: test-rust test-python

test-rust:
	cargo test --release --workspace --exclude thelen-py

test-python: setup
	@$(PY) -c "import hypothesis" 2>/dev/null || $(PY) -m pip install -q hypothesis
	$(PY) -m pytest tests README.md python/thelen --doctest-glob='README.md' --doctest-modules -q

bench: setup
	@$(PY) -m pip install -q "opensim==4.6" || echo "note: without opensim 4.6 the OpenSim columns are skipped"
	$(PY) benchmarks/bench_evaluate.py --rust
	$(PY) benchmarks/bench_simulate.py
	$(PY) benchmarks/bench_opensim4.py
	$(PY) benchmarks/bench_jax.py

clean:
	rm -rf $(VENV) target
