# @package _global_
# `make learn-check` (experiments/learn_check.py): a configuration of the real Gap-env that a working learner
# solves in minutes. The tunnel is widened to 1.2 m with the goal at its mouth, and the robot spawns 1.6 m
# (+-0.4 m in x and y) in front of it, so the EE starts a median 0.48 m from the goal: uniform random actions
# succeed in ~30 % of episodes and standing still in ~13 % (experiments/learn_check.py measures the first), so a policy
# must steer towards the goal from where it starts and then hold still for 1 s. 0.3 m tolerance, 8 s timeout.
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /agent: ppo_fast
  - override /adr: fixed
  - override /budget: compare
  - override /logger: csv

adr:
  tolerance_start_m: 0.3
env:
  timeout_s: 8.0
  scene:
    tunnel_width_m: [1.2, 1.2]
    goal_depth_m: [0.0, 0.05]
    spawn_y_m: 1.6
    spawn_xy_noise_m: 0.4
budget:
  frames: 409600
run_name: learn-check-s${seed}
progress: false
