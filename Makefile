# Two commands do all the set-up: `make reproduce` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= reproduce

.PHONY: reproduce test test-slow bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# The venv's own pip (Python >= 3.11 ships one that installs editable pyproject builds);
# no upgrade of pip and no check for a newer one on every fresh clone.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[test]"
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
