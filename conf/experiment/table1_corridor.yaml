# @package _global_
# Table I: train on Corridor-env, evaluate at fixed tolerances 0.5 / 0.2 / 0.1 / 0.07 m; both rewards x seeds.
#   python -m wbc.run +experiment=table1_corridor budget=smoke|laptop|paper [launcher=...]
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: corridor

resume: auto              # a re-launched sweep continues unfinished runs and skips finished ones

evaluation:
  envs: [corridor]
  tolerances: [0.5, 0.2, 0.1, 0.07]

logger:
  group: table1_corridor-${budget.name}

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1
  sweep:
    dir: multirun/table1_corridor/${budget.name}
    subdir: ${reward.name}-s${seed}
