# wbc: every target sets up .venv (and installs the project) on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: help setup test lint compare bench instructions sensitivity sweep tune clean

help:
	@echo "make compare      run every backend on the shipped scenarios -> reports/compare/"
	@echo "                  (with videos; NO_VIDEO=1 skips them, JOBS=2 runs two at once)"
	@echo "make test         run the test suite"
	@echo "make sensitivity  CoP sensitivity analysis -> reports/sensitivity/"
	@echo "make sweep        small push sweep on Dask (resumable) -> reports/sweep/"
	@echo "make tune         the fair tuning protocol -> reports/tune/"
	@echo "make bench        per-step cost of every backend -> reports/bench/"
	@echo "make instructions instructions per step (callgrind; needs valgrind) -> reports/bench/"
	@echo "make lint         ruff (lint and format) and mypy"

# The example backend plug-in too: the suite runs it through `wbc compare`.
EXAMPLE_PLUGIN := examples/wbc-example-backend

$(STAMP): pyproject.toml $(EXAMPLE_PLUGIN)/pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/python -m pip install --quiet --no-deps -e $(EXAMPLE_PLUGIN)
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

LINTED := wbc benchmarks tests examples

lint: $(STAMP)
	$(BIN)/ruff check $(LINTED)
	$(BIN)/ruff format --check $(LINTED)
	$(BIN)/mypy

SCENARIOS := $(sort $(wildcard scenarios/*.yaml))
# Runs at once (make compare JOBS=2): the same results; per-step times then share the cores.
JOBS ?= 1
# make compare NO_VIDEO=1: no videos of the runs (docs/report.md)
NO_VIDEO ?=

compare: $(STAMP)
	$(BIN)/wbc compare $(SCENARIOS) --out reports/compare --jobs $(JOBS) $(if $(NO_VIDEO),--no-video)

PEER_VENV := .venv-placo

bench: $(STAMP)
	$(BIN)/python -m benchmarks --out reports/bench --peer-venv $(PEER_VENV)

instructions: $(STAMP)
	$(BIN)/python -m benchmarks.callgrind --out reports/bench --peer-venv $(PEER_VENV)

sensitivity: $(STAMP)
	$(BIN)/wbc sensitivity --out reports/sensitivity

# Workers of the local Dask cluster (default: the cores); SCHEDULER=tcp://host:8786 for a cluster.
SWEEP_WHERE = $(if $(SCHEDULER),--scheduler $(SCHEDULER),$(if $(WORKERS),--workers $(WORKERS)))

sweep: $(STAMP)
	$(BIN)/wbc sweep sweeps/default.yaml --out reports/sweep $(SWEEP_WHERE)

tune: $(STAMP)
	$(BIN)/wbc sweep sweeps/tune.yaml --out reports/tune $(SWEEP_WHERE)

clean:
	rm -rf $(VENV) $(PEER_VENV) build *.egg-info
