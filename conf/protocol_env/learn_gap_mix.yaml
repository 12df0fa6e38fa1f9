# @package _global_
# Gap-env's randomised-and-train mixture under `protocol=learn`: the Gap-env protocol (learn_gap.yaml), evaluated on
# Gap-env-train and Gap-env-test like Table II's other rows.
defaults:
  - learn_gap
