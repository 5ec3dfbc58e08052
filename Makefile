# Two commands do all the set-up: `make reproduce` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= reproduce

.PHONY: reproduce test test-slow bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# uv installs the same packages as pip (the same lower bounds, the same index) in seconds
# rather than a minute; if uv cannot be had, the venv's own pip does it alone (Python >= 3.11
# ships one that installs editable pyproject builds).
# uv writes no bytecode at install (compiling all of site-packages costs about 40 s of CPU);
# Python writes it as each module is first imported, for the few hundred the tests use.  An
# environment that sets PYTHONDONTWRITEBYTECODE would make every process (each test worker,
# each `forcekit` subprocess) compile its imports from source again, so it is unset here.
unexport PYTHONDONTWRITEBYTECODE
PIP := $(BIN)/python -m pip install --quiet --disable-pip-version-check
$(STAMP): pyproject.toml | $(BIN)/python
	( $(PIP) uv && $(BIN)/python -m uv pip install --quiet --python $(BIN)/python -e ".[test]" ) \
	  || $(PIP) -e ".[test]"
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
