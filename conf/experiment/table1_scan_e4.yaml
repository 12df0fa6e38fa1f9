# @package _global_
# `+experiment=table1_scan` with 4 PPO epochs per batch instead of the preset's 10. With the scan-block network the
# preset's 10 epochs x 4 minibatches at lr 2.5e-4 moved the policy 5-8x further per batch than with the 64 x 64 MLPs
# (approximate KL 0.04-0.11 and clip fraction 0.3-0.45, against 0.007-0.014 and 0.10-0.22), and table1_scan/clamp-s0's
# training success fell from 46 % to 14 % per 0.25M frames between 2.0M and 3.0M frames; 4 epochs also cost ~40 % of
# the learner's time. docs/training.md "Corridor-env" has the comparison.
#   python -m wbc.run +experiment=table1_scan_e4 [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
defaults:
  - table1_scan
  - override /protocol: learn
  - _self_

agent:
  epochs: 4

hydra:
  sweep:
    dir: experiments/results/table1_scan_e4
