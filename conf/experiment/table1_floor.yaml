# @package _global_
# `+experiment=table1_learn`'s clamp rows with the clamp extended to the arm's self-collision region
# (`reward.self_collision_floor=true`, beyond the paper; docs/world.md "Joint limits"), so that its runs compare
# with table1_learn's clamp runs at equal frames. Only clamp: the floor is part of the clamp (the baseline has none).
#   python -m wbc.run +experiment=table1_floor [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py frames_to experiments/results/table1_learn experiments/results/table1_floor
defaults:
  - table1_learn
  - override /protocol: learn
  - _self_

reward:
  self_collision_floor: true

hydra:
  sweeper:
    params:
      reward: clamp
  sweep:
    dir: experiments/results/table1_floor
