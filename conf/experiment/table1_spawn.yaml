# @package _global_
# `+experiment=table1_floor` with Kindle et al.'s spawn-distance ADR before the tolerance ADR
# (`curriculum=spawn_distance`: the spawn range along the corridor grows 2 -> 8 m in 10 levels, then the tolerance
# shrinks 0.5 -> 0.05 m); compared with table1_floor's runs of the same seed at equal frames (issue 22 item 2).
#   python -m wbc.run +experiment=table1_spawn [seed=0] [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py frames_to experiments/results/table1_floor experiments/results/table1_spawn
defaults:
  - table1_floor
  - override /curriculum: spawn_distance
  - override /protocol: learn
  - _self_

hydra:
  sweep:
    dir: experiments/results/table1_spawn
