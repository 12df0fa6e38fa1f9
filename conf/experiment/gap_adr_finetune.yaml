# @package _global_
# Stage 2 of the two-stage protocol that gets the tolerance below 0.5 m here (experiments/results/README.md):
# stage 1 learns Gap-env at a fixed 0.5 m (`agent=ppo_fast adr=fixed budget=compare`, ~2.5M frames to 90 %);
# stage 2 forks its checkpoint and runs the tolerance ADR with a smaller learning rate and one ADR decision per
# 32,768 frames (at lr 2.5e-4 the ADR stalled near 0.27 m and the policy collapsed, at 1e-4 it reached 0.14 m and
# collapsed, at 5e-5 it reached 0.086 m at 7.8M frames; experiments/results/adr_pilots/, table2_ppo_fast/).
#   python -m wbc.run +experiment=gap_adr_finetune fork=<stage-1 run dir or checkpoint> hydra.run.dir=<dir>
defaults:
  - override /env: gap
  - override /agent: ppo_fast
  - override /adr: tolerance
  - override /budget: compare

agent:
  lr: 5.0e-5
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
