# @package _global_
# Table I under the learning protocol (`protocol=learn`, conf/protocol_env/learn_corridor.yaml): Corridor-env from
# the paper's spawn, tolerance ADR 0.5 -> 0.05 m (one decision per 32,768 frames), `agent=ppo_fast` with the
# scan-block network at 4 epochs and lr 1e-4, entropy coefficient 5e-4, actions held 4 steps; both rewards x 3
# seeds up to budget=learn's 30M frames, each run evaluated from the paper's spawn at the Table I tolerances, 100
# episodes per cell. Runs resume where they stopped (resume=auto).
#   python -m wbc.run +experiment=table1_learn [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 experiments/results/table1_learn --label '{reward} (learn)'
defaults:
  - override /env: corridor
  - override /protocol: learn

resume: auto
logger:
  wandb: false

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1,2
  sweep:
    dir: experiments/results/table1_learn
    subdir: ${reward.name}-s${seed}
