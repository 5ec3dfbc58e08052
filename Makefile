# Two commands do all the set-up: `make reproduce` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= reproduce

.PHONY: reproduce test test-slow bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/forcekit reproduce --out $(OUT) --overwrite

test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -m "not slow" -q -n auto

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow -q -n auto

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulator.py
	$(BIN)/python benchmarks/bench_identification.py
	$(BIN)/python benchmarks/bench_io.py
	$(BIN)/python benchmarks/bench_certify.py
	$(BIN)/python benchmarks/bench_runtime.py
	$(BIN)/python benchmarks/bench_cli.py
	$(BIN)/python benchmarks/bench_spine.py
	$(BIN)/python benchmarks/bench_safe_gains.py
	$(BIN)/python benchmarks/bench_network.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
