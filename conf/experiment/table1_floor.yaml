# @package _global_
# Table I's clamp rows under the learning protocol with the clamp extended to the arm's self-collision region
# (`reward.self_collision_floor=true`, beyond the paper; docs/world.md "Self-collisions"): otherwise exactly
# `+experiment=table1_learn` (Corridor-env from the paper's spawn, tolerance ADR 0.5 -> 0.05 m, the scan-block
# network at 4 epochs and lr 1e-4), so that its runs compare with table1_learn's clamp runs at equal frames.
# Only clamp: the floor is part of the clamp (the baseline has no clamp to extend).
#   python -m wbc.run +experiment=table1_floor [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 experiments/results/table1_floor --label '{reward} (learn, floor)'
defaults:
  - override /env: corridor
  - override /protocol: learn

resume: auto
reward:
  self_collision_floor: true
logger:
  wandb: false

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: clamp
      seed: 0,1,2
  sweep:
    dir: experiments/results/table1_floor
    subdir: ${reward.name}-s${seed}
