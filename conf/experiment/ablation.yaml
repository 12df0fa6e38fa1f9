# @package _global_
# Which of the learning preset's settings matter (docs/training.md "Which settings matter"): Gap-env stage 1 (clamp,
# the fixed 0.5 m tolerance, `budget=compare`'s 3M frames), the preset as it is (`ablate=none`) and with each of its
# settings moved back alone to the paper's value (conf/ablate/), x 2 seeds. The table is frames to 50 % and 90 %
# success over 200 training episodes ("never" within 3M frames counts):
#   python -m wbc.run +experiment=ablation [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py ablation experiments/results/ablation
# One row: python -m wbc.run +experiment=ablation ablate=gamma seed=0 hydra.mode=RUN \
#   hydra.run.dir=experiments/results/ablation/gamma-s0
# The entropy coefficient has no row: in stage 1 the preset already uses the paper's 0.00376 (its 5e-4 is stage
# 2's, conf/protocol_env/learn_gap.yaml).
defaults:
  - /ablate: none
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /agent: ppo_fast
  - override /env: gap
  - override /reward: clamp
  - override /adr: fixed
  - override /budget: compare
  - override /logger: csv

resume: auto
evaluation:
  envs: []                      # the table is read from the training episodes

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      ablate: none,obs_norm,reward_norm,gamma,gae_lambda,epochs,net,init,lr_schedule
      seed: 0,1
  sweep:
    dir: experiments/results/ablation
    subdir: ${hydra:runtime.choices.ablate}-s${seed}
