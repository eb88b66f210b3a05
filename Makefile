# fditk: `make demo` and `make test` set up .venv on first use, then run.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast bench fmus docs-figures clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) examples/demo.py out/demo

test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist worksteal --durations=20 tests

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow" -n auto --dist worksteal tests

docs-figures: $(STAMP)
	$(PY) docs/figures.py

bench: $(STAMP)
	$(PY) benchmarks/bench_residual.py
	$(PY) benchmarks/bench_diagnosis.py
	$(PY) benchmarks/bench_fdi.py
	$(PY) benchmarks/bench_bank.py

fmus: $(STAMP)
	$(PY) fmu/export_all.py fmu/build --force

clean:
	rm -rf out examples/out .pytest_cache
