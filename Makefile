# make test   : create .venv if missing, install the project with its test extras, run the suite.
# make bench  : run the benchmarks (prints tables, writes benchmarks/results/*.json).
# make golden : regenerate the committed golden vector sets on purpose.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test test-fast bench golden setup clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# pytest exit 5 (no test collected) is a failure too.
test: $(STAMP)
	@OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -n 2 -q --durations=30 tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; exit $$rc

test-fast: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q -m "not slow" tests

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

golden: $(STAMP)
	$(BIN)/visinav vectors golden --regenerate

clean:
	rm -rf $(VENV) build *.egg-info
