# @package _global_
# Gap-env with randomised tunnels under `protocol=learn`: the Gap-env protocol (learn_gap.yaml), evaluated on
# Gap-env-train and Gap-env-test like Table II's other rows.
defaults:
  - learn_gap
