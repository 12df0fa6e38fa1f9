# wbc: set-up, tests, the main job and benchmarks. `make help` lists the targets.
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: help install test test-all run scripted bench clean

help:  ## list targets
	@grep -E '^[a-z-]+:.*##' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-10s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install "$(TORCH)"
	$(PY) -m pip install -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)  ## create .venv and install the project (TORCH=... overrides the torch pin)

test: $(STAMP)  ## fast test suite (excludes `slow`)
	$(PY) -m pytest -q

test-all: $(STAMP)  ## every test, slow ones included
	$(PY) -m pytest -q -m ""

run: $(STAMP)  ## main job on a small default: scripted whole-body controller on Gap-env (train and test)
	$(PY) -m wbc.controllers.scripted --env wbc/Gap-v0 --episodes 20 --tolerance 0.05 --seed 0
	$(PY) -m wbc.controllers.scripted --env wbc/GapTest-v0 --episodes 20 --tolerance 0.05 --seed 0

scripted: $(STAMP)  ## scripted controller, 100 episodes per env (the issue's solvability figures)
	$(PY) -m wbc.controllers.scripted --env wbc/Gap-v0 --episodes 100 --tolerance 0.05 --seed 0
	$(PY) -m wbc.controllers.scripted --env wbc/GapTest-v0 --episodes 100 --tolerance 0.05 --seed 0
	$(PY) -m wbc.controllers.scripted --env wbc/Corridor-v0 --episodes 100 --tolerance 0.1 --seed 0

bench: $(STAMP)  ## env throughput benchmark (prints a table, writes experiments/bench/env_step.json)
	$(PY) experiments/bench/env_step.py

clean:  ## remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache *.egg-info
