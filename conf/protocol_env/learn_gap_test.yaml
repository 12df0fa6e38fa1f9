# @package _global_
# Training on Gap-env-test (not the paper's protocol, which only evaluates there) under `protocol=learn`: as Gap-env.
defaults:
  - learn_gap
