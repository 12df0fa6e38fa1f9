# @package _global_
# Table II: train on Gap-env-train, evaluate at 0.05 m on Gap-env-train and Gap-env-test; both rewards x seeds.
#   python -m wbc.run +experiment=table2_gap budget=smoke|laptop|paper [launcher=...]
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: gap

resume: auto              # a re-launched sweep continues unfinished runs and skips finished ones

evaluation:
  envs: [gap, gap_test]
  tolerances: [0.05]

logger:
  group: table2_gap-${budget.name}

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1
  sweep:
    dir: multirun/table2_gap/${budget.name}
    subdir: ${reward.name}-s${seed}
