# wbc: set-up, tests, the main job and benchmarks. `make help` lists the targets.
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# pytest workers for `make test` (pytest-xdist): one per core, at most 8 (each imports torch and pybullet);
# TEST_WORKERS=0 runs the suite in this process; `--dist worksteal`: an idle worker takes tests queued on the other
# (the end-to-end runs are minutes long, and queued up front they leave one worker idle at the end)
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 1); echo $$(( n < 8 ? n : 8 )))

.PHONY: help install test test-all run train scripted bench time-to-result learn-check table1 table1-learn table2 table2-learn tables plots paper-protocol \
	paper-protocol-report clean

help:  ## list targets
	@grep -E '^[a-z0-9-]+:.*##' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  %-22s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install "$(TORCH)"
	$(PY) -m pip install -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)  ## create .venv and install the project (TORCH=... overrides the torch pin)

test: $(STAMP)  ## fast test suite (excludes `slow`), one pytest worker per core (TEST_WORKERS=0: one process)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist worksteal

test-all: $(STAMP)  ## every test, slow ones included
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist worksteal -m ""

run: $(STAMP)  ## main job on a small default: a smoke-budget PPO run (reward=clamp, env=gap), under 2 minutes
	$(PY) -m wbc.run reward=clamp env=gap budget=smoke

learn-check: $(STAMP)  ## the learner's regression test: learns a widened Gap-env in minutes or exits 1 (JSON last line)
	$(PY) experiments/learn_check.py

train: $(STAMP)  ## the learning protocol's full run (hours): `make train reward=baseline env=corridor`
	$(PY) -m wbc.run reward=$(or $(reward),clamp) env=$(or $(env),gap)

scripted: $(STAMP)  ## scripted controller, 100 episodes per env (the issue's solvability figures)
	$(PY) -m wbc.evaluate policy=scripted eval_env=gap tolerances=[0.05] episodes=100 out=outputs/scripted/eval-gap.json
	$(PY) -m wbc.evaluate policy=scripted eval_env=gap_test tolerances=[0.05] episodes=100 \
		out=outputs/scripted/eval-gap_test.json
	$(PY) -m wbc.evaluate policy=scripted eval_env=corridor tolerances=[0.1] episodes=100 \
		out=outputs/scripted/eval-corridor.json

time-to-result: $(STAMP)  ## minutes from scratch to Gap-env clamp at 0.05 m (2 seeds at once, one core each, ~1-2 h; nothing else running) + speed rows
	$(PY) -m pip install -q -e ".[sb3]"
	$(PY) experiments/bench/time_to_result.py --with-speed-rows --parallel 2

bench: $(STAMP)  ## env and training throughput benchmarks (print tables, write experiments/bench/*.json)
	$(PY) experiments/bench/env_step.py
	$(PY) experiments/bench/train_throughput.py

# ---- paper tables: `make table2 budget=smoke|laptop|paper` (sweep -> evaluation -> tables + figures)
budget ?= smoke
EVAL_EPISODES_smoke = 4
EVAL_EPISODES_laptop = 50
EVAL_EPISODES_paper = 100
RESULTS ?= experiments/results
# How each budget's sweep uses the machine: on 2 cores two jobs of 1 x 16 sims side by side (joblib) train ~1.6x
# more frames per hour than one job of 2 x 8 at a time (experiments/LOG.md); paper: set a launcher.
SWEEP_ARGS_smoke =
SWEEP_ARGS_laptop = hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.num_workers=1 budget.sims_per_worker=16 budget.learner_threads=1
SWEEP_ARGS_paper =
SWEEP_ARGS ?= $(SWEEP_ARGS_$(budget))
SWEEP1 = multirun/table1_corridor/$(budget)
SWEEP2 = multirun/table2_gap/$(budget)

table1: $(STAMP)  ## Table I sweep (Corridor-env, both rewards x 2 seeds), evaluation, table and figures
	$(PY) -m wbc.run +experiment=table1_corridor budget=$(budget) progress=false $(SWEEP_ARGS)
	$(PY) -m wbc.evaluate policy=scripted eval_env=corridor tolerances=[0.5,0.2,0.1,0.07] \
		episodes=$(EVAL_EPISODES_$(budget)) out=$(SWEEP1)/scripted/eval-corridor.json
	$(PY) experiments/tables.py table1 $(SWEEP1) --out $(RESULTS)
	$(PY) experiments/plots.py $(SWEEP1) --out $(RESULTS) --name table1_$(budget)

table2: $(STAMP)  ## Table II sweep (Gap-env-train, both rewards x 2 seeds), evaluation on train and test, table, figures
	$(PY) -m wbc.run +experiment=table2_gap budget=$(budget) progress=false $(SWEEP_ARGS)
	$(PY) -m wbc.evaluate policy=scripted eval_env=gap tolerances=[0.05] episodes=$(EVAL_EPISODES_$(budget)) \
		out=$(SWEEP2)/scripted/eval-gap.json
	$(PY) -m wbc.evaluate policy=scripted eval_env=gap_test tolerances=[0.05] episodes=$(EVAL_EPISODES_$(budget)) \
		out=$(SWEEP2)/scripted/eval-gap_test.json
	$(PY) experiments/tables.py table2 $(SWEEP2) --out $(RESULTS)
	$(PY) experiments/plots.py $(SWEEP2) --out $(RESULTS) --name table2_$(budget)

# ---- Table I under protocol=learn (issue 22): clamp with the self-collision floor (conf/experiment/table1_floor.yaml)
# and the baseline (table1_learn.yaml), 3 seeds each, 12.3M frames per run, one run per core; ~5-8 h per run on
# 2 cores, resumable (rerun the target: resume=auto). Each run evaluates itself at the end (100 episodes per cell).
T1 = $(RESULTS)/table1_floor $(RESULTS)/table1_learn
T1_ARGS ?= hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1 progress=false

table1-learn: $(STAMP)  ## Table I with the agent that learns Corridor-env (days on 2 cores, resumable), table, figures
	$(PY) -m wbc.run +experiment=table1_floor $(T1_ARGS)
	$(PY) -m wbc.run +experiment=table1_learn hydra.sweeper.params.reward=baseline $(T1_ARGS)
	test -f $(RESULTS)/table1_floor/scripted/eval-corridor.json || $(PY) -m wbc.evaluate policy=scripted \
		eval_env=corridor tolerances=[0.5,0.2,0.1,0.07] episodes=100 out=$(RESULTS)/table1_floor/scripted/eval-corridor.json
	$(PY) experiments/tables.py table1 $(T1) --out $(RESULTS) --name table1_learn --label '{reward} (learn, {frames_m})'
	$(PY) experiments/plots.py $(T1) --out $(RESULTS) --name table1_learn_floor --paper-marks

# ---- Table II under protocol=learn (issue 24): the headline command for both rewards x 3 seeds at equal frames (the
# protocol's 12M cap; conf/experiment/table2_learn.yaml), one run per core, hours per run, resumable (rerun the
# target). Each run evaluates itself at the end (200 episodes per cell); the scripted row is added once.
T2 = $(RESULTS)/table2_learn

table2-learn: $(STAMP)  ## Table II with the agent that learns Gap-env (hours per run on 2 cores, resumable), table
	$(PY) -m wbc.run +experiment=table2_learn $(T1_ARGS)
	@for e in gap gap_test; do test -f $(T2)/scripted/eval-$$e.json || $(PY) -m wbc.evaluate policy=scripted \
		eval_env=$$e tolerances=[0.05] episodes=100 out=$(T2)/scripted/eval-$$e.json || exit 1; done
	$(PY) experiments/tables.py table2 $(T2) --out $(RESULTS) --name table2_learn --label '{reward} (learn, {frames_m})'

# ---- issue 11: the paper's protocol at its frame count (Gap-env, 30M frames, tolerance ADR only; hours, resumable).
# `make paper-protocol reward=baseline` starts or continues (resume=auto) that reward's run in $(PP)/<reward>-s0 and
# evaluates it at the end; `make paper-protocol-report` builds Table II, Fig. 6 and the segments table from whatever
# is there, adding the scripted controller's row once.
PP ?= $(RESULTS)/paper_protocol

paper-protocol: $(STAMP)  ## the paper-protocol run of one reward: `make paper-protocol reward=clamp|baseline` (hours)
	@test -n "$(reward)" || { echo "make paper-protocol: name the run's reward: reward=clamp or reward=baseline"; exit 2; }
	$(PY) -m wbc.run +experiment=paper_protocol_gap reward=$(reward) seed=0 progress=false budget.learner_threads=2 \
		hydra.run.dir=$(PP)/$(reward)-s0

paper-protocol-report: $(STAMP)  ## Table II, Fig. 6, diagnostics, segments, per-3M, evaluation and resume tables of the paper-protocol runs
	@for e in gap gap_test; do test -f $(PP)/scripted/eval-$$e.json || $(PY) -m wbc.evaluate policy=scripted \
		eval_env=$$e tolerances=[0.05] episodes=100 out=$(PP)/scripted/eval-$$e.json || exit 1; done
	$(PY) experiments/tables.py table2 $(PP) --out $(RESULTS) --label '{reward} (paper protocol, {frames_m})'
	$(PY) experiments/tables.py segments $(PP) --out $(RESULTS)
	$(PY) experiments/tables.py windows $(PP) --out $(RESULTS)
	$(PY) experiments/tables.py evals $(PP) --out $(RESULTS)
	$(PY) experiments/tables.py resumes $(PP) --out $(RESULTS)
	$(PY) experiments/plots.py $(PP) --out $(RESULTS) --name paper_protocol --paper-marks --diagnostics

tables: table1 table2  ## both tables

plots: $(STAMP)  ## figures from whatever sweeps exist for this budget
	$(PY) experiments/plots.py $(wildcard $(SWEEP1) $(SWEEP2)) --out $(RESULTS) --name $(budget)

clean:  ## remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache *.egg-info
