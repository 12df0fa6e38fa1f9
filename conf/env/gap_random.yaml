# Gap-env with randomised tunnels (beyond the paper; issue 24 item 4): the width, length and goal placement of each
# layout drawn from ranges that contain both Gap-env-train's (0.35 m x 1.0 m, goal 0.665-0.755 m deep, 0.0425 m off
# the centre line) and Gap-env-test's (wbc.sim.scenes.GAP_TEST: 0.30-0.45 m x 0.8-1.2 m, 0.55-0.75 m deep,
# +-0.05 m). Table II's cells are still Gap-env-train and Gap-env-test (evaluation.envs), on reset seeds no training
# draws; its rows are labelled as trained on randomised tunnels.
defaults:
  - gap
  - _self_

name: gap_random
scene:
  tunnel_width_m: [0.28, 0.47]
  tunnel_length_m: [0.75, 1.25]
  goal_depth_m: [0.50, 0.76]
  goal_lateral_m: [-0.06, 0.06]
