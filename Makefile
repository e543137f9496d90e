# One-command set-up: `make run` (install + run the main job on the default world) and
# `make test` (install + run the tests). Both create .venv with pip if it is missing.
# `make bench`: a short pass of the MPPI and perception benchmarks (benchmarks/, each has --help).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: install run test test-all lint bench clean

$(BIN)/chungus-bullet: pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

install: $(BIN)/chungus-bullet

lint: install
	$(BIN)/ruff check .

run: install
	$(BIN)/chungus-bullet run

test: install
	$(BIN)/python -m pytest -q -m "not slow"

test-all: install
	$(BIN)/pip install -q -e '.[test,rl]'
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/bench_mppi.py --solves 50
	$(BIN)/python benchmarks/bench_perception.py --repeats 3 --worlds none --deferred-frames 1 --no-alternatives --no-training

clean:
	rm -rf $(VENV) build *.egg-info
