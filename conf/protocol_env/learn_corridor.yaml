# @package _global_
# Corridor-env under `protocol=learn` (docs/training.md "Corridor-env needs the scan-block network"): the preset with
# the paper's scan-block network, entropy coefficient 5e-4, 4 epochs at lr 1e-4 (the preset's 10 at 2.5e-4 moved
# the scan network 5-8x further per batch than the MLPs and collapsed two of three runs; "Corridor-env" there),
# each action held for 4 simulator steps (beyond the paper), the tolerance ADR from the paper's spawn deciding every
# 32,768 frames; evaluated at Table I's tolerances.
agent:
  net: paper
  entropy_coef: 5.0e-4
  epochs: 4
  lr: 1.0e-4
env:
  action_repeat: 4
adr:
  update_every: 16
evaluation:
  envs: [corridor]
  tolerances: [0.5, 0.2, 0.1, 0.07]
