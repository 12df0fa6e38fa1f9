# @package _global_
# Issue 11: the paper's own protocol at the paper's frame count on this CPU. The paper's PPO and network
# (`agent=ppo`), its reward weights, the tolerance ADR from the start (no start curriculum, no fixed-tolerance
# stage), 30M frames with 16 sims, the ADR deciding once per 32,768 frames (the reference's cadence), and the
# learner split of `budget=paper_cpu`. Resumable: re-running the same command continues from checkpoints/latest.pt.
#   python -m wbc.run +experiment=paper_protocol_gap reward=clamp|baseline seed=0 hydra.run.dir=<dir>
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: gap
  - override /agent: ppo
  - override /adr: tolerance
  - override /start: none
  - override /budget: paper_cpu

adr:
  update_every: 16
resume: auto
checkpoint_every: 50       # numbered checkpoints every 50 iterations (~100k frames); latest.pt every iteration
checkpoint_keep: 5
logger:
  wandb: false
evaluation:
  envs: [gap, gap_test]
  tolerances: [0.5, 0.2, 0.1, 0.05]
