# Gap-env-test (SPEC §5.4 proposal): tunnel width, length and goal placement randomised per episode.
defaults:
  - gap
  - _self_

name: gap_test
id: wbc/GapTest-v0
