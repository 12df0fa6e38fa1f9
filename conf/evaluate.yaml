# Evaluate a training run at fixed goal tolerances (ADR off, fresh episodes, fixed seeds):
#   python -m wbc.evaluate run=<run_dir> [tolerances=[0.5,0.2,0.1,0.07]] [episodes=100] [eval_env=gap_test]
#   python -m wbc.evaluate -m run=<run_dir> tolerance_m=0.5,0.2,0.1,0.07        # one job per tolerance
#   python -m wbc.evaluate policy=scripted eval_env=gap tolerances=[0.05] [reward=baseline]   # the scripted controller
#   python -m wbc.evaluate run=<run_dir> eval_env=gap_test +scene.goal_depth_m=[0.55,0.62] out=<file>   # one factor
defaults:
  - reward: null          # scripted / random: reward=clamp | baseline (clamp if not given); learned: the run's
  - _self_

run: null                 # training run directory (checkpoints/ and .hydra/config.yaml); not needed for scripted
checkpoint: latest        # latest | a file in <run>/checkpoints | a path to a .pt file
policy: learned           # learned (sampled = primary, greedy = also reported) | scripted
eval_env: null            # evaluation env option (corridor | gap | gap_test); default: the run's training env
scene: {}                 # scene generator fields replaced for this evaluation, e.g. +scene.goal_depth_m=[0.55,0.62]
                          # (a GapParams / CorridorParams field); needs out=, so no default eval file is replaced
tolerances: [0.5, 0.2, 0.1, 0.07]
tolerance_m: null         # a single tolerance; overrides `tolerances` (for multirun sweeps)
episodes: 100
seed: 100000              # episode k resets with seed + k: every policy meets the same layouts
workers: 2                # evaluation processes
video: false              # write a GIF of the first episodes per tolerance (PyBullet TinyRenderer)
video_episodes: 2
bins: null                # layout features to bin the episodes by, e.g. [tunnel_width_m,goal_depth_m] (Gap-env)
bin_count: 3              # equal-width bins over each feature's observed range
out: null                 # JSON path; default <run>/eval[-<env>][-tol<t>].json (or outputs/scripted/... for scripted)

hydra:
  job:
    chdir: false
  output_subdir: null
  run:
    dir: outputs/.evaluate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/.evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
