# @package _global_
# Beyond the paper (issue 24 item 4): a policy that holds Gap-env-train at 0.05 m, fine-tuned while the tunnel's
# randomisation widens from Gap-env-train's single layout to env=gap_random's ranges (which contain Gap-env-test's)
# by the ADR's success-rate rule, instead of jumping to the full ranges (`gap_tight/clamp-s1-random-ft`: Gap-env-test
# 68.5 %, Gap-env-train 33 %). Every range end is its own `levels` term; all eight start at Gap-env-train's values,
# decide together (the same success signal, window and cadence) and reach gap_random's ends in 8 steps: a step out
# at >= 80 % success over each sim's last 5 episodes, one step back at <= 50 % right after a step out (the paper's
# rule), one decision per 32,768 frames. Tolerance fixed at 0.05 m, the take-off settings of protocol=learn (lr
# 5e-5, entropy 5e-4, KL target 0.003); 5M frames after a 12M-frame fork; evaluated at 0.05 m on Gap-env-train and
# Gap-env-test, 200 episodes each.
#   python -m wbc.run +experiment=gap_widen fork=<a protocol=learn clamp run at 0.05 m> seed=<its seed> \
#     hydra.run.dir=<dir>
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: gap_random
  - override /agent: ppo_fast
  - override /adr: fixed
  - override /budget: compare

env:
  scene:  # Gap-env-train's layout as ranges (its goal rule 0.195 + U(0.1, 0.19) m is depth 0.665-0.755 m)
    tunnel_width_m: [0.35, 0.35]
    tunnel_length_m: [1.0, 1.0]
    goal_depth_m: [0.665, 0.755]
    goal_lateral_m: [0.0425, 0.0425]
adr:
  tolerance_start_m: 0.05
agent:
  lr: 5.0e-5
  entropy_coef: 5.0e-4
  desired_kl: 0.003
curriculum:
  terms:
    width_lo: {param: scene.tunnel_width_m.0, start: 0.35, end: 0.28, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    width_hi: {param: scene.tunnel_width_m.1, start: 0.35, end: 0.47, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    length_lo: {param: scene.tunnel_length_m.0, start: 1.0, end: 0.75, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    length_hi: {param: scene.tunnel_length_m.1, start: 1.0, end: 1.25, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    depth_lo: {param: scene.goal_depth_m.0, start: 0.665, end: 0.50, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    depth_hi: {param: scene.goal_depth_m.1, start: 0.755, end: 0.76, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    lateral_lo: {param: scene.goal_lateral_m.0, start: 0.0425, end: -0.06, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
    lateral_hi: {param: scene.goal_lateral_m.1, start: 0.0425, end: 0.06, steps: 8, advance_at: 0.8, retreat_at: 0.5, window: 5, update_every: 16}
budget:
  frames: 17000000
  eval_episodes: 200
resume: auto
checkpoint_every: 122     # a numbered checkpoint every ~250k frames, all kept: candidates for `python -m wbc.select`
checkpoint_keep: 0        # (val_envs=[gap,gap_random]; docs/training.md)
logger:
  wandb: false
evaluation:
  envs: [gap, gap_test]
  tolerances: [0.05]
