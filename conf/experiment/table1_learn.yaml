# @package _global_
# Table I under the learning protocol (`protocol=learn`, conf/protocol_env/learn_corridor.yaml): Corridor-env from
# the paper's spawn, tolerance ADR 0.5 -> 0.05 m (one decision per 32,768 frames), `agent=ppo_fast` with the
# scan-block network at 4 epochs and lr 1e-4, entropy coefficient 5e-4, actions held 4 steps; both rewards x 3
# seeds, 12,288,000 frames each (6,000 iterations: a fifth of the paper's 60M, what a 2-core machine trains in
# ~5-8 h per run; table1_floor/clamp-s0's ADR reached 0.05 m at 11.96M), each run evaluated from the paper's
# spawn at the Table I tolerances, 100 episodes per cell. Runs resume where they stopped (resume=auto).
# Table I's published rows are `make table1-learn`: this file's baseline and table1_floor.yaml's clamp.
#   python -m wbc.run +experiment=table1_learn [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 experiments/results/table1_learn --label '{reward} (learn)'
defaults:
  - override /env: corridor
  - override /protocol: learn

resume: auto
budget:
  frames: 12288000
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
