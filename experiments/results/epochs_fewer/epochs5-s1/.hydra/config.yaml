env:
  name: gap
  id: wbc/Gap-v0
  timeout_s: 120.0
  action_repeat: 1
  prob_new_layout: 0.25
  prob_proceed: 0.0
  obs_noise: true
  action_noise: true
  lidar:
    noise: true
    backend: analytic
  scene: {}
  paper:
    frames: 30000000
    sims: 16
  learn:
    frames: 12000000
reward:
  name: clamp
  joint_limit_mode: clamp
  clamp_mode: clip_cmd
  clamp_eps_rad: 0.01
  self_collision_floor: false
  hold_time_s: 1.0
  hold_distance_shape: linear
  safety_threshold_m: 0.3
  path_progress: polyline
  weights:
    time: -15.0
    path_deviation: -10.0
    path_progress: 50.0
    hold_time: 20.0
    hold_distance: 40.0
    hold_refund: -1.0
    collision: -60.0
    success: 10.0
    joint_limit: null
    safety_margin: null
adr:
  enabled: false
  tolerance_start_m: 0.5
  tolerance_end_m: 0.05
  steps: 25
  shrink_at: 0.63
  grow_at: 0.1
  window: 5
  update_every: 1
  after: null
  retreat: once
start:
  enabled: false
  episodes: 64
  seed: 500000
  tolerance_m: 0.05
  step: 0.05
  advance_at: 0.63
  retreat_at: 0.1
  window: 5
curriculum:
  terms: {}
pretrain:
  enabled: false
  episodes: 192
  seed: 600000
  tolerance_m: null
  epochs: 20
  minibatch: 1024
  lr: 0.001
  dagger_rounds: 0
  dagger_episodes: 64
  dagger_expert_prob: 0.0
agent:
  name: ppo_fast
  lr: 0.00025
  lr_end: 0.0002
  lr_schedule: constant
  lr_hold_fraction: 0.005
  lr_decay_end_fraction: 0.8
  desired_kl: null
  clip_epsilon: 0.2
  proximal_policy: behaviour
  max_proximal_weight: null
  clip_value: false
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coef: 0.003760312514286235
  critic_coef: 0.5
  max_grad_norm: 0.5
  adam_eps: 1.0e-05
  epochs: 5
  minibatches: 4
  normalize_advantage: true
  recompute_gae_each_epoch: false
  net: mlp
  mlp_hidden:
  - 64
  - 64
  init: orthogonal
  obs_norm: running
  obs_clip: 10.0
  reward_norm: running
  reward_clip: 10.0
  precision: fp32
  fused_scan_inference: true
budget:
  name: compare
  frames: 3000000
  num_workers: 1
  sims_per_worker: 16
  steps_per_sim: 128
  epochs: null
  minibatches: null
  eval_episodes: 100
  learner_threads: 1
  prefetch: false
logger:
  wandb: false
  project: wbc
  group: null
  tags: []
evaluation:
  envs: []
  tolerances:
  - 0.5
  - 0.2
  - 0.1
  - 0.07
  seed: 100000
  workers: 2
seed: 1
device: auto
run_name: ${env.name}-${reward.name}-s${seed}
resume: auto
fork: null
checkpoint_every: 10
checkpoint_keep: 20
progress: false
torch_threads: 1
