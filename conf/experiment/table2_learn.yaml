# @package _global_
# Table II under the learning protocol (`protocol=learn`, conf/protocol_env/learn_gap.yaml): the headline command
# `python -m wbc.run reward=<r> env=gap` for both rewards x 3 seeds at equal frames (the protocol's 12M cap), so that
# the baseline is tested against the clamp with this agent. Each run: the fixed 0.5 m stage until `take_off`, then
# the tolerance ADR to 0.05 m at lr 5e-5, entropy 5e-4 and a KL target of 0.003; evaluated at 0.05 m on Gap-env-train
# and Gap-env-test, 200 episodes each. Runs resume where they stopped (resume=auto); `make table2-learn` runs the
# sweep and builds its table.
#   python -m wbc.run +experiment=table2_learn [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   one job: python -m wbc.run +experiment=table2_learn reward=baseline seed=2 hydra.mode=RUN \
#     hydra.run.dir=experiments/results/table2_learn/baseline-s2
#   python experiments/tables.py table2 experiments/results/table2_learn --name table2_learn --label '{reward} (learn, {frames_m})'
defaults:
  - override /env: gap
  - override /protocol: learn

resume: auto
checkpoint_every: 122     # a numbered checkpoint every ~250k frames, all kept: candidates for `python -m wbc.select`
checkpoint_keep: 0        # (val_envs=[gap]; docs/training.md)
budget:
  eval_episodes: 200
logger:
  wandb: false

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1,2
  sweep:
    dir: experiments/results/table2_learn
    subdir: ${reward.name}-s${seed}
