# Choose a run's checkpoint on validation episodes, then evaluate only that one on the report envs:
#   python -m wbc.select run=<run_dir> from_frames=15000000 val_envs=[gap,gap_random] report_envs=[gap,gap_test]
# Validation episodes reset with seeds val_seed.. and report episodes with report_seed..; the two ranges must not
# overlap, so no report (test) episode ever takes part in the choice.
run: null                 # training run directory with numbered checkpoints (checkpoints/iter_*.pt)
from_frames: 0            # candidates: the numbered checkpoints at >= this many frames, and latest.pt
val_envs: null            # env options the candidates are scored on; null: the run's training env as it started
val_seed: 500000          # validation episode k resets with val_seed + k
val_episodes: 100         # per candidate and validation env
tolerance_m: 0.05         # the goal tolerance the candidates are scored (and reported) at
report_envs: []           # env options the selected checkpoint is then evaluated on, e.g. [gap, gap_test]
report_seed: 100000       # as wbc.evaluate's default seed: the report meets the layouts every other evaluation met
report_episodes: 200
workers: 2                # evaluation processes

hydra:
  job:
    chdir: false
  output_subdir: null
  run:
    dir: outputs/.select/${now:%Y-%m-%d_%H-%M-%S}
