# @package _global_
# Table I with the reverse start-state curriculum (beyond the paper's protocol; docs/training.md): the learner that
# learns Gap-env (`agent=ppo_fast`, entropy coefficient 5e-4), episodes that start in the last part of the scripted
# controller's solved episodes and move back to the paper's spawn by the success-rate rule (`start=reverse`), then
# the tolerance ADR 0.5 -> 0.05 m with one decision per 32,768 frames; both rewards x 3 seeds, each run evaluated
# from the paper's spawn at the Table I tolerances, 100 episodes per cell.
#   python -m wbc.run +experiment=table1_reverse [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 multirun/table1_reverse --label '{reward} (reverse start)'
defaults:
  - override /protocol: paper   # its own settings, from the paper's defaults
  - override /env: corridor
  - override /agent: ppo_fast
  - override /start: reverse
  - override /adr: tolerance
  - override /budget: compare

agent:
  entropy_coef: 5.0e-4
adr:
  update_every: 16
budget:
  frames: 30000000        # an upper bound per run (the paper: 60M); resume=auto continues a stopped sweep
  eval_episodes: 100
resume: auto
logger:
  wandb: false
evaluation:
  envs: [corridor]
  tolerances: [0.5, 0.2, 0.1, 0.07]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1,2
  sweep:
    dir: multirun/table1_reverse
    subdir: ${reward.name}-s${seed}
