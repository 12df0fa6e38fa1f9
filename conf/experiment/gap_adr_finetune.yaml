# @package _global_
# Stage 2 of the two-stage protocol that gets the tolerance below 0.5 m here (experiments/results/README.md):
# stage 1 learns Gap-env at a fixed 0.5 m (`agent=ppo_fast adr=fixed budget=compare`, ~2.5M frames to 90 %);
# stage 2 forks its checkpoint and runs the tolerance ADR with a smaller learning rate and one ADR decision per
# 32,768 frames (at lr 2.5e-4 the ADR stalled near 0.27 m and the policy collapsed, at 1e-4 it reached 0.14 m and
# collapsed, at 5e-5 it reached 0.086 m at 7.8M frames and stalled there; the same run forked with the entropy
# coefficient cut from the paper's 0.00376 to 5e-4 went 0.086 -> 0.05 m in 0.8M frames: with running reward
# normalisation the returns are ~10x smaller than the reference's raw ones, so the paper's coefficient weighs the
# entropy ~10x more, and a sampled policy that random is too jittery to hold the EE within 5 cm for 1 s).
#   python -m wbc.run +experiment=gap_adr_finetune fork=<stage-1 run dir or checkpoint> hydra.run.dir=<dir>
defaults:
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
