# PPO that learns Gap-env at laptop scale (issue 12; docs/training.md "What makes it learn"): the settings of
# Stable-Baselines3's PPO that took off on Gap-env here (running observation and reward normalisation, gamma 0.99,
# lambda 0.95, 10 epochs, constant lr, separate 64 x 64 tanh MLPs with orthogonal init). Epochs and minibatches
# apply where the budget leaves them null (budget=compare).
defaults:
  - ppo
  - _self_

name: ppo_fast
lr: 2.5e-4
lr_schedule: constant
gamma: 0.99
gae_lambda: 0.95
epochs: 10
minibatches: 4
net: mlp                  # paper (scan-block network, SPEC §7.1) | mlp (separate policy / value MLPs)
mlp_hidden: [64, 64]
init: orthogonal          # default (PyTorch's) | orthogonal (gain sqrt 2, policy out 0.01, value out 1)
obs_norm: running         # box (fixed bounds, the reference) | running (mean / std of every observation seen)
obs_clip: 10.0
reward_norm: running      # none (the reference) | running (divide by the std of the discounted return)
reward_clip: 10.0
# fp32: with 64 x 64 MLPs bf16 autocast buys nothing (2,990 vs 2,961 frames/s end to end, benchmarks.md) and
# `make learn-check` ended 2-3 points lower with it in both seeds tried (0.90 / 0.87 vs 0.92 / 0.90)
precision: fp32
