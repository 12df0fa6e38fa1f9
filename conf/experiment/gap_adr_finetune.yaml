# @package _global_
# Stage 2 of the two-stage protocol that takes Gap-env to 0.05 m (docs/training.md "To 0.05 m"): stage 1 learns at
# a fixed 0.5 m (`agent=ppo_fast adr=fixed budget=compare`); stage 2 forks its checkpoint and runs the tolerance ADR
# with a small learning rate, a small entropy bonus (with running reward normalisation the paper's coefficient
# weighs entropy ~10x more than in the paper, too jittery to hold a 5 cm sphere for 1 s) and one ADR decision per
# 32,768 frames (the reference's cadence at 2,048-frame batches). The pilots behind each value: experiments/LOG.md.
#   python -m wbc.run +experiment=gap_adr_finetune fork=<stage-1 run dir or checkpoint> hydra.run.dir=<dir>
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: gap
  - override /agent: ppo_fast
  - override /adr: tolerance
  - override /budget: compare

agent:
  lr: 5.0e-5
  entropy_coef: 5.0e-4
adr:
  update_every: 16
budget:
  frames: 20000000
resume: auto
logger:
  wandb: false
evaluation:
  envs: [gap, gap_test]
  tolerances: [0.5, 0.2, 0.1, 0.05]
