# safetouch — every target creates .venv from the pinned lock if it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench
# franky-sim (the Franka simulator of tests/hardware) brings its own MuJoCo: its own venv.
FRANKY_VENV := .venv-franky
FRANKY_STAMP := $(FRANKY_VENV)/.installed
export MUJOCO_GL ?= egl
# Python trees that lint and format cover (only those that exist).
PY_TREES := $(wildcard src tests benchmarks examples firmware)

.PHONY: demo test lint bench format clean franky

$(STAMP): requirements/dev.txt requirements/runtime.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements/dev.txt
	$(BIN)/pip install --quiet --disable-pip-version-check --no-deps -e .
	@touch $(STAMP)

$(BENCH_STAMP): $(STAMP) requirements/bench.txt
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements/bench.txt
	@touch $(BENCH_STAMP)

$(FRANKY_STAMP): requirements/franky-sim.txt
	@test -x $(FRANKY_VENV)/bin/python || $(PYTHON) -m venv $(FRANKY_VENV)
	$(FRANKY_VENV)/bin/pip install --quiet --disable-pip-version-check -r requirements/franky-sim.txt
	@touch $(FRANKY_STAMP)

## franky: the franky-sim venv the Franka tests start their simulator from (tests/hardware)
franky: $(FRANKY_STAMP)

## demo: the main job — CORA's model and exports, then the paper's fig. 8 experiment
## (and its no-human baseline) in MuJoCo, with metrics, plots, storyboard and animation
demo: $(STAMP)
	$(BIN)/safetouch demo --out out
	$(BIN)/safetouch run fig8 fig8-no-human --out out

## test: the whole test suite, examples and the clean-venv wheel test included, on one
## worker more than cores (pytest-xdist; the extra one fills the cores while the real-time
## tests wait; SAFETOUCH_SKIP_PACKAGING=1 skips the wheel test; docs/development.md)
TEST_WORKERS ?= $(shell echo $$(( $$(nproc 2>/dev/null || echo 1) + 1 )))
test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist worksteal

## lint: ruff (lint + format check) and mypy on src/
lint: $(STAMP)
	$(BIN)/ruff check $(PY_TREES)
	$(BIN)/ruff format --check $(PY_TREES)
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff format $(PY_TREES)
	$(BIN)/ruff check --fix $(PY_TREES)

## bench: speed against the libraries a user would pick instead (long; not in CI)
bench: $(BENCH_STAMP) $(FRANKY_STAMP)
	$(BIN)/python benchmarks/run.py $(ARGS)

clean:
	rm -rf $(VENV) $(FRANKY_VENV) out .pytest_cache .mypy_cache .ruff_cache .hypothesis
