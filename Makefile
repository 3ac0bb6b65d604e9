# evpipe: `make run` and `make test` each set everything up on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# What the test suite exercises: the scale-out extras and the docs too, so CI runs their tests.
EXTRAS := dev,dask,postgres,joblib,slurm,peers,docs

.PHONY: install run test test-fast bench lint docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

# Install, then compile the simulation kernels for this machine: the first run starts warm.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[$(EXTRAS)]'
	$(BIN)/python -m evpipe.warm
	touch $(STAMP)

install: $(STAMP)

run: install
	$(BIN)/evpipe +experiment=nedc_pareto

test: install
	$(BIN)/python -m pytest -q

test-fast: install  # the development tier: everything but the tests marked slow
	$(BIN)/python -m pytest -q -m "not slow"

bench: install
	$(BIN)/python benchmarks/run_all.py

lint: install
	$(BIN)/ruff check evpipe tests benchmarks

docs: install  # the documentation site, built into site/
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf runs/* reports/* site/ .pytest_cache
