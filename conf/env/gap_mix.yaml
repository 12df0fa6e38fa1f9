# Randomised tunnels mixed with Gap-env-train's (beyond the paper; issue 24 item 4): each layout is Gap-env-train's
# tunnel and goal rule with probability `scene.train_layout_prob`, else drawn from env=gap_random's ranges (which
# contain Gap-env-test's). Training on gap_random alone lost Gap-env-train's deep goals (docs/training.md "Where
# Gap-env-test fails"); the mixture keeps them in every batch. Evaluated on Table II's two cells like gap_random.
defaults:
  - gap_random
  - _self_

name: gap_mix
scene:
  train_layout_prob: 0.5
